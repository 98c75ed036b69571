"""SafeCast beside its baselines on one split: the matrix's test metrics plus parameter counts
and inference time per 128-batch, measured in the same run on the same test batches."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import torch

from safecast.core.io import check_checkpoint
from safecast.evaluation.protocol import Evaluation
from safecast.models.baselines import ConstantVelocity
from safecast.reporting.matrix import (
    code_note,
    collect,
    metric_label,
    safety_markdown,
    summarise,
)
from safecast.reporting.records import METHODS, Cell, selected_checkpoint
from safecast.training.module import SafeCastModule

LATENCY_BATCH = 128
LATENCY_BATCHES = 10
WARMUP_CALLS = 3


def test_batches(argv: Sequence[str], count: int = LATENCY_BATCHES + 1) -> list[dict]:
    """``count`` test batches of 128 samples from the matrix's data config."""
    from safecast.training.cli import lightning_cli

    cli = lightning_cli(
        [*argv, f"--data.init_args.batch_size={LATENCY_BATCH}"], run=False, matrix=True
    )
    datamodule = cli.datamodule
    datamodule.setup("test")
    batches = []
    for batch in datamodule.test_dataloader():
        batches.append(batch)
        if len(batches) == count:
            break
    return batches


@torch.inference_mode()
def ms_per_batch(net: torch.nn.Module, batches: list[dict]) -> float:
    """Mean milliseconds of ``net(batch)`` over ``LATENCY_BATCHES`` calls after
    ``WARMUP_CALLS`` warm-up calls, eval mode; the batches are reused in turn when there are
    fewer."""
    net.eval()
    for _ in range(WARMUP_CALLS):
        net(batches[0])
    times = []
    for i in range(LATENCY_BATCHES):
        batch = batches[(i + 1) % len(batches)]
        start = time.perf_counter()
        net(batch)
        times.append(time.perf_counter() - start)
    return 1000.0 * sum(times) / len(times)


def markdown(argv: Sequence[str], root: Path, cells: Sequence[Cell], reference: str) -> str:
    """RMSE 1–5 s, AVG (WSADE/WSFDE when scored) as mean ± std over seeds, parameters and ms
    per 128-batch of each method's first seed's best checkpoint (an ensemble's: all its
    members' networks, one pass each), constant velocity last."""
    done = collect(root, cells)
    names, table, cv = summarise(done, reference)
    batches = test_batches(argv)
    head = ["Model", *(metric_label(n) for n in names), "parameters", "ms / 128-batch"]
    lines = ["| " + " | ".join(head) + " |", "|---" + "|---:" * (len(head) - 1) + "|"]
    for method, rows in table.items():
        first = done[method][min(done[method])]
        path = selected_checkpoint(root, Cell(method, min(done[method])))
        stored = check_checkpoint(path, "compare")["hyper_parameters"].get("evaluation")
        single = replace(
            Evaluation.of(stored), test_time_mirror=False,
            ensemble_members=tuple(first.get("ensemble_members", [])[1:]),
        )  # fmt: skip
        module = SafeCastModule.load_from_checkpoint(path, map_location="cpu", evaluation=single)
        nets = [module.net, *module.members]
        params = sum(p.numel() for net in nets for p in net.parameters() if p.requires_grad)
        values = [rows[n].formatted() for n in names]
        ms = ms_per_batch(module, batches)
        lines.append(
            f"| {METHODS[method].label} | " + " | ".join(values) + f" | {params:,} | {ms:.1f} |"
        )
    t_f, dt = module.config.t_f, module.config.dt
    cv_ms = ms_per_batch(ConstantVelocity(dt=dt, t_f=t_f), batches)
    cv_values = " | ".join(f"{cv[n]:.3f}" for n in names)
    lines.append(f"| Constant velocity | {cv_values} | 0 | {cv_ms:.2f} |")
    seeds = sorted({s for by_seed in done.values() for s in by_seed})
    threads = torch.get_num_threads()
    lines += [
        "",
        f"Test metrics in metres, mean ± std over seeds {seeds}; time: mean of "
        f"{LATENCY_BATCHES} test batches of {LATENCY_BATCH} after {WARMUP_CALLS} warm-up calls, "
        "eval mode, "
        f"{threads} CPU thread(s), measured in this run.",
        "",
        safety_markdown(done),
        code_note([r for by_seed in done.values() for r in by_seed.values()]),
    ]
    return "\n".join(lines)
