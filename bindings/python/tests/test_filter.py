"""The filters from Python against `supervisor track` on the same scans, and their errors."""

import json

import numpy as np
import pytest

import rfs
from conftest import CONFIG, cli, read_jsonl

SCENARIO = CONFIG / "cw_inplane_track.toml"


def track_cli(scans_file, tmp_path, *overrides):
    out = tmp_path / "track"
    sets = [a for o in overrides for a in ("--set", o)]
    cli("track", SCENARIO, "--scans", scans_file, "--out", out, *sets)
    return read_jsonl(out / "estimates.jsonl")


def step_all(filt, scans, dt):
    frames, t_prev = [], scans[0]["t"] - dt  # the first scan is one step after the prior
    for s in scans:
        z = np.array(s["z"], dtype=float).reshape(-1, 2)
        x = filt.step(z, dt=s["t"] - t_prev if s["t"] - t_prev != dt else None)
        t_prev = s["t"]
        frames.append((x, filt.cardinality()))
    return frames


def assert_same_as_cli(frames, cli_frames):
    assert len(frames) == len(cli_frames)
    for (x, card), ref in zip(frames, cli_frames):
        want = np.array(ref["x"], dtype=float).reshape(-1, x.shape[1])
        # Bit for bit: the command line prints each float in its shortest exact form.
        assert np.array_equal(x, want)
        assert card == ref["cardinality"]


def test_the_gm_phd_gives_the_estimates_of_supervisor_track(inplane_scans, tmp_path):
    scans = read_jsonl(inplane_scans / "scans.jsonl")
    filt = rfs.GmPhd.from_scenario(SCENARIO)
    frames = step_all(filt, scans, 10.0)
    assert_same_as_cli(frames, track_cli(inplane_scans / "scans.jsonl", tmp_path))
    assert filt.steps == len(scans)
    assert 70 < filt.cardinality() < 90  # 80 spacecraft at the end


def test_a_gap_between_scans_is_predicted_as_the_command_line_does(inplane_scans, tmp_path):
    scans = read_jsonl(inplane_scans / "scans.jsonl")
    del scans[30:33]  # three scans lost: the next comes four steps after the last
    gapped = tmp_path / "gapped.jsonl"
    gapped.write_text("".join(json.dumps(s) + "\n" for s in scans))
    frames = step_all(rfs.GmPhd.from_scenario(SCENARIO), scans, 10.0)
    assert_same_as_cli(frames, track_cli(gapped, tmp_path))


def test_the_labeled_filter_gives_the_tracks_of_supervisor_track(inplane_scans, tmp_path):
    scans = read_jsonl(inplane_scans / "scans.jsonl")[:40]
    short = tmp_path / "short.jsonl"
    short.write_text("".join(json.dumps(s) + "\n" for s in scans))
    filt = rfs.Lmb.from_scenario(SCENARIO)  # the scenario's filter.kind is "phd"
    assert filt._native.labeled
    frames = step_all(filt, scans, 10.0)
    ref = track_cli(short, tmp_path, "filter.kind=lmb")
    assert_same_as_cli(frames, ref)
    labels = filt.labels()
    assert labels.shape == (len(ref[-1]["x"]), 2)
    assert labels.tolist() == ref[-1]["label"]
    assert np.all((filt.existence() > 0) & (filt.existence() <= 1))


def test_simulate_gives_the_scans_of_supervisor_scans(inplane_scans):
    scans, truth = rfs.simulate(SCENARIO)
    ref = read_jsonl(inplane_scans / "scans.jsonl")
    assert [k for k, _, _ in scans] == [s["k"] for s in ref]
    for (_, t, z), s in zip(scans, ref):
        assert t == s["t"]
        assert np.array_equal(z, np.array(s["z"], dtype=float).reshape(-1, 2))
    k, t, x, ids = truth[-1]
    assert x.shape == (80, 4) and len(ids) == 80


def cv_filter(**filter_params):
    sensor = {"p_detect": 0.95, "noise": 1.0, "clutter_rate": 2.0, "region": [[-50, 50], [-50, 50]]}
    births = [{"mean": [0.0, 0.0, 0.0, 0.0], "cov": [100.0, 4.0, 100.0, 4.0], "weight": 0.1}]
    return rfs.GmPhd("constant_velocity", sensor, {"births": births, **filter_params})


def test_a_filter_from_plain_parameters_follows_a_target():
    filt = cv_filter(process_noise=[0.01, 0.01, 0.01, 0.01])
    for k in range(15):
        x = filt.step([[1.0 + 0.5 * k, -2.0]])
    assert x.shape == (1, 4)
    # constant_velocity's state is [x, vx, y, vy]
    assert abs(x[0, 0] - 8.0) < 1.0 and abs(x[0, 1] - 0.5) < 0.3 and abs(x[0, 2] + 2.0) < 1.0
    assert abs(filt.cardinality() - 1.0) < 0.2


