"""``nn.pointwise.elu`` against ``F.elu``: the op alone (forward, and forward with backward) on
the shapes SafeCast gives it, then SafeCast's eval forward (every mode decoded) and training
step (``bench_train``) on SUMO test batches of 128 with each, alternating over ``--rounds``
rounds, at 2 threads and 1 (printed, not asserted)."""

from __future__ import annotations

import argparse
from contextlib import nullcontext

import torch
import torch.nn.functional as F

import safecast.nn.gat as gat
import safecast.nn.pointwise as pointwise
import safecast.nn.temporal as temporal
from benchmarks.alternate import alternating_medians, patched
from benchmarks.bench_infer import sumo_batches, time_calls
from benchmarks.bench_train import train_step_ms
from safecast.models.safecast import SafeCast, SafeCastConfig

SHAPES = {"GAT layer 1 rows": (9710, 128), "GAT layer 2 rows": (2048, 128), "MLP": (1152, 192)}
"""Rows and width of the ELU inputs of one SUMO test batch of 128 (GATs, decoder MLP)."""
VARIANTS = {
    "F.elu": lambda: patched([gat, temporal, pointwise], "elu", F.elu),
    "elu": nullcontext,
}
"""SafeCast's ELUs through ATen's ``F.elu``, and as shipped (``nn.pointwise.elu``)."""


def op_times(repeats: int) -> None:
    for name, shape in SHAPES.items():
        x = torch.randn(*shape, requires_grad=True)
        grad = torch.randn(*shape)
        cells = []
        for label, fn in (("F.elu", F.elu), ("elu", pointwise.elu)):
            with torch.no_grad():
                forward = time_calls(lambda _, fn=fn, x=x: fn(x), range(repeats + 1), 1)["mean"]
            both = time_calls(
                lambda _, fn=fn, x=x, g=grad: fn(x).backward(g), range(repeats + 1), 1
            )["mean"]
            cells.append(f"{label} {forward:5.2f} / {both:5.2f} ms")
        print(f"  {name:17s} {tuple(shape)}: forward / with backward: {', '.join(cells)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batches", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=50, help="calls per op timing")
    args = parser.parse_args()
    batches = sumo_batches(args.batches + 1, 128)
    torch.manual_seed(0)
    model = SafeCast(SafeCastConfig()).eval()

    def forward_ms() -> float:
        with torch.inference_mode():
            return time_calls(model, batches, 1)["mean"]

    def train_ms() -> float:
        return train_step_ms(SafeCastConfig(), batches, len(batches), 1)[0]["mean"]

    for threads in dict.fromkeys((args.threads, 1)):
        torch.set_num_threads(threads)
        print(f"{threads} thread(s):")
        op_times(args.repeats)
        for label, measure in (("eval forward", forward_ms), ("training step", train_ms)):
            before, after = alternating_medians(VARIANTS, measure, args.rounds).values()
            print(
                f"  SafeCast {label:13s} median of {args.rounds} rounds per 128-batch: "
                f"F.elu {before:6.1f} ms, elu {after:6.1f} ms ({after / before - 1:+.0%})"
            )


if __name__ == "__main__":
    main()
