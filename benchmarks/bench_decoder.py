"""The decoder's written-out recurrence against the ``nn.LSTM`` call it replaces: SafeCast's
forward (eval mode, every mode decoded, SUMO test batches of 128) with
``nn.decoder.repeated_input_lstm`` and with ``lstm(x[:, None].expand(-1, steps, -1))[0]``,
alternating over ``--rounds`` rounds of ``--batches`` batches, at 2 threads and 1 (printed, not
asserted)."""

from __future__ import annotations

import argparse
import statistics
import time

import torch

import safecast.nn.decoder as decoder
from benchmarks.bench_infer import sumo_batches
from safecast.models.safecast import SafeCast, SafeCastConfig

WRITTEN_OUT = decoder.repeated_input_lstm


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
    variants = {"nn.LSTM call": lstm_call, "written out": WRITTEN_OUT}
    for threads in dict.fromkeys((args.threads, 1)):
        torch.set_num_threads(threads)
        times: dict[str, list[float]] = {name: [] for name in variants}
        with torch.inference_mode():
            model(batches[0])
            for _ in range(args.rounds):
                for name, recurrence in variants.items():
                    decoder.repeated_input_lstm = recurrence
                    start = time.perf_counter()
                    for batch in batches[1:]:
                        model(batch)
                    times[name].append((time.perf_counter() - start) * 1e3 / args.batches)
        decoder.repeated_input_lstm = WRITTEN_OUT
        cells = ", ".join(f"{n} {statistics.median(t):6.1f} ms" for n, t in times.items())
        before, after = (statistics.median(t) for t in times.values())
        print(
            f"SafeCast forward, {threads} thread(s), median of {args.rounds} rounds per "
            f"128-batch: {cells} ({after / before - 1:+.0%})"
        )


if __name__ == "__main__":
    main()
