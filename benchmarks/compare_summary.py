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
    "forward, synthetic 8 agents": re.compile(r"^synthetic.*N =\s+8 agents.*mean\s+([\d.]+) ms"),
    "forward, synthetic 48 agents": re.compile(r"^synthetic.*N =\s+48 agents.*mean\s+([\d.]+) ms"),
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


def summary(times: dict[str, dict[str, dict[int, float]]], revisions: list[str]) -> list[str]:
    """One line per measurement; ``revisions`` in the log's order, the first the base."""
    out = []
    for name, measured in times.items():
        per_revision = {r: measured[r] for r in revisions if r in measured}
        if revisions[0] not in per_revision:
            out.append(f"{name:29s} not measured for {revisions[0]}")
            continue
        base = per_revision[revisions[0]]
        cells = [f"{r} {statistics.median(v.values()):6.1f} ms" for r, v in per_revision.items()]
        for later in list(per_revision)[1:]:
            shared = sorted(set(base) & set(per_revision[later]))
            ratios = [base[k] / per_revision[later][k] for k in shared]
            if not ratios:
                cells.append(f"no repetition of {later} shared with {revisions[0]}")
                continue
            listed = " ".join(f"{x:.2f}" for x in ratios)
            cells.append(f"speed-up of {later} {listed} -> median {statistics.median(ratios):.2f}x")
        out.append(f"{name:29s} " + "; ".join(cells))
    return out


def revisions_of(lines: list[str]) -> list[str]:
    """The revisions in the order the log first names them."""
    found = (HEADER.match(line) for line in lines)
    return list(dict.fromkeys(m.group(1) for m in found if m))


def main() -> None:
    log = sys.stdin.read().splitlines()
    lines = summary(parse(log), revisions_of(log)) if revisions_of(log) else []
    print("summary (medians over repetitions; speed-up = first revision's ms / later one's):")
    print("\n".join(lines) if lines else "no measurements found")


if __name__ == "__main__":
    main()
