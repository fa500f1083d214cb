"""Shared fixtures: the repository's scenarios and its `supervisor` command line, the oracle the
bindings are checked against (the same results bit for bit, the same error messages)."""

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
CONFIG = REPO / "config"


def supervisor_path() -> Path:
    path = Path(os.environ.get("RFS_SUPERVISOR", REPO / "target" / "release" / "supervisor"))
    if not path.is_file():
        pytest.fail(
            f"{path}: no supervisor executable: build it first (cargo build --release -p supervisor) "
            "or set RFS_SUPERVISOR"
        )
    return path


def cli(*args: str, ok: bool = True) -> subprocess.CompletedProcess:
    """Runs `supervisor ARGS` and returns it (asserting success unless `ok` is False)."""
    proc = subprocess.run(
        [str(supervisor_path()), *map(str, args)],
        capture_output=True,
        text=True,
        env={**os.environ, "RUST_LOG": "error"},
        timeout=300,
    )
    if ok:
        assert proc.returncode == 0, proc.stderr
    return proc


def read_jsonl(path: Path) -> list:
    with open(path, encoding="utf-8") as fh:
        return [json.loads(line) for line in fh if line.strip()]


@pytest.fixture(scope="session")
def inplane_scans(tmp_path_factory) -> Path:
    """`supervisor scans` of the in-plane CW tracking scenario: scans.jsonl and truth.jsonl."""
    out = tmp_path_factory.mktemp("scans") / "inplane"
    cli("scans", CONFIG / "cw_inplane_track.toml", "--out", out)
    return out
