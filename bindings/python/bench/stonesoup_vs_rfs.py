"""Stone Soup's GM-PHD against rfs.GmPhd on the same scans, as a Markdown table.

Two scenarios of ``config/``: Vo & Ma's linear-Gaussian constant-velocity scenario
(``vo_lgcv.toml``, 12 targets) and in-plane Clohessy-Wiltshire tracking (``cw_inplane_track.toml``,
80 spacecraft). ``rfs.simulate`` draws the scans and the truth once; both filters then see the same
scans. The Stone Soup filter is assembled from Stone Soup's own parts (KalmanPredictor,
DistanceHypothesiser + GaussianMixtureHypothesiser, PHDUpdater, GaussianMixtureReducer), as in its
GM-PHD tutorial, with the scenario's [model], [sensor] and [filter] parameters: transition F and
process noise Q exactly as the filter's (a small linear model class; Stone Soup's ConstantVelocity
has a different Q), births at the scan time without prediction (Vo & Ma), p_S applied to the
survivors by PHDUpdater.prob_survival, the chi-square gate as the squared-Mahalanobis missed distance,
rfs's default cap max(100, 10 N) components, and round(w) estimates per component of weight > 0.5.

Per scenario and filter: the mean OSPA over the scans against the truth (positions only; cut-off c
and order p from [filter].ospa_cutoff / ospa_order), the final expected cardinality (sum of the
weights) with the true count, and the wall time per step (predict, update, reduce, extract; the scans
are converted to Stone Soup detections beforehand).

Remaining differences are Stone Soup's own: its reducer caps a merged weight at 1, spreads pruned and
truncated weight over the survivors and merges pairwise; its updater drops undetected births.

Install (Python 3.11 or later, for tomllib; from the repository root)::

    pip install stonesoup ./bindings/python

Run (from anywhere; ``--scans N`` keeps the first N scans of each scenario, ``--uncapped-merge``
adds a Stone Soup row whose reducer sums merged weights as Vo & Ma do)::

    python bindings/python/bench/stonesoup_vs_rfs.py [--scans N] [--uncapped-merge]
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import math
import time
import tomllib
from pathlib import Path

import numpy as np
import rfs
from stonesoup.base import Property
from stonesoup.hypothesiser.distance import DistanceHypothesiser
from stonesoup.hypothesiser.gaussianmixture import GaussianMixtureHypothesiser
from stonesoup.measures import SquaredMahalanobis
from stonesoup.mixturereducer.gaussianmixture import GaussianMixtureReducer
from stonesoup.models.base import TimeVariantModel
from stonesoup.models.measurement.linear import LinearGaussian
from stonesoup.models.transition.linear import LinearGaussianTransitionModel
from stonesoup.predictor.kalman import KalmanPredictor
from stonesoup.types.detection import Detection
from stonesoup.types.state import TaggedWeightedGaussianState
from stonesoup.updater.kalman import KalmanUpdater
from stonesoup.updater.pointprocess import PHDUpdater

CONFIG = Path(__file__).resolve().parents[3] / "config"
SCENARIOS = ["vo_lgcv.toml", "cw_inplane_track.toml"]
EPOCH = datetime.datetime(2000, 1, 1)


def cov(spec, d):
    """A [..] covariance as rfs reads it: a number (times I), a list (diagonal) or rows."""
    a = np.asarray(spec, dtype=float)
    return a * np.eye(d) if a.ndim == 0 else np.diag(a) if a.ndim == 1 else a


def scenario_params(path):
    """The filter's parameters from a scenario file (what rfs.GmPhd.from_scenario uses)."""
    s = tomllib.loads(path.read_text())
    model, sensor, filt = s["model"], s["sensor"], s["filter"]
    dt = float(s.get("dt", 1.0))
    if model["kind"] == "constant_velocity":  # [x, vx, y, vy]
        f = np.kron(np.eye(2), np.array([[1.0, dt], [0.0, 1.0]]))
        positions = [0, 2]
    else:
        f = np.asarray(model["transition"], dtype=float)
        positions = list(model["positions"])
    nx, nz = f.shape[0], len(positions)
    region = np.asarray(sensor["region"], dtype=float)
    return dict(
        name=s["name"], dt=dt, f=f, q=cov(filt["process_noise"], nx), positions=positions,
        r=cov(sensor["noise"], nz), p_d=sensor["p_detect"], p_s=filt.get("p_survive", 1.0),
        kappa=sensor["clutter_rate"] / np.prod(region[:, 1] - region[:, 0]),
        births=[(b.get("weight", 0.03), np.asarray(b["mean"], float), cov(b["cov"], nx))
                for b in filt["births"]],
        prune=filt.get("prune_threshold", 1e-5), merge=filt.get("merge_threshold", 4.0),
        gate=filt.get("gate", math.inf), extract=filt.get("extract_threshold", 0.5),
        max_components=filt.get("max_components"),
        ospa_c=filt.get("ospa_cutoff", 100.0), ospa_p=filt.get("ospa_order", 1.0),
    )


class SteppedLinear(LinearGaussianTransitionModel, TimeVariantModel):
    """x' = F^n x + w, Q_n = sum F^i Q F^i^T over the n = interval / step steps (n = 0: identity)."""

    transition_matrix: np.ndarray = Property(doc="One step's transition F.")
    covariance_matrix: np.ndarray = Property(doc="One step's process noise Q.")
    step: float = Property(doc="The step, seconds.")

    def _steps(self, time_interval):
        return round(time_interval.total_seconds() / self.step)

    def matrix(self, time_interval=datetime.timedelta(0), **kwargs):
        return np.linalg.matrix_power(self.transition_matrix, self._steps(time_interval))

    def covar(self, time_interval=datetime.timedelta(0), **kwargs):
        f, q = self.transition_matrix, np.zeros_like(self.covariance_matrix)
        for _ in range(self._steps(time_interval)):
            q = f @ q @ f.T + self.covariance_matrix
        return q


