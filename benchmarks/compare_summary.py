"""Summary of ``compare_revisions.sh``'s log (read from stdin): per measurement, each revision's
median over the repetitions and the first revision's time over each later one's in every
repetition (its speed-up there), with their median — the figure to quote, since this machine's
speed drifts between repetitions and the revisions of one repetition share its state."""

from __future__ import annotations

import re
import statistics
import sys
from collections import defaultdict

MEASURES = {
    "SUMO training step": re.compile(r"^SUMO\s+mean\s+([\d.]+) ms"),
    "ApolloScape training step": re.compile(r"^ApolloScape mean\s+([\d.]+) ms"),
    "forward, synthetic 8 agents": re.compile(r"N =\s+8 agents.*mean\s+([\d.]+) ms"),
    "forward, synthetic 48 agents": re.compile(r"N =\s+48 agents.*mean\s+([\d.]+) ms"),
}
HEADER = re.compile(r"^== (\S+) .*repetition (\d+)")


def parse(lines: list[str]) -> dict[str, dict[str, dict[int, float]]]:
    """``{measure: {revision: {repetition: ms}}}`` from the log's lines."""
    times: dict[str, dict[str, dict[int, float]]] = defaultdict(lambda: defaultdict(dict))
    revision, repetition = None, 0
    for line in lines:
        header = HEADER.match(line)
        if header:
            revision, repetition = header.group(1), int(header.group(2))
            continue
        for name, pattern in MEASURES.items():
            found = pattern.search(line)
            if found and revision is not None:
                times[name][revision][repetition] = float(found.group(1))
    return times


def summary(times: dict[str, dict[str, dict[int, float]]]) -> list[str]:
    out = []
    for name, per_revision in times.items():
        revisions = list(per_revision)
        base = per_revision[revisions[0]]
        cells = [f"{r} {statistics.median(per_revision[r].values()):6.1f} ms" for r in revisions]
        for later in revisions[1:]:
            shared = sorted(set(base) & set(per_revision[later]))
            ratios = [base[k] / per_revision[later][k] for k in shared]
            listed = " ".join(f"{x:.2f}" for x in ratios)
            cells.append(f"speed-up of {later} {listed} -> median {statistics.median(ratios):.2f}x")
        out.append(f"{name:29s} " + "; ".join(cells))
    return out


def main() -> None:
    lines = summary(parse(sys.stdin.read().splitlines()))
    print("summary (medians over repetitions; speed-up = first revision's ms / later one's):")
    print("\n".join(lines) if lines else "no measurements found")


if __name__ == "__main__":
    main()
