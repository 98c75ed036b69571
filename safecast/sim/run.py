"""Run SUMO (through libsumo) for each seed of a scenario and write NGSIM raw files, cached.

Files live in ``<out_dir>/<name>-<hash>/<name>_seed<k>.txt``, the hash covering every setting
but the seeds (each file depends only on the settings and its own seed), the SUMO version and
the file format version; ``settings.json`` beside them records what was hashed.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import libsumo
import numpy as np
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from safecast.core.io import cache_root
from safecast.sim import network
from safecast.sim.jitter import track_offsets
from safecast.sim.ngsim_writer import Recording, write
from safecast.sim.scenario import CONGESTED, Scenario

FORMAT_VERSION = 1
TIME_ORIGIN_MS = 1_118_846_980_000
"""Global_Time of frame 1 (ms since the epoch, the morning of the US-101 recordings)."""
VTYPES = ("car", "truck")
NGSIM_CLASS = np.array([2, 3])
_POS, _SPEED, _ACC, _ROAD = (
    libsumo.VAR_POSITION, libsumo.VAR_SPEED, libsumo.VAR_ACCELERATION, libsumo.VAR_ROAD_ID
)  # fmt: skip


def default_cache_dir() -> Path:
    """The simulations' folder in the cache: ``safecast.core.io.cache_root() / "sumo"``."""
    return cache_root() / "sumo"


def settings(s: Scenario) -> dict:
    """What identifies a scenario's files: every setting but the seeds, plus versions."""
    d = asdict(s)
    d.pop("seeds")
    return {"settings": d, "sumo_version": libsumo.getVersion()[1], "format": FORMAT_VERSION}


def scenario_dir(s: Scenario, out_dir: Path | None = None) -> Path:
    """The cache folder of a scenario: ``<out_dir>/<name>-<short hash of settings>``."""
    blob = json.dumps(settings(s), sort_keys=True)
    digest = hashlib.sha256(blob.encode()).hexdigest()[:10]
    return (out_dir or default_cache_dir()) / f"{s.name}-{digest}"


def _sumo_args(s: Scenario, net: Path, routes: Path, seed: int) -> list[str]:
    end = s.warmup_s + s.duration_s
    return [
        "sumo",
        "--net-file", str(net),
        "--route-files", str(routes),
        "--begin", "0",
        "--end", f"{end:.1f}",
        "--step-length", f"{s.step_length}",
        "--lanechange.duration", f"{s.lanechange_duration}",
        "--lanechange.overtake-right", str(s.overtake_right).lower(),
        "--seed", str(seed),
        "--no-step-log", "true",
        "--no-warnings", "true",
        "--duration-log.disable", "true",
    ]  # fmt: skip


def wave_schedule(s: Scenario, seed: int) -> list[tuple[float, float]]:
    """The ``(start, end)`` times (s) of the bottleneck's slow spells (none without waves)."""
    if s.wave_speed is None:
        return []
    rng = np.random.default_rng([seed, 50])
    spells, t, end = [], 0.0, s.warmup_s + s.duration_s
    while True:
        t += s.wave_every_s * rng.uniform(0.5, 1.5)
        if t >= end:
            return spells
        spells.append((t, t + s.wave_length_s * rng.uniform(0.5, 1.5)))


def slow_steps(s: Scenario, seed: int, steps: int) -> np.ndarray:
    """Per simulation step ``0..steps``, whether the bottleneck is in a slow spell."""
    time_s = np.arange(steps + 1) * s.step_length
    slow = np.zeros(steps + 1, dtype=bool)
    for a, b in wave_schedule(s, seed):
        slow |= (a <= time_s) & (time_s < b)
    return slow


