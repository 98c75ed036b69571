"""Training throughput: samples/s of SafeCast's training step (forward, loss, backward and Adam
step, as ``SafeCastModule.training_step`` runs it) on the first training batches of an epoch as
the training loader deals them (its sampler's batching included), on the SUMO default
(T_h = 16, T_f = 25) and, where the shared files exist, real ApolloScape (T_h = T_f = 6,
batched by agent count as ``experiments/apolloscape.yaml`` does), plus the process's peak
resident memory. The optimiser is the module's own (``configure_optimizers``). Printed, not
asserted.
"""

from __future__ import annotations

import argparse
import resource
import sys
from pathlib import Path

import torch
from torch import Tensor

from benchmarks.bench_infer import time_calls
from benchmarks.compat import find, module_optimiser, training_module
from safecast.data import SUMODataModule, TrajectoryDataModule, WindowConfig

SafeCastConfig = find("SafeCastConfig")
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
APOLLO = SHARED / "apolloscape" / "prediction_train"


def first_batches(dm: TrajectoryDataModule, count: int) -> list[dict[str, Tensor]]:
    """The first ``count`` batches of epoch 0 of ``dm``'s training loader."""
    dm.prepare_data()
    dm.setup("fit")
    loader = iter(dm.train_dataloader())
    return [next(loader) for _ in range(count)]


def apollo_module(folder: Path, batch_size: int) -> TrajectoryDataModule:
    from safecast.data.apolloscape import ApolloScapeDataModule

    return ApolloScapeDataModule(
        paths=[str(folder)], batch_size=batch_size, val_split="vehicles", bucket_by_agents=True
    )


def train_step_ms(
    config: SafeCastConfig, batches: list[dict[str, Tensor]], warmup: int
) -> dict[str, float]:
    """Milliseconds per training step of a fresh module (NLL phase, no pre-training)."""
    torch.manual_seed(0)
    horizons = tuple(float(h) for h in range(1, int(config.t_f * config.dt) + 1))
    module = training_module(horizons, model=config, pretrain_epochs=0, rate_hz=1.0 / config.dt)
    module.log = lambda *args, **kwargs: None
    module.train()
    optimiser = module_optimiser(module)

    def step(batch: dict[str, Tensor]) -> None:
        optimiser.zero_grad(set_to_none=True)
        module.training_step(batch, 0).backward()
        optimiser.step()

    return time_calls(step, batches, warmup)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batches", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--sumo-only", action="store_true", help="skip the ApolloScape batches")
    parser.add_argument(
        "--apollo", type=Path, default=APOLLO, help="folder of ApolloScape trajectory files"
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    count = args.warmup + args.batches
    sumo = SUMODataModule(window=WindowConfig(stride=5), batch_size=args.batch_size)
    sources = {"SUMO": (first_batches(sumo, count), SafeCastConfig())}
    if args.apollo.is_dir() and not args.sumo_only:
        apollo = SafeCastConfig(t_f=6, dt=0.5)
        batches = first_batches(apollo_module(args.apollo, args.batch_size), count)
        sources["ApolloScape"] = (batches, apollo)
    elif not args.sumo_only:
        print(f"ApolloScape skipped: no shared files at {args.apollo}")
    print(f"threads: {torch.get_num_threads()}; training step = forward + loss + backward + Adam")
    for name, (batches, config) in sources.items():
        ms = train_step_ms(config, batches, args.warmup)
        agents = [b["hist"].shape[2] for b in batches[args.warmup :]]
        print(
            f"{name:11s} mean {ms['mean']:6.1f} ms per {args.batch_size}-batch step "
            f"({args.batch_size / ms['mean'] * 1e3:4.0f} training samples/s; padded agents per "
            f"batch {min(agents)}-{max(agents)}, mean {sum(agents) / len(agents):.1f})"
        )
    kib = 1024 if sys.platform != "darwin" else 1024**2
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / kib
    print(f"peak resident memory of this process: {peak:.0f} MiB")


if __name__ == "__main__":
    main()
