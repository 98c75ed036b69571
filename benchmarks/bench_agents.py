"""Cost vs agents: SafeCast forward ms per 128-batch at N = 4 … 48 agents (eval mode, no
autograd, 2 threads) and the fitted growth exponent ``ms ∝ N^k`` (printed, not asserted): on
synthetic highway-like batches of 16 history steps, and, where the shared files exist, on real
ApolloScape batches (6 steps) binned by agent count (128 training windows with
``N_prev < agents <= N``, padded to the bin's largest)."""

from __future__ import annotations

import argparse

import numpy as np
import torch

from benchmarks.bench_infer import APOLLO, apollo_module, benchmark
from benchmarks.compat import find

collate = find("collate")
SafeCast = find("SafeCast")
SafeCastConfig = find("SafeCastConfig")


def synthetic_batch(n: int, batch: int = 128, steps: int = 16, seed: int = 0) -> dict:
    """Agents on three lanes around the target at about 15 m/s, all observed."""
    g = torch.Generator().manual_seed(seed)
    lane = torch.randint(0, 3, (batch, 1, n), generator=g).expand(batch, steps, n).clone()
    t = (torch.arange(steps, dtype=torch.float32) - (steps - 1)).view(1, steps, 1) * 0.2
    hist = torch.zeros(batch, steps, n, 6)
    hist[..., 0] = (lane.float() - 1) * 3.7
    hist[..., 1] = torch.randn(batch, 1, n, generator=g) * 30 + 15 * t
    hist[..., 3] = 15.0
    return {
        "hist": hist,
        "hist_mask": torch.ones(batch, steps, n, dtype=torch.bool),
        "lane": lane,
        "agent_type": torch.ones(batch, n, dtype=torch.int64),
    }


def apollo_bins(agents: list[int], batch: int = 128) -> dict[int, dict]:
    """One real ApolloScape batch per bin ``(previous N, N]`` of agent counts that has
    ``batch`` training windows."""
    dm = apollo_module(APOLLO, batch)
    dm.prepare_data()
    dm.setup("fit")
    train = dm.datasets["train"]
    counts = train.agent_counts()
    rng = np.random.default_rng(0)
    bins, low = {}, 0
    for n in agents:
        pool = np.nonzero((counts > low) & (counts <= n))[0]
        low = n
        if pool.size >= batch:
            bins[n] = collate([train[int(i)] for i in rng.choice(pool, batch, replace=False)])
    return bins


def report(model: SafeCast, batches: dict[int, dict], warmup: int, timed: int, what: str) -> None:
    means = []
    for n, batch in batches.items():
        ms = benchmark(model, [batch] * (warmup + timed), warmup)
        means.append(ms["mean"])
        print(
            f"{what}, N = {n:3d} agents (padded {batch['hist'].shape[2]:2d}): "
            f"mean {ms['mean']:7.1f} ms, median {ms['median']:7.1f} ms per 128-batch"
        )
    agents = list(batches)
    slope = np.polyfit(np.log(agents), np.log(means), 1)[0]
    ratio = means[-1] / means[agents.index(8)] if 8 in agents else float("nan")
    print(
        f"{what}: growth exponent k (ms ∝ N^k over N = {agents[0]}-{agents[-1]}) {slope:.2f}; "
        f"N = {agents[-1]} costs {ratio:.1f}x N = 8"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--agents", type=int, nargs="+", default=[4, 8, 16, 32, 48])
    parser.add_argument("--batches", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--synthetic-only", action="store_true", help="skip the ApolloScape bins")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = SafeCast(SafeCastConfig())
    synthetic = {n: synthetic_batch(n) for n in args.agents}
    report(model, synthetic, args.warmup, args.batches, "synthetic, 16 steps")
    if APOLLO.is_dir() and not args.synthetic_only:
        torch.manual_seed(0)
        apollo = SafeCast(SafeCastConfig(t_f=6, dt=0.5))
        report(apollo, apollo_bins(args.agents), args.warmup, args.batches, "ApolloScape, 6 steps")
    elif not args.synthetic_only:
        print(f"ApolloScape bins skipped: no shared files at {APOLLO}")


if __name__ == "__main__":
    main()