def _record(s: Scenario, net: Path, routes: Path, seed: int, bar: Progress) -> Recording:
    """Step SUMO and collect every vehicle inside the window at each 10 Hz frame after warm-up."""
    lay = network.layout(s)
    warm = round(s.warmup_s / s.step_length)
    n_frames = round(s.duration_s * 10)
    last = warm + (n_frames - 1) * s.steps_per_frame
    per_second = round(1.0 / s.step_length)
    task = bar.add_task(f"SUMO {s.name} seed {seed}", total=s.warmup_s + s.duration_s)
    index: dict[str, int] = {}
    types: list[int] = []
    rows: list[tuple[int, int, float, float, float, float]] = []
    slow = slow_steps(s, seed, last)
    libsumo.start(_sumo_args(s, net, routes, seed))
    try:
        libsumo.simulation.subscribe([libsumo.VAR_DEPARTED_VEHICLES_IDS])
        if slow.any():  # the spells switch between exact limits (the network file has 2 decimals)
            libsumo.edge.setMaxSpeed("neck", s.bottleneck_speed)
        for step in range(1, last + 1):
            if slow[step] != slow[step - 1]:  # a spell starts or ends: the limit changes
                libsumo.edge.setMaxSpeed("neck", s.wave_speed if slow[step] else s.bottleneck_speed)
            libsumo.simulationStep()
            for vid in libsumo.simulation.getSubscriptionResults()[
                libsumo.VAR_DEPARTED_VEHICLES_IDS
            ]:
                libsumo.vehicle.subscribe(vid, (_POS, _SPEED, _ACC, _ROAD))
                index[vid] = len(types)
                types.append(VTYPES.index(libsumo.vehicle.getTypeID(vid)))
            if step % per_second == 0:
                bar.update(task, completed=step * s.step_length)
            if step < warm or (step - warm) % s.steps_per_frame:
                continue
            frame = (step - warm) // s.steps_per_frame + 1
            for vid, res in libsumo.vehicle.getAllSubscriptionResults().items():
                x, y = res[_POS]
                if lay.window_start <= x <= lay.window_end and res[_ROAD] != "ramp":
                    rows.append((index[vid], frame, x, y, res[_SPEED], res[_ACC]))
    finally:
        libsumo.close()
    bar.update(task, completed=s.warmup_s + s.duration_s)
    return _to_recording(s, np.array(rows, dtype=np.float64).reshape(-1, 6), types, seed)


def _to_recording(s: Scenario, a: np.ndarray, types: list[int], seed: int) -> Recording:
    """Renumber vehicles 1.. by first frame (then departure), go to the road frame, add noise."""
    sumo_idx, frame = a[:, 0].astype(np.int64), a[:, 1].astype(np.int64)
    first = np.full(len(types), np.iinfo(np.int64).max)
    np.minimum.at(first, sumo_idx, frame)
    seen = np.unique(sumo_idx)
    ngsim_id = np.zeros(len(types), dtype=np.int64)
    ngsim_id[seen[np.lexsort((seen, first[seen]))]] = np.arange(1, len(seen) + 1)
    kind = np.array(types, dtype=np.int64)[sumo_idx]
    length, width = np.array([[t.length, t.width] for t in (s.car, s.truck)])[kind].T
    local_x, local_y = -a[:, 3], a[:, 2] - s.upstream_m
    lane = network.lane_ids(s, local_x)
    if s.noise_std_m > 0:
        rng = np.random.default_rng(seed)
        local_x = local_x + rng.normal(0.0, s.noise_std_m, len(a))
        local_y = local_y + rng.normal(0.0, s.noise_std_m, len(a))
    local_x, local_y = _jittered(s, ngsim_id[sumo_idx], frame, local_x, local_y, seed)
    return Recording(
        vehicle=ngsim_id[sumo_idx],
        frame=frame,
        local_x=local_x,
        local_y=local_y,
        global_x=local_y + s.upstream_m,
        global_y=-local_x,
        length=length,
        width=width,
        v_class=NGSIM_CLASS[kind],
        speed=a[:, 4],
        accel=a[:, 5],
        lane=lane,
    )


def _jittered(
    s: Scenario, vehicle: np.ndarray, frame: np.ndarray, x: np.ndarray, y: np.ndarray, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Positions plus each track's lateral and longitudinal jitter (unchanged without any)."""
    if s.lateral_jitter is None and s.longitudinal_jitter is None:
        return x, y
    rng = np.random.default_rng([seed, 51])
    order = np.lexsort((frame, vehicle))
    out = []
    for values, jitter in ((x, s.lateral_jitter), (y, s.longitudinal_jitter)):
        values = values.copy()
        if jitter is not None:
            values[order] += track_offsets(vehicle[order], jitter, rng)
        out.append(values)
    return out[0], out[1]


def _progress_bar(enabled: bool) -> Progress:
    """A rich bar counting simulated seconds."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} simulated s"),
        TimeRemainingColumn(),
        disable=not enabled,
    )


def simulate(
    scenario: Scenario = CONGESTED, out_dir: Path | None = None, progress: bool = True
) -> list[Path]:
    """One NGSIM raw file per seed of ``scenario``; files already in the cache are reused."""
    folder = scenario_dir(scenario, out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "settings.json").write_text(json.dumps(settings(scenario), indent=2, sort_keys=True))
    paths = [folder / f"{scenario.name}_seed{seed}.txt" for seed in scenario.seeds]
    todo = [(seed, p) for seed, p in zip(scenario.seeds, paths, strict=True) if not p.exists()]
    if todo:
        with _progress_bar(progress) as bar:
            for seed, path in todo:
                s = scenario.for_seed(seed)
                net, routes = network.build(
                    s, folder / "sumo" / (f"seed{seed}" if scenario.vary else "")
                )
                write(_record(s, net, routes, seed, bar), path, TIME_ORIGIN_MS)
    return paths