def test_a_linear_model_from_matrices_is_the_named_model():
    dt = 1.0
    # [x, vx, y, vy], positions at 0 and 2
    f = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]], dtype=float)
    sensor = {"p_detect": 0.9, "noise": 1.0, "clutter_rate": 1.0, "region": [[-50, 50], [-50, 50]]}
    params = {"births": [{"mean": [0.0] * 4, "cov": [100.0, 4.0, 100.0, 4.0]}], "process_noise": 0.01}
    named = rfs.GmPhd("constant_velocity", sensor, params)
    matrix = rfs.GmPhd(rfs.linear_model(f, positions=[0, 2]), sensor, params)
    for k in range(8):
        z = [[0.5 * k, 1.0], [20.0, -3.0 * k]]
        assert np.array_equal(named.step(z), matrix.step(z))


def test_components_are_read_only_views_of_one_copy():
    filt = cv_filter()
    filt.step([[1.0, 2.0], [10.0, 10.0]])
    m = filt.components()
    assert len(m) > 0 and m.dim == 4
    w, means, covs = m.weights, m.means, m.covs
    assert means.shape == (len(m), 4) and covs.shape == (len(m), 4, 4)
    # Views, not copies: their base is the mixture, and two reads share one buffer.
    assert means.base is m and covs.base is m and w.base is m
    assert np.shares_memory(m.means, m.means)
    assert not means.flags.writeable
    with pytest.raises(ValueError):
        means[0, 0] = 1.0
    assert w.sum() == pytest.approx(m.total_weight())
    assert w.sum() == pytest.approx(filt.cardinality())


def test_bad_scans_raise_errors_naming_the_argument():
    filt = cv_filter()
    with pytest.raises(rfs.RfsError, match=r"z: has shape \[1, 3\]: expected \(n, 2\)"):
        filt.step([[1.0, 2.0, 3.0]])
    with pytest.raises(rfs.RfsError, match="z: row 0, column 1 is NaN"):
        filt.step([[1.0, float("nan")]])
    with pytest.raises(rfs.RfsError, match="dt: .*whole number"):
        filt.step([[1.0, 2.0]], dt=1.5)
    assert filt.steps == 0  # nothing was taken
    filt.step(np.empty((0, 2)))
    filt.step([])
    assert filt.steps == 2


def test_a_bad_parameter_raises_the_command_lines_message(tmp_path):
    bad = tmp_path / "bad.toml"
    text = SCENARIO.read_text().replace("p_detect = 0.98", "p_detect = 1.5")
    bad.write_text(text)
    proc = cli("track", bad, "--scans", bad, "--out", tmp_path / "o", ok=False)
    assert proc.returncode != 0
    message = proc.stderr.strip().splitlines()[-1].removeprefix("error: ")
    with pytest.raises(rfs.RfsError) as e:
        rfs.GmPhd.from_scenario(bad)
    assert message in str(e.value)
    assert "sensor.p_detect" in str(e.value)
    with pytest.raises(rfs.RfsError, match="sensor.p_detect"):
        rfs.GmPhd("constant_velocity", {"p_detect": 1.5, "noise": 1.0, "region": [[0, 1], [0, 1]]}, {})
    with pytest.raises(rfs.RfsError, match="scenario: sensor.region\\[0\\]\\[0\\]: a object"):
        rfs.GmPhd("constant_velocity", {"p_detect": 0.9, "noise": 1.0, "region": [[object(), 1]]}, {})


def test_a_track_only_scenario_tracks_as_supervisor_track_does(inplane_scans, tmp_path):
    sensor = {"p_detect": 0.98, "noise": 4.0, "clutter_rate": 20.0, "region": [[-6000.0, 6000.0]] * 2}
    births = [{"mean": [m[0], m[1], 0.0, 0.0], "cov": [2500.0, 2500.0, 0.04, 0.04], "weight": 0.03}
              for m in ([-2000.0, -2000.0], [2000.0, 2000.0], [1000.0, -3000.0], [-1000.0, 3000.0])]
    params = {"p_survive": 0.99, "process_noise": [0.04, 0.04, 4e-6, 4e-6], "births": births}
    model = rfs.check_scenario(SCENARIO)["model"]
    filt = rfs.GmPhd(model, sensor, params, dt=10.0)
    # The same scenario as a file of [model], [sensor] and [filter] alone, through the command line.
    toml = tmp_path / "track_only.toml"
    rows = lambda m: "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in m) + "]"
    birth_lines = ", ".join(
        "{ mean = %s, cov = %s, weight = 0.03 }" % (b["mean"], b["cov"]) for b in births
    )
    toml.write_text(
        "dt = 10.0\n[model]\nkind = \"linear\"\ntransition = %s\npositions = [0, 1]\n"
        "[sensor]\np_detect = 0.98\nnoise = 4.0\nclutter_rate = 20.0\n"
        "region = [[-6000.0, 6000.0], [-6000.0, 6000.0]]\n"
        "[filter]\nkind = \"phd\"\np_survive = 0.99\nprocess_noise = [0.04, 0.04, 4e-6, 4e-6]\n"
        "births = [%s]\n" % (rows(model["transition"]), birth_lines)
    )
    out = tmp_path / "track"
    cli("track", toml, "--scans", inplane_scans / "scans.jsonl", "--out", out)
    scans = read_jsonl(inplane_scans / "scans.jsonl")
    assert_same_as_cli(step_all(filt, scans, 10.0), read_jsonl(out / "estimates.jsonl"))
    proc = cli("scans", toml, "--out", tmp_path / "s", ok=False)
    assert proc.returncode != 0 and "initial: no agents" in proc.stderr
