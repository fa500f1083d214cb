"""Whole runs from Python: the digest of `supervisor run`, the run directory's tables, errors and
Ctrl-C."""

import os
import signal
import subprocess
import sys
import time

import pytest

import rfs
from conftest import CONFIG, cli

CASE = CONFIG / "case1_l2q_qn.toml"


def test_run_gives_the_digest_of_the_command_line(tmp_path):
    cli("run", CASE, "--out", tmp_path / "cli", "--in-process", "--quiet")
    import json

    want = json.loads((tmp_path / "cli" / "summary.json").read_text())
    got = rfs.run(CASE, tmp_path / "py")
    assert got["digest"] == want["digest"]
    assert got == json.loads((tmp_path / "py" / "summary.json").read_text())


def test_a_scenario_dict_runs_like_its_file_and_takes_overrides(tmp_path):
    table = rfs.check_scenario(CASE)
    assert table["model"]["kind"] == "double_integrator"
    a = rfs.run(CASE, tmp_path / "file", overrides=["steps=20"])
    b = rfs.run({**table, "steps": 20}, tmp_path / "dict")
    assert a["digest"] == b["digest"]


def test_read_run_gives_the_tables(tmp_path):
    summary = rfs.run(CASE, tmp_path / "r")
    run = rfs.read_run(tmp_path / "r")
    assert run["summary"] == summary
    steps = rfs.check_scenario(CASE)["steps"]
    assert len(run["ticks"]) == steps + 1
    assert len(run["agents"]) == 4 * (steps + 1)
    assert {"k", "t"} <= set(run["ticks"].columns)
    with pytest.raises(rfs.RfsError, match="not a run directory"):
        rfs.read_run(tmp_path)


def test_run_errors_are_the_command_lines(tmp_path):
    with pytest.raises(rfs.RfsError, match="steps: must be at least 1"):
        rfs.run(CASE, tmp_path / "o", overrides=["steps=0"])
    with pytest.raises(rfs.RfsError, match="no such key|unknown"):
        rfs.run(CASE, tmp_path / "o", overrides=["controller.nope=1"])
    track_only = {"dt": 1.0, "model": {"kind": "constant_velocity"}}
    with pytest.raises(rfs.RfsError, match="initial: no agents"):
        rfs.run(track_only, tmp_path / "o")
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_ctrl_c_stops_a_run_and_leaves_no_run_directory(tmp_path):
    out = tmp_path / "long"
    code = (
        "import rfs, sys\n"
        "try:\n"
        f"    rfs.run({str(CONFIG / 'cw1000_perfect.toml')!r}, {str(out)!r})\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True)\n"
        # The stop is forgotten once handled: the next run in the same process completes.
        f"    print(rfs.run({str(CASE)!r}, {str(tmp_path / 'after')!r})['digest'], flush=True)\n"
        "    sys.exit(7)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    time.sleep(2.0)
    started = time.monotonic()
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == 7, stdout
    assert stdout.splitlines()[0] == "interrupted"
    assert time.monotonic() - started < 10
    # No run directory and no partial one: only the second run's.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["after"]
    assert stdout.splitlines()[1] == rfs.run(CASE, tmp_path / "again")["digest"]
