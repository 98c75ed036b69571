"""Dataset statistics printed by ``safecast data-stats`` (and the main job).

Besides the counts over every recording, a per-file plausibility table: speeds and
accelerations (:mod:`safecast.data.plausibility`), frame gaps and dropped rows by cause, kept
in each file's cache entry and loaded with it, so what a reader dropped is shown on every run.
"""

from __future__ import annotations

import numpy as np
from rich.console import Console
from rich.table import Table

from safecast.core.contract import AgentType, LatManeuver, LonManeuver
from safecast.data.datamodule import SPLITS, TrajectoryDataModule


def _percentiles(values: np.ndarray, points: dict[str, float]) -> dict[str, float]:
    """Named percentiles; 0 for every name when there are no values (no recording, no sample)."""
    if not values.size:
        return dict.fromkeys(points, 0.0)
    return {name: float(np.percentile(values, p)) for name, p in points.items()}


def dataset_stats(dm: TrajectoryDataModule) -> dict[str, object]:
    """Counts over every recording of a set-up DataModule (all splits unless stated)."""
    dm.setup()
    per_split = {name: len(dm.datasets[name]) for name in SPLITS}
    vehicles = sum(int(s.dense.vehicle_id.size) for s in dm.sets)
    lane_changes, speeds, nbr_counts, travelled = 0, [], [], 0.0
    lat = np.zeros(len(LatManeuver), np.int64)
    lon = np.zeros(len(LonManeuver), np.int64)
    types = np.zeros(len(AgentType), np.int64)
    for sset in dm.sets:
        d = sset.dense
        same_vehicle = np.ones(d.valid.size, bool)
        same_vehicle[d.start] = False
        pair = same_vehicle[1:] & d.valid[1:] & d.valid[:-1]
        changed = (d.lane[1:] != d.lane[:-1]) & (d.lane[1:] >= 0) & (d.lane[:-1] >= 0)
        lane_changes += int((pair & changed).sum())
        step = np.hypot(*(d.pos[1:] - d.pos[:-1]).T)
        travelled += float(np.nansum(np.where(pair, step, 0.0)))
        speeds.append(np.hypot(d.kin[d.valid, 2], d.kin[d.valid, 3]))
        nbr_counts.append(np.diff(sset.nbr_ptr))
        lat += np.bincount(sset.lat, minlength=lat.size)
        lon += np.bincount(sset.lon, minlength=lon.size)
        types += np.bincount(d.vehicle_type[sset.target], minlength=types.size)
    by_split = {}
    for name in SPLITS:
        ds = dm.datasets[name]
        codes = np.concatenate(
            [dm.sets[k].dense.vehicle_type[dm.sets[k].target[ds.local[ds.recording == k]]]
             for k in range(len(dm.sets))] or [np.zeros(0, np.int64)]
        )  # fmt: skip
        counts = np.bincount(codes, minlength=types.size)
        by_split[f"{name}_targets_by_type"] = {
            t.name.lower(): int(counts[t]) for t in AgentType if types[t]
        }
    speed = np.concatenate(speeds) if speeds else np.zeros(0)
    nbrs = np.concatenate(nbr_counts) if nbr_counts else np.zeros(0)
    return {
        "recordings": len(dm.sets),
        "vehicles": vehicles,
        "samples": per_split,
        "lane_changes": lane_changes,
        "lane_changes_per_veh_km": lane_changes / max(travelled / 1000.0, 1e-9),
        "targets_by_type": {t.name.lower(): int(types[t]) for t in AgentType if types[t]},
        **by_split,
        "lat_maneuvers": {m.name.lower(): int(lat[m]) for m in LatManeuver},
        "lon_maneuvers": {m.name.lower(): int(lon[m]) for m in LonManeuver},
        "neighbours": _percentiles(nbrs, {"min": 0, "p50": 50, "p90": 90, "max": 100}),
        "mean_neighbours": float(nbrs.mean()) if nbrs.size else 0.0,
        "speed_m_s": _percentiles(speed, {"p1": 1, "p10": 10, "p50": 50, "p90": 90, "p99": 99}),
        "plausibility": plausibility(dm),
    }


def plausibility(dm: TrajectoryDataModule) -> dict[str, dict[str, object]]:
    """Per source file: its plausibility summary and drop report, as loaded by ``dm.setup``."""
    return {
        path.name: {**extra.get("plausibility", {}), "drops": extra.get("drops", {})}
        for path, extra in dm.extras.items()
    }


def print_stats(stats: dict[str, object], console: Console | None = None) -> None:
    console = console or Console()
    table = Table(title="Dataset statistics", show_header=True)
    table.add_column("quantity")
    table.add_column("value")
    for key, value in stats.items():
        if key == "plausibility":
            continue
        if isinstance(value, dict):
            text = ", ".join(f"{k}={v:.1f}" if isinstance(v, float) else f"{k}={v}"
                             for k, v in value.items())  # fmt: skip
        else:
            text = f"{value:.3f}" if isinstance(value, float) else str(value)
        table.add_row(key.replace("_", " "), text)
    console.print(table)
    if stats.get("plausibility"):
        console.print(plausibility_table(stats["plausibility"]))


def _number(value: object) -> str:
    return "-" if value is None else f"{value:.1f}"


def plausibility_table(files: dict[str, dict[str, object]]) -> Table:
    """One row per file: speeds p50/p99/max, |accel| p99/max, frame gaps, drops by cause."""
    table = Table(title="Plausibility", show_header=True)
    columns = (
        "file", "rows kept/read", "samples", "speed p50/p99/max m/s", "|accel| p99/max m/s²",
        "frame gaps (longest s)", "dropped rows by cause",
    )  # fmt: skip
    for column in columns:
        table.add_column(column)
    for name, info in files.items():
        drops = info.get("drops", {})
        speed, accel = info.get("speed_m_s", {}), info.get("abs_accel_m_s2", {})
        causes = {**drops.get("dropped", {}), **{f"kept, {k}": v for k, v in
                                                 drops.get("flagged", {}).items()}}  # fmt: skip
        table.add_row(
            name,
            f"{info.get('rows', 0)}/{drops.get('total_rows', '-')}",
            str(info.get("samples", 0)),
            "/".join(_number(speed.get(k)) for k in ("p50", "p99", "max")),
            "/".join(_number(accel.get(k)) for k in ("p99", "max")),
            f"{info.get('frame_gaps', 0)} ({_number(info.get('longest_gap_s'))})",
            "; ".join(f"{k}: {v}" for k, v in causes.items()) or "none",
        )
    return table
