"""The tables a run's results lead with, as DataFrames (``safecast.reporting.render`` draws
them): first the paper's table for the dataset — WSADE, WSFDE and ADE/FDE per agent class
(the ApolloScape challenge's columns) where the run scored per-type metrics, else RMSE at each
horizon and their average (the highway tables) — with the constant-velocity references on the
same windows beside the model; then the other errors; then safety and calibration."""

from __future__ import annotations

import re
from collections.abc import Mapping

import pandas as pd

Results = Mapping[str, Mapping[str, float]]
"""``results.json``: per row (``model``, ``constant_velocity``, ``mean_velocity``), metric →
value."""

ROW_NAMES = {
    "model": "SafeCast",
    "constant_velocity": "Constant velocity",
    "mean_velocity": "Constant velocity (mean observed)",
}
PER_TYPE = {
    "wsade": "WSADE", "wsfde": "WSFDE",
    "ade_vehicle": "ADE vehicle", "fde_vehicle": "FDE vehicle",
    "ade_pedestrian": "ADE pedestrian", "fde_pedestrian": "FDE pedestrian",
    "ade_bicycle": "ADE bicycle", "fde_bicycle": "FDE bicycle",
}  # fmt: skip
"""The ApolloScape challenge's columns."""
SAFETY = {
    "rss_violation": "RSS violations, forecast",
    "rss_violation_true": "RSS violations, true future",
    "collision": "collisions, forecast",
    "collision_true": "collisions, true future",
    "cover1sigma": "in 1σ ellipse (nominal 39.3 %)",
    "cover2sigma": "in 2σ ellipse (nominal 86.5 %)",
    "mixture_cover1sigma": "in mixture's 39.3 % region",
    "mixture_cover2sigma": "in mixture's 86.5 % region",
}
"""Safety and calibration metrics (fractions) and their column names."""
RMSE_HORIZON = re.compile(r"^rmse_(\d+(?:\.\d+)?)s$")
"""A metric name of the RMSE at one horizon; its group is the horizon in seconds."""


def rmse_columns(values: Mapping[str, float]) -> dict[str, str]:
    """The RMSE per horizon in ``values`` (by horizon) and their average, with headings."""
    horizons = sorted((float(m.group(1)), k) for k in values if (m := RMSE_HORIZON.match(k)))
    return {key: f"{h:g} s" for h, key in horizons} | {"rmse_avg": "AVG"}


def per_type(values: Mapping[str, float]) -> bool:
    """Whether ``values`` hold the challenge's per-type metrics (an ApolloScape-style run)."""
    return "wsade" in values


def metric_table(results: Results, columns: Mapping[str, str], scale: float = 1.0) -> pd.DataFrame:
    """One row per entry of ``results`` (named by :data:`ROW_NAMES`), the ``columns`` (metric →
    heading) times ``scale``; a metric a row lacks is NaN."""
    rows = {
        ROW_NAMES.get(name, name): [values.get(key, float("nan")) * scale for key in columns]
        for name, values in results.items()
    }
    table = pd.DataFrame.from_dict(rows, orient="index", columns=list(columns.values()))
    table.index.name = "Model"
    return table.astype(float)


def _model(results: Results) -> Mapping[str, float]:
    return results.get("model") or next(iter(results.values()))


def headline(results: Results) -> pd.DataFrame:
    """The dataset's own table: the challenge's columns, or RMSE per horizon and AVG."""
    values = _model(results)
    return metric_table(results, PER_TYPE if per_type(values) else rmse_columns(values))


def other_errors(results: Results) -> pd.DataFrame:
    """The errors the headline leaves out: RMSE per horizon (ApolloScape-style runs), ADE and
    FDE over every agent, and the mixture's negative log-likelihood."""
    values = _model(results)
    rmse = {k: f"RMSE {v}" for k, v in rmse_columns(values).items()} if per_type(values) else {}
    return metric_table(results, rmse | {"ade": "ADE", "fde": "FDE", "nll": "NLL"})


def safety(results: Results) -> pd.DataFrame:
    """Safety and calibration in % (:data:`SAFETY`): the fraction of future steps that violate an
    RSS safe distance to another agent's true future position and at which the target's box
    overlaps another agent's box there (forecast and true future each), and the fraction of true
    points inside the most probable mode's 1σ/2σ ellipses and inside the mixture's
    highest-density regions of the same masses (— where a row has no such value, e.g. the
    deterministic references)."""
    return metric_table(results, SAFETY, scale=100.0)


def headline_title(results: Results) -> str:
    """What :func:`headline` holds, in a few words."""
    if per_type(_model(results)):
        return "ApolloScape metrics (m): WSADE, WSFDE and ADE/FDE per class"
    return "RMSE (m) per horizon"
