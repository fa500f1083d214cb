"""What a call from Python costs over the same call in Rust: the GM-PHD on Vo & Ma's scans
(10-12 targets) stepped by ``rfs.GmPhd`` against ``supervisor track``'s own per-step time on the
same scans (the same filter code, timed inside Rust), as a Markdown table.

Run from the repository root after ``cargo build --release -p supervisor`` and
``pip install ./bindings/python``::

    python bindings/python/bench/binding_overhead.py [--repeat 20]
"""

import argparse
import json
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import rfs

REPO = Path(__file__).resolve().parents[3]
SCENARIO = REPO / "config" / "vo_lgcv.toml"


def python_step_ms(scans, repeat):
    """Median and minimum over `repeat` passes of the per-step medians from Python."""
    medians = []
    for _ in range(repeat):
        f = rfs.GmPhd.from_scenario(SCENARIO)
        times = []
        for z in scans:
            t0 = time.perf_counter()
            f.step(z)
            times.append((time.perf_counter() - t0) * 1e3)
        medians.append(statistics.median(times))
    return statistics.median(medians), min(medians)


def rust_step_ms(repeat):
    """The same over `supervisor track`'s summary (timing.filter_step_ms.median)."""
    exe = REPO / "target" / "release" / "supervisor"
    medians = []
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        subprocess.run([exe, "scans", SCENARIO, "--out", data], check=True, capture_output=True)
        for i in range(repeat):
            out = Path(tmp) / f"t{i}"
            subprocess.run(
                [exe, "track", SCENARIO, "--scans", data / "scans.jsonl", "--out", out],
                check=True,
                capture_output=True,
            )
            summary = json.loads((out / "summary.json").read_text())
            medians.append(summary["timing"]["filter_step_ms"]["median"])
    return statistics.median(medians), min(medians)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    scans = [np.ascontiguousarray(z) for _, _, z in rfs.simulate(SCENARIO)[0]]
    py_med, py_min = python_step_ms(scans, args.repeat)
    rs_med, rs_min = rust_step_ms(args.repeat)
    print(f"rfs {rfs.__version__}, {len(scans)} scans of vo_lgcv, {args.repeat} passes each\n")
    print("| caller | ms per step (median of pass medians) | fastest pass median |")
    print("|---|---:|---:|")
    print(f"| Rust (`supervisor track`) | {rs_med:.4f} | {rs_min:.4f} |")
    print(f"| Python (`rfs.GmPhd.step`) | {py_med:.4f} | {py_min:.4f} |")
    print(f"| binding overhead per call | {py_med - rs_med:.4f} | {py_min - rs_min:.4f} |")


if __name__ == "__main__":
    main()
