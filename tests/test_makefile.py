"""The Makefile: a failing benchmark fails ``make bench``; ``make`` alone lists the targets; every
benchmark it runs starts."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.tiny_config import REPO

pytestmark = pytest.mark.slow


@pytest.mark.skipif(shutil.which("make") is None, reason="no make on this machine")
def test_a_failing_benchmark_fails_make_bench(tmp_path: Path) -> None:
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "python").write_text("#!/bin/sh\necho benchmark output\nexit 3\n")
    (fake / "python").chmod(0o755)
    (tmp_path / "benchmarks").mkdir()
    done = subprocess.run(
        ["make", "-f", str(REPO / "Makefile"), "bench", f"BIN={fake}", "STAMP="],
        cwd=tmp_path, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode != 0, done.stdout
    assert "benchmark output" in (tmp_path / "benchmarks" / "results.md").read_text()


@pytest.mark.skipif(shutil.which("make") is None, reason="no make on this machine")
def test_make_help_lists_every_documented_target(tmp_path: Path) -> None:
    done = subprocess.run(["make", "-f", str(REPO / "Makefile")], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr
    listed = [line.split()[1] for line in done.stdout.splitlines() if line.startswith("  make ")]
    assert {"run", "test", "test-all", "lint", "bench", "sim2real", "help"} <= set(listed)
    assert not (tmp_path / ".venv").exists()  # help installs nothing


def test_every_benchmark_the_makefile_runs_starts() -> None:
    """Each benchmark invocation of the Makefile and the GPU script, run as they run it (its
    ``--help``): a script run by path cannot import ``benchmarks.compat``."""
    text = (REPO / "Makefile").read_text() + (REPO / "benchmarks" / "gpu_check.sh").read_text()
    calls = set(re.findall(r"python\"? ((?:-m benchmarks\.\w+)|(?:benchmarks/\w+\.py))", text))
    assert len(calls) >= 4, calls
    for call in sorted(calls):
        done = subprocess.run([sys.executable, *call.split(), "--help"], cwd=REPO,
                              capture_output=True, text=True, timeout=120)  # fmt: skip
        assert done.returncode == 0, f"{call}: {done.stderr[-2000:]}"
