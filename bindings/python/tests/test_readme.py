"""The README's Python example runs as written (from a directory with the repository's config/)."""

import os
import re
import subprocess
import sys

from conftest import REPO


def readme_example() -> str:
    text = (REPO / "README.md").read_text()
    section = text[text.index("\n## Python\n"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_example_runs(tmp_path):
    code = readme_example()
    assert "rfs.GmPhd" in code and "rfs.run" in code
    os.symlink(REPO / "config", tmp_path / "config")
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    first, second = proc.stdout.strip().splitlines()
    ospa = float(re.match(r"OSPA ([0-9.]+) m", first).group(1))
    assert 0 < ospa < 60, first  # the GM-PHD on Vo's scenario: tens of metres at c = 100
    assert re.match(r"[0-9a-f]{16} ", second), second
    assert (tmp_path / "runs" / "case1" / "summary.json").is_file()
