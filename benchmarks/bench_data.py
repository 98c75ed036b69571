"""Preprocessing throughput: raw NGSIM rows/s from file to cached samples (printed only).

Uses one 30-simulated-minute recording of the SUMO default (≈ 1.2 M rows; simulated once and
cached) and times the full path a user's file takes: parse, SI conversion, dense layout,
kinematics, windows, maneuvers, neighbours and the atomic cache write, into a fresh cache.
Then the peak resident memory of that preprocessing, each in a fresh process: for this file and
for the largest real recording (NGSIM or ApolloScape) in the data folder ``SHARED``, when present.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

from safecast.data import NGSIMDataModule, WindowConfig
from safecast.sim import CONGESTED, simulate

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
PEAK = """
import sys, tempfile
from pathlib import Path
from safecast.data import {module}
with tempfile.TemporaryDirectory() as cache:
    {module}(paths=[sys.argv[1]], cache_dir=cache).prepare_data()
status = Path("/proc/self/status").read_text().split()
print(float(status[status.index("VmHWM:") + 1]) / 1024)
"""
"""Preprocess one file in a fresh interpreter and print its peak resident memory (MiB, the
kernel's high-water mark of this process: ``ru_maxrss`` would carry the parent's over exec)."""


def peak_mib(path: Path, module: str) -> float:
    """Peak resident memory (MiB) of a fresh process preprocessing ``path`` with ``module``."""
    code = PEAK.format(module=module)
    done = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"preprocessing {path} failed: {done.stderr[-500:]}")
    return float(done.stdout.split()[-1])


def largest_shared() -> tuple[Path, str] | None:
    """The largest shared real recording and the DataModule that reads it, if any."""
    found = [(p, "NGSIMDataModule") for p in SHARED.glob("ngsim_us101/*.txt")]
    found += [(p, "ApolloScapeDataModule") for p in SHARED.glob("apolloscape/*/*.txt")]
    return max(found, key=lambda f: f[0].stat().st_size) if found else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--file", type=Path, help="an NGSIM raw/CSV file (default: SUMO seed 1)")
    parser.add_argument("--stride", type=int, default=1, help="raw frames between samples")
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
    path = args.file or simulate(replace(CONGESTED, seeds=(1,), duration_s=1800.0))[0]
    rows = sum(1 for line in path.open() if line.strip())
    window = WindowConfig(stride=args.stride)
    print(f"file: {path} ({rows:,} rows, {path.stat().st_size / 1e6:.0f} MB)")
    print(f"window: {asdict(window)}")
    best = float("inf")
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as cache_dir:
            dm = NGSIMDataModule(paths=[str(path)], window=window, cache_dir=cache_dir)
            start = time.perf_counter()
            dm.prepare_data()
            elapsed = time.perf_counter() - start
            best = min(best, elapsed)
            sets, _ = dm.load_file(path)
            samples = sum(len(s) for s in sets)
    print(f"samples: {samples:,}; best of {args.repeat}: {best:.2f} s")
    print(f"throughput: {rows / best:,.0f} raw rows/s (target >= 200,000 on 2 cores)")
    peak = peak_mib(path, "NGSIMDataModule")
    print(f"peak resident memory, preprocessing {path.name}: {peak:.0f} MiB")
    shared = largest_shared()
    if shared is None:
        print(f"no shared recordings under {SHARED}: their peak memory is not measured")
    else:
        file, module = shared
        size = file.stat().st_size / 1e6
        print(
            f"peak resident memory, preprocessing the largest shared recording {file.name} "
            f"({size:.0f} MB, {module}): {peak_mib(file, module):.0f} MiB"
        )


if __name__ == "__main__":
    main()
