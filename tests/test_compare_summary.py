"""``benchmarks.compare_summary``: medians per revision and per-repetition speed-ups from a
``compare_revisions.sh`` log."""

from __future__ import annotations

from benchmarks.compare_summary import parse, revisions_of, summary

LOG = """\
== old (aaaaaaa), repetition 1
SUMO        mean  300.0 ms per 128-batch step ( 427 training samples/s; ...)
synthetic, 16 steps, N =   8 agents (padded  8): mean   100.0 ms, median    99.0 ms per 128-batch
== new (bbbbbbb), repetition 1
SUMO        mean  200.0 ms per 128-batch step ( 640 training samples/s; ...)
synthetic, 16 steps, N =   8 agents (padded  8): mean    80.0 ms, median    79.0 ms per 128-batch
== old (aaaaaaa), repetition 2
SUMO        mean  400.0 ms per 128-batch step
== new (bbbbbbb), repetition 2
SUMO        mean  100.0 ms per 128-batch step
== old (aaaaaaa), repetition 3
SUMO        mean  330.0 ms per 128-batch step
== new (bbbbbbb), repetition 3
SUMO        mean  300.0 ms per 128-batch step
"""


def test_speed_up_is_the_median_of_the_per_repetition_ratios() -> None:
    times = parse(LOG.splitlines())
    assert times["SUMO training step"]["old"] == {1: 300.0, 2: 400.0, 3: 330.0}
    assert revisions_of(LOG.splitlines()) == ["old", "new"]
    lines = summary(times, ["old", "new"])
    sumo = next(line for line in lines if line.startswith("SUMO"))
    assert "old  330.0 ms" in sumo and "new  200.0 ms" in sumo
    assert "1.50 4.00 1.10 -> median 1.50x" in sumo
    forward = next(line for line in lines if line.startswith("forward, synthetic 8"))
    assert "1.25 -> median 1.25x" in forward
    assert not any(line.startswith("ApolloScape") for line in lines)


def test_a_measurement_the_base_lacks_is_named_not_divided() -> None:
    log = [*LOG.splitlines(), "== new (bbbbbbb), repetition 1", "ApolloScape mean  100.0 ms"]
    lines = summary(parse(log), revisions_of(log))
    assert any("ApolloScape" in line and "not measured for old" in line for line in lines)
