"""Cost vs agents: SafeCast forward ms per 128-batch of 16 history steps at N = 4 … 48 agents
(synthetic highway-like batches, eval mode, no autograd, 2 threads) and the fitted growth
exponent ``ms ∝ N^k`` (printed, not asserted)."""

from __future__ import annotations

import argparse

import numpy as np
import torch

from benchmarks.bench_infer import benchmark
from safecast.model import SafeCast, SafeCastConfig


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--agents", type=int, nargs="+", default=[4, 8, 16, 32, 48])
    parser.add_argument("--batches", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = SafeCast(SafeCastConfig())
    means = []
    for n in args.agents:
        batch = synthetic_batch(n)
        ms = benchmark(model, [batch] * (args.warmup + args.batches), args.warmup)
        means.append(ms["mean"])
        print(
            f"N = {n:3d} agents: mean {ms['mean']:7.1f} ms, median {ms['median']:7.1f} ms "
            "per 128-batch"
        )
    slope = np.polyfit(np.log(args.agents), np.log(means), 1)[0]
    print(f"growth exponent k (ms ∝ N^k over N = {args.agents[0]}-{args.agents[-1]}): {slope:.2f}")


if __name__ == "__main__":
    main()
