"""OSPA and GOSPA from Python."""

import numpy as np
import pytest

import rfs


def test_ospa_of_known_sets():
    x = np.array([[0.0, 0.0]])
    assert rfs.ospa(x, np.array([[3.0, 4.0]]), c=10.0) == pytest.approx(5.0)
    assert rfs.ospa(x, np.empty((0, 2)), c=10.0) == pytest.approx(10.0)
    assert rfs.ospa(np.empty((0, 2)), np.empty((0, 2)), c=10.0) == 0.0
    # One pair at 5 and one point unmatched: ((5 + 10) / 2).
    parts = rfs.ospa(x, np.array([[3.0, 4.0], [50.0, 50.0]]), c=10.0, parts=True)
    assert parts["distance"] == pytest.approx(7.5)
    assert parts["cardinality"] == pytest.approx(5.0)


def test_gospa_counts_missed_and_false_targets():
    truth = np.array([[0.0, 0.0], [100.0, 0.0]])
    est = np.array([[0.0, 1.0], [0.0, -50.0], [7.0, 7.0]])
    g = rfs.gospa(truth, est, c=10.0, p=1.0, parts=True)
    assert g["missed"] == 1 and g["false_targets"] == 2
    assert isinstance(g["missed"], int)
    assert g["localisation"] == pytest.approx(1.0)
    assert g["distance"] == pytest.approx(1.0 + 10.0 / 2 * 3)


def test_ospa_at_ten_thousand_points_is_the_mean_shift():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1000, size=(10_000, 3))
    y = x + np.array([0.01, 0.0, 0.0])
    assert rfs.ospa(x, y, c=5.0) == pytest.approx(0.01, rel=1e-9)


def test_bad_point_sets_raise():
    with pytest.raises(rfs.RfsError, match="y: has shape"):
        rfs.ospa(np.zeros((2, 2)), np.zeros((2, 3)), c=1.0)
    with pytest.raises(rfs.RfsError, match="x: row 0, column 0 is NaN"):
        rfs.gospa(np.array([[np.nan, 0.0]]), np.zeros((1, 2)), c=1.0)
    with pytest.raises(rfs.RfsError):
        rfs.ospa(np.zeros((1, 2)), np.zeros((1, 2)), c=-1.0)