class UncappedMergeReducer(GaussianMixtureReducer):
    """Stone Soup's reducer, but a merged weight is the sum of the weights (Vo & Ma), not capped at 1."""

    def merge_components(self, component_1, component_2):
        merged = super().merge_components(component_1, component_2)
        merged.weight = component_1.weight + component_2.weight
        return merged


class StoneSoupPhd:
    """Stone Soup's GM-PHD, stepped like the tutorial's loop (hypothesise, update, reduce)."""

    def __init__(self, p, uncapped_merge=False):
        self.p = p
        transition = SteppedLinear(transition_matrix=p["f"], covariance_matrix=p["q"], step=p["dt"])
        self.measurement_model = LinearGaussian(
            ndim_state=p["f"].shape[0], mapping=p["positions"], noise_covar=p["r"])
        predictor = KalmanPredictor(transition)
        kalman = KalmanUpdater(self.measurement_model)
        self.hypothesiser = GaussianMixtureHypothesiser(
            DistanceHypothesiser(predictor, kalman, measure=SquaredMahalanobis(),
                                 missed_distance=p["gate"]),
            order_by_detection=True)
        self.updater = PHDUpdater(kalman, clutter_spatial_density=p["kappa"],
                                  prob_detection=p["p_d"], prob_survival=p["p_s"])
        reducer = UncappedMergeReducer if uncapped_merge else GaussianMixtureReducer
        self.reducer = reducer(prune_threshold=p["prune"], merge_threshold=p["merge"])
        self.components = []

    def detections(self, t, z):
        """One scan as Stone Soup detections (done before the timed steps)."""
        ts = EPOCH + datetime.timedelta(seconds=float(t))
        return ts, {Detection(row.reshape(-1, 1), timestamp=ts,
                              measurement_model=self.measurement_model) for row in z}

    def step(self, scan):
        """One scan (a timestamp and its detections); returns the estimates (n, nx)."""
        ts, detections = scan
        births = [TaggedWeightedGaussianState(m.reshape(-1, 1), c, weight=w, tag="birth",
                                              timestamp=ts) for w, m, c in self.p["births"]]
        hypotheses = self.hypothesiser.hypothesise(self.components + births, detections, ts)
        updated = self.updater.update(hypotheses).components
        cap = self.p["max_components"] or max(100, math.ceil(10 * sum(c.weight for c in updated)))
        self.reducer.max_number_components = cap
        self.components = list(self.reducer.reduce(updated))
        est = [c.state_vector.ravel() for c in self.components if c.weight > self.p["extract"]
               for _ in range(round(float(c.weight)))]
        return np.array(est).reshape(-1, self.p["f"].shape[0])

    def cardinality(self):
        return float(sum(c.weight for c in self.components))


def run(step, scans, truth, p):
    """Steps a filter through the scans: per-step OSPA and seconds."""
    pos, ospa, secs = p["positions"], [], []
    for z, (_, _, x, _) in zip(scans, truth):
        t0 = time.perf_counter()
        est = step(z)
        secs.append(time.perf_counter() - t0)
        ospa.append(rfs.ospa(est[:, pos], x[:, pos], p["ospa_c"], p["ospa_p"]))
    return np.array(ospa), np.array(secs)


def bench(path, n_scans, uncapped_merge):
    """Both filters on one scenario: the table's rows."""
    p = scenario_params(path)
    scans, truth = rfs.simulate(str(path))
    scans, truth = scans[:n_scans], truth[:n_scans]
    n_true = len(truth[-1][3])

    f = rfs.GmPhd.from_scenario(str(path))
    ospa_r, secs_r = run(f.step, [z for _, _, z in scans], truth, p)
    card_r = f.cardinality()

    results = []
    for uncapped in [False, True] if uncapped_merge else [False]:
        ss = StoneSoupPhd(p, uncapped)
        ss_scans = [ss.detections(t, z) for _, t, z in scans]
        ospa_s, secs_s = run(ss.step, ss_scans, truth, p)
        label = "Stone Soup GM-PHD" + (" (merged weight uncapped)" if uncapped else "")
        results.append((label, ospa_s, ss.cardinality(), secs_s))
    results.append(("rfs.GmPhd", ospa_r, card_r, secs_r))

    rows = []
    for name, ospa, card, secs in results:
        rows.append(f"| {p['name']} | {name} | {len(scans)} | {ospa.mean():.2f} "
                    f"(c = {p['ospa_c']:g}, p = {p['ospa_p']:g}) | {card:.2f} ({n_true}) "
                    f"| {1e3 * np.median(secs):.3f} | {1e3 * secs.mean():.3f} |")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=None, help="first N scans of each scenario")
    ap.add_argument("--uncapped-merge", action="store_true",
                    help="also run Stone Soup with merged weights not capped at 1 (as Vo & Ma)")
    args = ap.parse_args()
    v = importlib.metadata.version
    print(f"stonesoup {v('stonesoup')}, numpy {np.__version__}, rfs {v('rfs-swarm')}")
    print()
    print("| scenario | filter | scans | mean OSPA | final expected cardinality (true count) "
          "| ms per step (median) | ms per step (mean) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in SCENARIOS:
        for row in bench(CONFIG / name, args.scans, args.uncapped_merge):
            print(row, flush=True)


if __name__ == "__main__":
    main()
