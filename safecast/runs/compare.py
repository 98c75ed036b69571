"""SafeCast beside its baselines on one split: parameter counts and inference time per
128-batch of every method, measured in the same run on the same test batches, for the compare
table (``safecast.reporting.compare_table``)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch

from safecast.evaluation.protocol import Evaluation
from safecast.models.baselines import ConstantVelocity
from safecast.reporting.records import Cell, selected_checkpoint
from safecast.runs.matrix_options import MATRIX_OPTIONS
from safecast.training.checkpoints import read_checkpoint
from safecast.training.fingerprint import code_version, machine
from safecast.training.loading import load_module

LATENCY_BATCH = 128
LATENCY_BATCHES = 10
WARMUP_CALLS = 3


def test_batches(argv: Sequence[str], count: int = LATENCY_BATCHES + 1) -> list[dict]:
    """``count`` test batches of 128 samples from the matrix's data config."""
    from safecast.training.cli import lightning_cli

    cli = lightning_cli(
        [*argv, f"--data.init_args.batch_size={LATENCY_BATCH}"], run=False, extra=MATRIX_OPTIONS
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


def timings(
    argv: Sequence[str], root: Path, done: Sequence[tuple[Cell, dict[str, Any]]]
) -> dict[str, Any]:
    """The record ``compare.json``: parameters and ms per 128-batch of each finished method's
    (``done``: the finished cells with their records) first seed's selected checkpoint (an
    ensemble's: all its members' networks, one pass each) and of constant velocity, all timed
    now on the same test batches, with the machine and code they were timed on."""
    batches = test_batches(argv)
    first: dict[str, tuple[int, dict[str, Any]]] = {}
    for cell, record in done:
        if cell.method not in first or cell.seed < first[cell.method][0]:
            first[cell.method] = (cell.seed, record)
    models = {}
    for method, (seed, record) in first.items():
        path = selected_checkpoint(root, Cell(method, seed))
        stored = read_checkpoint(path, "compare")["hyper_parameters"].get("evaluation")
        single = replace(
            Evaluation.of(stored), test_time_mirror=False,
            ensemble_members=tuple(record.get("ensemble_members", [])[1:]),
        )  # fmt: skip
        module = load_module(path, evaluation=single.to_dict())
        nets = [module.net, *module.members]
        params = sum(p.numel() for net in nets for p in net.parameters() if p.requires_grad)
        ms = ms_per_batch(module, batches)
        models[method] = {"seed": seed, "parameters": params, "ms_per_batch": ms}
    cv = ConstantVelocity(dt=module.net.config.dt, t_f=module.net.config.t_f)
    return {
        "batch_size": LATENCY_BATCH, "batches": LATENCY_BATCHES, "warmup_calls": WARMUP_CALLS,
        "threads": torch.get_num_threads(), "models": models,
        "constant_velocity": {"parameters": 0, "ms_per_batch": ms_per_batch(cv, batches)},
        "machine": machine(), "code": code_version(),
    }  # fmt: skip
