"""Training throughput: samples/s of SafeCast's training step (the training loader dealing the
batch — sampling, building and padding it —, then forward, loss, backward and Adam step, as
``SafeCastModule.training_step`` runs it) on the first training batches of an epoch, on the
SUMO default
(T_h = 16, T_f = 25) and, where the shared files exist, real ApolloScape (T_h = T_f = 6,
batched by agent count as ``experiments/apolloscape.yaml`` does), plus the process's peak
resident memory. The optimiser is the module's own (``configure_optimizers``). Printed, not
asserted.
"""

from __future__ import annotations

import argparse
import resource
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

import torch
from torch import Tensor

from benchmarks.bench_infer import APOLLO, apollo_module, time_calls
from benchmarks.compat import find, module_optimiser, training_module
from safecast.data import SUMODataModule, TrajectoryDataModule, WindowConfig

SafeCastConfig = find("SafeCastConfig")


def training_loader(dm: TrajectoryDataModule) -> Iterator[dict[str, Tensor]]:
    """Epoch 0 of ``dm``'s training loader (files preprocessed and loaded first)."""
    dm.prepare_data()
    dm.setup("fit")
    return iter(dm.train_dataloader())


def train_step_ms(
    config: SafeCastConfig, batches: Iterable[dict[str, Tensor]], count: int, warmup: int
) -> tuple[dict[str, float], list[int]]:
    """Milliseconds per training step of a fresh module (NLL phase, no pre-training) over the
    first ``count`` of ``batches`` (a loader's iterator: fetching each batch is timed too), and
    the padded agent count of each timed batch."""
    loader = iter(batches)
    torch.manual_seed(0)
    horizons = tuple(float(h) for h in range(1, int(config.t_f * config.dt) + 1))
    module = training_module(horizons, config, pretrain_epochs=0)
    module.log = lambda *args, **kwargs: None
    module.train()
    optimiser = module_optimiser(module)

    agents = []

    def step(index: int) -> None:
        batch = next(loader)
        optimiser.zero_grad(set_to_none=True)
        module.training_step(batch, 0).backward()
        optimiser.step()
        if index >= warmup:
            agents.append(batch["hist"].shape[2])

    return time_calls(step, range(count), warmup), agents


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
    sources = {"SUMO": (sumo, SafeCastConfig())}
    if args.apollo.is_dir() and not args.sumo_only:
        apollo = SafeCastConfig(t_f=6, dt=0.5)
        sources["ApolloScape"] = (apollo_module(args.apollo, args.batch_size), apollo)
    elif not args.sumo_only:
        print(f"ApolloScape skipped: no shared files at {args.apollo}")
    print(
        f"threads: {torch.get_num_threads()}; training step = loader's batch + forward + loss + "
        "backward + Adam"
    )
    for name, (dm, config) in sources.items():
        ms, agents = train_step_ms(config, training_loader(dm), count, args.warmup)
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
