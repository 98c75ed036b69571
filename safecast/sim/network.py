"""The freeway network and its demand, as SUMO plain XML inputs built with ``netconvert``.

Road frame: travel along +x, SUMO's y grows to the left. Every main edge's geometry is its left
road edge (SUMO's default ``spreadType="right"``) at y = 0, so the left road edge is straight and
the recording frame is ``Local_X = -y`` (to the right), ``Local_Y = x - upstream_m``. The on-ramp
joins the rightmost lane of the acceleration-lane edge, which has one lane more than the others.
"""

from __future__ import annotations

import math
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import sumo

from safecast.core.io import atomic_path, atomic_write_text
from safecast.sim.scenario import Scenario, VehicleType

RAMP_ANGLE_DEG = 8.0


@dataclass(frozen=True)
class Layout:
    """x positions (m, SUMO frame) of the nodes along the main road."""

    window_start: float
    merge: float
    accel_end: float
    window_end: float
    bottleneck_start: float
    road_end: float


def layout(s: Scenario) -> Layout:
    """Node positions along the main road for a scenario."""
    start = s.upstream_m
    end = start + s.window_m
    neck = end + s.downstream_m
    return Layout(
        window_start=start,
        merge=start + s.merge_m,
        accel_end=start + s.merge_m + s.accel_lane_m,
        window_end=end,
        bottleneck_start=neck,
        road_end=neck + (s.bottleneck_m if s.bottleneck_speed is not None else 0.0),
    )


def main_edges(s: Scenario) -> list[str]:
    """Main-road edge ids in travel order."""
    edges = ["up", "win1", "acc", "win2", "down"]
    return [*edges, "neck"] if s.bottleneck_speed is not None else edges


def lane_ids(s: Scenario, local_x: np.ndarray) -> np.ndarray:
    """NGSIM lane ids from lateral positions: 1 = leftmost, ``lanes + 1`` = acceleration lane.

    Only the acceleration lane (and the merge junction leading into it) lies right of the main
    lanes inside the window, so the lane follows from ``local_x`` alone and changes when the
    vehicle's front centre crosses the lane marking, as in NGSIM.
    """
    lane = np.floor(local_x / s.lane_width_m).astype(np.int64) + 1
    return np.clip(lane, 1, s.lanes + 1)


def _tool(name: str) -> str:
    return os.path.join(sumo.SUMO_HOME, "bin", name)


def _elements(tag: str, rows: list[dict[str, object]]) -> str:
    """One self-closing XML element per row, attributes in row order."""
    return "".join(
        f"  <{tag} " + " ".join(f"{k}={quoteattr(str(v))}" for k, v in row.items()) + "/>\n"
        for row in rows
    )


def _xml(root: str, tag: str, rows: list[dict[str, object]]) -> str:
    return f"<{root}>\n{_elements(tag, rows)}</{root}>\n"


def _ramp_start(s: Scenario, lay: Layout) -> tuple[float, float]:
    angle = math.radians(RAMP_ANGLE_DEG)
    dy = s.ramp_m * math.sin(angle)
    return lay.merge - s.ramp_m * math.cos(angle), -s.lanes * s.lane_width_m - dy


def _nodes_xml(s: Scenario, lay: Layout) -> str:
    nodes = {
        "A": (0.0, 0.0),
        "B": (lay.window_start, 0.0),
        "M": (lay.merge, 0.0),
        "N": (lay.accel_end, 0.0),
        "E": (lay.window_end, 0.0),
        "F": (lay.bottleneck_start, 0.0),
        "R": _ramp_start(s, lay),
    }
    if s.bottleneck_speed is not None:
        nodes["G"] = (lay.road_end, 0.0)
    rows = [{"id": k, "x": f"{x:.2f}", "y": f"{y:.2f}"} for k, (x, y) in nodes.items()]
    return _xml("nodes", "node", rows)


