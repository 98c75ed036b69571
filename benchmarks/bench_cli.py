"""How fast the command line answers: the wall time of ``safecast --version``, ``--help`` and
every ``safecast <command> --help``, each a fresh interpreter (``python -m safecast.cli``), best
and median of ``--repeat`` runs (target <= 1.5 s on an idle 2-core machine; printed, not
asserted).

``--tree`` times another checkout's code (``python -m`` runs the package of the working
directory), e.g. a worktree of an older commit for a before/after figure on the same machine::

    git worktree add /tmp/before ecb7b32
    python -m benchmarks.bench_cli --tree /tmp/before
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

COMMANDS = (
    "fit", "test", "run", "ablation", "kfold", "simulate", "data-stats", "params", "export",
    "figures", "ensemble", "evaluate-apolloscape", "tables",
)  # fmt: skip
"""The commands whose ``--help`` is timed (a command the tree lacks is skipped)."""
TARGET_S = 1.5


def seconds(tree: Path, argv: list[str], repeat: int) -> list[float] | None:
    """Wall times of ``python -m safecast.cli *argv`` in ``tree``; None if the command fails."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "safecast.cli", *argv], cwd=tree, capture_output=True
        )
        times.append(time.perf_counter() - start)
        if done.returncode != 0:
            return None
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tree", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print(f"tree {args.tree}; best and median of {args.repeat} fresh interpreters")
    lines = [["--version"], ["--help"], *([command, "--help"] for command in COMMANDS)]
    for argv in lines:
        times = seconds(args.tree, argv, args.repeat)
        label = "safecast " + " ".join(argv)
        if times is None:
            print(f"{label:36} (fails in this tree)")
            continue
        best, median = min(times), statistics.median(times)
        mark = "" if median <= TARGET_S else f"  (target <= {TARGET_S} s)"
        print(f"{label:36} best {best:5.2f} s, median {median:5.2f} s{mark}")


if __name__ == "__main__":
    main()
