"""Training throughput: samples/s of SafeCast's training step (forward, loss, backward and Adam
step, as ``SafeCastModule.training_step`` runs it) on SUMO batches (the default's test batches,
T_h = 16, T_f = 25) and, where the shared files exist, real ApolloScape batches (T_h = T_f = 6),
plus the process's peak resident memory. Printed, not asserted.
"""

from __future__ import annotations

import argparse
import resource
import sys
from pathlib import Path

import torch
from torch import Tensor

from benchmarks.bench_infer import sumo_batches, time_calls
from safecast.lit import SafeCastModule
from safecast.model import SafeCastConfig

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
APOLLO = SHARED / "apolloscape" / "prediction_train"


def apollo_batches(count: int, batch_size: int) -> list[dict[str, Tensor]]:
    """The first ``count`` training batches of the shared ApolloScape files (shuffled, seeded)."""
    from safecast.data.apolloscape import ApolloScapeDataModule

    dm = ApolloScapeDataModule(paths=[str(APOLLO)], batch_size=batch_size, val_split="vehicles")
    dm.prepare_data()
    dm.setup("fit")
    loader = iter(dm.train_dataloader())
    return [next(loader) for _ in range(count)]


def train_step_ms(
    config: SafeCastConfig, batches: list[dict[str, Tensor]], warmup: int
) -> dict[str, float]:
    """Milliseconds per training step of a fresh module (NLL phase, no pre-training)."""
    torch.manual_seed(0)
    horizons = tuple(float(h) for h in range(1, int(config.t_f * config.dt) + 1))
    module = SafeCastModule(
        model=config, pretrain_epochs=0, rate_hz=1.0 / config.dt, horizons_s=horizons
    )
    module.log = lambda *args, **kwargs: None
    module.train()
    optimiser = torch.optim.Adam(module.parameters(), lr=1e-3)

    def step(batch: dict[str, Tensor]) -> None:
        optimiser.zero_grad(set_to_none=True)
        module.training_step(batch, 0).backward()
        optimiser.step()

    return time_calls(step, batches, warmup)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batches", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    count = args.warmup + args.batches
    sources = {"SUMO": (sumo_batches(count, args.batch_size), SafeCastConfig())}
    if APOLLO.is_dir():
        apollo = SafeCastConfig(t_f=6, dt=0.5)
        sources["ApolloScape"] = (apollo_batches(count, args.batch_size), apollo)
    else:
        print(f"ApolloScape skipped: no shared files at {APOLLO}")
    print(f"threads: {torch.get_num_threads()}; training step = forward + loss + backward + Adam")
    for name, (batches, config) in sources.items():
        ms = train_step_ms(config, batches, args.warmup)
        shape = tuple(batches[0]["hist"].shape)
        print(
            f"{name:11s} hist {shape}: median {ms['median']:6.1f} ms per step, "
            f"{args.batch_size / ms['median'] * 1e3:6.0f} training samples/s"
        )
    kib = 1024 if sys.platform != "darwin" else 1024**2
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / kib
    print(f"peak resident memory of this process: {peak:.0f} MiB")


if __name__ == "__main__":
    main()
