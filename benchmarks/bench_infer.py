"""Inference latency of SafeCast, SafeCast-small, the in-framework CS-LSTM and constant
velocity (paper Table "infer": 10 batches of 128).

Eval mode, no autograd, all modes decoded (SafeCast 9, CS-LSTM 6), at ``--threads`` (2) and at
1 thread. Prints the mean and median milliseconds per batch over ``--batches`` batches after
``--warmup`` warm-up batches (target <= 50 ms per 128-batch; printed, not asserted), and the
full model's p50/p99 latency on 100 single-sample batches (after 10 warm-up calls). The batches
are the SUMO default's test batches (T_h = 16, agents padded per batch by the loader), or with
``--source apolloscape`` the shared ApolloScape files' (``--apollo``; 6 + 6 steps at 2 Hz, so
the models decode 6 steps of 0.5 s: a machine without the SUMO cache, e.g. a GPU one, times
these); any other source of contract batches can be timed with ``benchmark(model, batches)``.
The full model is also exported to ONNX (``safecast.runs.export``) and timed in onnxruntime on
the same batches and threads. The ratios to CS-LSTM are printed twice: from the means above
(each model timed in its own stretch of time), and interleaved (``interleaved_ratio``: the two
models alternate batch by batch), which is the one to read on a machine whose speed drifts.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from benchmarks.compat import find
from safecast.data import SUMODataModule, TrajectoryDataModule, WindowConfig

ConstantVelocity = find("ConstantVelocity")
CSLSTM, CSLSTMConfig = find("CSLSTM"), find("CSLSTMConfig")
SafeCast, SafeCastConfig = find("SafeCast"), find("SafeCastConfig")
parameter_table = find("parameter_table")


APOLLO = (
    Path(__file__).resolve().parents[2] / "shared" / "data" / "apolloscape" / "prediction_train"
)
"""The shared ApolloScape trajectory files (beside the repository)."""


def apollo_module(folder: Path, batch_size: int) -> TrajectoryDataModule:
    """The ApolloScape data module of the files in ``folder`` (validation by vehicle, batches
    of similar agent counts, as the shipped config)."""
    from safecast.data.apolloscape import ApolloScapeDataModule

    return ApolloScapeDataModule(
        paths=[str(folder)], batch_size=batch_size, val_split="vehicles", bucket_by_agents=True
    )


def sumo_batches(count: int, batch_size: int) -> list[dict[str, Tensor]]:
    """The first ``count`` test batches of the SUMO default (simulated and cached on first use)."""
    return test_batches(SUMODataModule(window=WindowConfig(stride=5), batch_size=batch_size), count)


def test_batches(dm: TrajectoryDataModule, count: int) -> list[dict[str, Tensor]]:
    """The first ``count`` test batches of ``dm`` (cycling through them when it has fewer)."""
    dm.prepare_data()
    dm.setup("test")
    batches = list(itertools.islice(dm.test_dataloader(), count))
    return list(itertools.islice(itertools.cycle(batches), count))


SOURCES = {"sumo": (0.2, 25), "apolloscape": (0.5, 6)}
"""The model step (s) and future steps the models decode on each ``--source``."""


def _synchronize() -> None:
    """Wait for queued GPU work, so that a timing covers it (nothing on the CPU)."""
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        torch.cuda.synchronize()


def time_calls(
    call: Callable[[Any], Any], inputs: Iterable[Any], warmup: int, keep: bool = False
) -> dict[str, Any]:
    """Milliseconds per ``call(input)`` (mean, median, min; ``keep``: every call's under
    ``"times"``); the first ``warmup`` calls are run but not timed."""
    times = []
    for i, item in enumerate(inputs):
        _synchronize()
        start = time.perf_counter()
        call(item)
        _synchronize()
        if i >= warmup:
            times.append((time.perf_counter() - start) * 1e3)
    if not times:
        raise ValueError("no timed batches: pass more batches than warm-up batches")
    summary: dict[str, Any] = {
        "mean": statistics.fmean(times), "median": statistics.median(times), "min": min(times),
    }  # fmt: skip
    if keep:
        summary["times"] = times
    return summary


def benchmark(
    model: torch.nn.Module, batches: Iterable[dict[str, Tensor]], warmup: int = 3
) -> dict[str, float]:
    """Milliseconds per batch of ``model`` in eval mode without autograd (:func:`time_calls`)."""
    model.eval()
    with torch.inference_mode():
        return time_calls(model, batches, warmup)


def interleaved_ratio(
    model: torch.nn.Module,
    baseline: torch.nn.Module,
    batches: list[dict[str, Tensor]],
    warmup: int,
    rounds: int = 5,
) -> tuple[float, float, float]:
    """``model``'s time over ``baseline``'s on the same batches, the two alternating batch by
    batch over ``rounds`` rounds so that both see the same machine state: the median of the
    per-round ratios of total times, and the lowest and highest round."""
    pair = (model.eval(), baseline.eval())
    ratios = []
    with torch.inference_mode():
        for m in pair:
            for batch in batches[:warmup]:
                m(batch)
        for _ in range(rounds):
            totals = [0.0, 0.0]
            for batch in batches[warmup:]:
                for i, m in enumerate(pair):
                    totals[i] += time_calls(m, [batch], 0)["mean"]
            ratios.append(totals[0] / totals[1])
    return statistics.median(ratios), min(ratios), max(ratios)


def benchmark_onnx(
    model: torch.nn.Module, batches: list[dict[str, Tensor]], warmup: int, threads: int
) -> dict[str, float]:
    """The same timing for ``model`` exported to ONNX and run by onnxruntime."""
    import contextlib
    import io
    import tempfile
    from pathlib import Path

    import onnxruntime as ort

    from safecast.runs.export import INPUTS, export_onnx

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "model.onnx"
        with contextlib.redirect_stdout(io.StringIO()):  # the exporter's progress lines
            export_onnx(model, path)
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.log_severity_level = 3  # no buffer-reuse notes for the dynamic axes
        session = ort.InferenceSession(str(path), options)
    feeds = [{k: b[k].numpy() for k in INPUTS} for b in batches]
    return time_calls(lambda feed: session.run(None, feed), feeds, warmup)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batches", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu", help="cpu, or cuda where a GPU is present")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of the interleaved ratio")
    parser.add_argument("--source", choices=sorted(SOURCES), default="sumo", help="test batches")
    parser.add_argument("--apollo", type=Path, default=APOLLO, help="ApolloScape trajectory files")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    count = args.warmup + args.batches
    if args.source == "sumo":
        cpu_batches = sumo_batches(count, args.batch_size)
    else:
        cpu_batches = test_batches(apollo_module(args.apollo, args.batch_size), count)
    dt, t_f = SOURCES[args.source]
    batches = [{k: v.to(device) for k, v in b.items()} for b in cpu_batches]
    shape = tuple(batches[0]["hist"].shape)
    print(
        f"device {device}; threads: {args.threads} and 1; {args.source} batch hist {shape}, "
        f"{t_f} future steps of {dt:g} s; all modes decoded (SafeCast 9, CS-LSTM 6)"
    )
    means: dict[tuple[str, int], float] = {}
    built: dict[str, torch.nn.Module] = {}
    models: dict[str, Callable[[], torch.nn.Module]] = {
        "SafeCast-full": lambda: SafeCast(SafeCastConfig(t_f=t_f, dt=dt)),
        "SafeCast-small": lambda: SafeCast(SafeCastConfig(variant="small", t_f=t_f, dt=dt)),
        "CS-LSTM": lambda: CSLSTM(CSLSTMConfig(t_f=t_f, dt=dt)),
        "CV": lambda: ConstantVelocity(dt=dt, t_f=t_f),
    }
    for name, build in models.items():
        torch.manual_seed(0)
        model = built[name] = build()
        params = parameter_table(model)[-1][1]
        model.to(device)
        for threads in dict.fromkeys((args.threads, 1)):
            torch.set_num_threads(threads)
            ms = benchmark(model, batches, args.warmup)
            means[name, threads] = ms["mean"]
            targeted = name.startswith("SafeCast") and threads == args.threads
            print(
                f"{name:14s} {params / 1e3:7.2f} K params, {threads} thread(s): "
                f"mean {ms['mean']:6.1f} ms, median {ms['median']:6.1f} ms, "
                f"min {ms['min']:6.1f} ms per {args.batch_size}-batch"
                + (" (target <= 50 ms)" if targeted else "")
            )
        torch.set_num_threads(args.threads)
        if name == "SafeCast-full":
            singles = [{k: v[i : i + 1] for k, v in batches[0].items()} for i in range(110)]
            model.eval()
            with torch.inference_mode():
                times = time_calls(model, singles, 10, keep=True)["times"]
            cuts = statistics.quantiles(times, n=100)
            print(f"SafeCast-full  batch of 1:     p50 {cuts[49]:6.2f} ms, p99 {cuts[98]:6.2f} ms")
            if device.type == "cpu":
                ms = benchmark_onnx(model.cpu(), cpu_batches, args.warmup, args.threads)
                print(
                    f"SafeCast-full  onnxruntime:   mean {ms['mean']:6.1f} ms, "
                    f"median {ms['median']:6.1f} ms, min {ms['min']:6.1f} ms "
                    f"per {args.batch_size}-batch"
                )
    for threads in dict.fromkeys((args.threads, 1)):
        ratios = ", ".join(
            f"{name} {means[name, threads] / means['CS-LSTM', threads]:.2f}x"
            for name in ("SafeCast-full", "SafeCast-small")
        )
        print(f"against CS-LSTM, {threads} thread(s): {ratios} (paper: 0.54x full)")
    for threads in dict.fromkeys((args.threads, 1)):
        torch.set_num_threads(threads)
        cells = []
        for name in ("SafeCast-full", "SafeCast-small"):
            mid, low, high = interleaved_ratio(
                built[name], built["CS-LSTM"], batches, args.warmup, args.rounds
            )
            cells.append(f"{name} {mid:.2f}x ({low:.2f}-{high:.2f})")
        print(
            f"against CS-LSTM interleaved, {threads} thread(s), median of {args.rounds} rounds "
            f"(range): {', '.join(cells)}"
        )


if __name__ == "__main__":
    main()
