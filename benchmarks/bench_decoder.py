"""The decoder's written-out recurrence against the ``nn.LSTM`` call it replaces: SafeCast's
forward (eval mode, every mode decoded, SUMO test batches of 128) with
``nn.decoder.repeated_input_lstm`` and with ``lstm(x[:, None].expand(-1, steps, -1))[0]``,
alternating over ``--rounds`` rounds of ``--batches`` batches, at 2 threads and 1 (printed, not
asserted)."""

from __future__ import annotations

import argparse
from contextlib import nullcontext

import torch

import safecast.nn.decoder as decoder
from benchmarks.alternate import alternating_medians, patched
from benchmarks.bench_infer import sumo_batches, time_calls
from safecast.models.safecast import SafeCast, SafeCastConfig


def lstm_call(lstm: torch.nn.LSTM, x: torch.Tensor, steps: int) -> torch.Tensor:
    return lstm(x[:, None].expand(-1, steps, -1))[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batches", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    batches = sumo_batches(args.batches + 1, 128)
    torch.manual_seed(0)
    model = SafeCast(SafeCastConfig()).eval()
    variants = {
        "nn.LSTM call": lambda: patched([decoder], "repeated_input_lstm", lstm_call),
        "written out": nullcontext,
    }

    def forward_ms() -> float:
        return time_calls(model, batches, 1)["mean"]

    for threads in dict.fromkeys((args.threads, 1)):
        torch.set_num_threads(threads)
        with torch.inference_mode():
            medians = alternating_medians(variants, forward_ms, args.rounds)
        cells = ", ".join(f"{n} {t:6.1f} ms" for n, t in medians.items())
        before, after = medians.values()
        print(
            f"SafeCast forward, {threads} thread(s), median of {args.rounds} rounds per "
            f"128-batch: {cells} ({after / before - 1:+.0%})"
        )


if __name__ == "__main__":
    main()