def _edges_xml(s: Scenario, lay: Layout) -> str:
    n, v = s.lanes, s.speed_limit
    edges = [
        ("up", "A", "B", n, v),
        ("win1", "B", "M", n, v),
        ("acc", "M", "N", n + 1, v),
        ("win2", "N", "E", n, v),
        ("down", "E", "F", n, v),
    ]
    if s.bottleneck_speed is not None:
        edges.append(("neck", "F", "G", n, s.bottleneck_speed))
    rows: list[dict[str, object]] = [
        {"id": e, "from": a, "to": b, "numLanes": k, "speed": f"{sp:.2f}", "priority": 2}
        for e, a, b, k, sp in edges
    ]
    rx, ry = _ramp_start(s, lay)
    ramp_shape = f"{rx:.2f},{ry:.2f} {lay.merge:.2f},{-n * s.lane_width_m:.2f}"
    rows.append(
        {"id": "ramp", "from": "R", "to": "M", "numLanes": 1, "priority": 1,
         "speed": f"{s.ramp_speed_limit:.2f}", "shape": ramp_shape}
    )  # fmt: skip
    for row in rows:
        row["width"] = f"{s.lane_width_m:.2f}"
    return _xml("edges", "edge", rows)


def _connections_xml(s: Scenario) -> str:
    links = [("win1", "acc", i, i + 1) for i in range(s.lanes)]
    links += [("ramp", "acc", 0, 0)]
    links += [("acc", "win2", i + 1, i) for i in range(s.lanes)]
    rows = [{"from": a, "to": b, "fromLane": i, "toLane": j} for a, b, i, j in links]
    return _xml("connections", "connection", rows)


def _vtype(vid: str, vclass: str, t: VehicleType, probability: float) -> dict[str, object]:
    return {
        "id": vid,
        "vClass": vclass,
        "length": t.length,
        "width": t.width,
        "minGap": t.min_gap,
        "accel": t.accel,
        "decel": t.decel,
        "sigma": t.sigma,
        "tau": t.tau,
        "speedFactor": t.speed_factor,
        "maxSpeed": t.max_speed,
        "lcSpeedGain": t.lc_speed_gain,
        "lcSpeedGainRight": t.lc_speed_gain_right,
        "lcKeepRight": t.lc_keep_right,
        "lcAssertive": t.lc_assertive,
        "lcImpatience": t.lc_impatience,
        "probability": f"{probability:.4f}",
    }


def routes_xml(s: Scenario) -> str:
    """Vehicle types (a car/truck distribution) and Poisson flows on the main road and ramp."""
    types = [
        _vtype("car", "passenger", s.car, 1.0 - s.truck_share),
        _vtype("truck", "truck", s.truck, s.truck_share),
    ]
    edges = main_edges(s)
    routes = [
        {"id": "r_main", "edges": " ".join(edges)},
        {"id": "r_ramp", "edges": " ".join(["ramp", *edges[2:]])},
    ]
    flows = [
        {"id": name, "route": f"r_{name}", "type": "mix", "begin": 0,
         "end": f"{s.warmup_s + s.duration_s:.1f}", "period": f"exp({rate / 3600.0:.6f})",
         "departLane": "best", "departSpeed": "max"}
        for name, rate in (("main", s.demand_main), ("ramp", s.demand_ramp))
        if rate > 0
    ]  # fmt: skip
    return (
        f'<routes>\n<vTypeDistribution id="mix">\n{_elements("vType", types)}</vTypeDistribution>\n'
        f"{_elements('route', routes)}{_elements('flow', flows)}</routes>\n"
    )


def build(s: Scenario, folder: Path) -> tuple[Path, Path]:
    """Write plain XML inputs into ``folder``, run netconvert; return (net, routes) paths."""
    folder.mkdir(parents=True, exist_ok=True)
    lay = layout(s)
    net, routes = folder / "freeway.net.xml", folder / "freeway.rou.xml"
    inputs = {
        "freeway.nod.xml": _nodes_xml(s, lay),
        "freeway.edg.xml": _edges_xml(s, lay),
        "freeway.con.xml": _connections_xml(s),
    }
    for name, text in inputs.items():
        atomic_write_text(folder / name, text)
    atomic_write_text(routes, routes_xml(s))
    with atomic_path(net) as tmp_net:
        _netconvert(folder, tmp_net)
    return net, routes


def _netconvert(folder: Path, output: Path) -> None:
    """netconvert of ``folder``'s plain XML inputs into the network file ``output``."""
    args = [
        _tool("netconvert"),
        "--node-files", str(folder / "freeway.nod.xml"),
        "--edge-files", str(folder / "freeway.edg.xml"),
        "--connection-files", str(folder / "freeway.con.xml"),
        "--offset.disable-normalization", "true",
        "--no-turnarounds", "true",
        "--no-warnings", "true",
        "--output-file", str(output),
    ]  # fmt: skip
    subprocess.run(args, check=True, capture_output=True)
