"""The paper's figures from any checkpoint (``safecast figures``), drawn with matplotlib's Agg
canvas in the target frame (metres; ``x`` lateral, ``y`` along travel).

- ``multimodal_<k>.png`` — paper Fig. "multimodal": history, ground truth and the predicted
  mixture's density (all modes, summed over the future steps; brighter = more probable);
- ``guf_noise.png`` — paper Fig. "distribution": the learned GUF noise ``N(μ, σ_i²)`` per input
  feature of the intention and the safety GAT, σ per feature beside it;
- ``guf_history.png`` — σ_i of every GUF feature per training epoch, from the run's CSV logs
  (``GUFNoiseLog``) found beside the checkpoint;
- ``comparison_<k>.png`` — paper Fig. "visualization": the same scenes forecast by two
  checkpoints side by side (e.g. SafeCast and SafeCast(−RSS));
- ``rmse_horizon.png`` — RMSE per future step of the model and of constant velocity.

Every figure draws the forecast the test metrics score (:func:`forecast`: a ``SafeCastModule``'s
evaluation forecast, with its ``point_forecast``, test-time mirroring and ensemble members); the
RMSE curve (``rmse_horizon.csv`` holds its numbers) and the per-sample errors the scenes are
picked by come from the module's test pass itself (``SafeCastModule.test_pass``: the metric
state of the logged table, over the batches it tested). Scenes are chosen reproducibly
(:func:`pick_scenes`): evenly spaced test indices, the largest errors of the model, or lane
changes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from matplotlib import colormaps

from safecast.core.contract import LatManeuver, collate
from safecast.core.errors import ConfigError
from safecast.core.forecast import Forecast, PointForecast
from safecast.data.dataset import TrajectoryDataset
from safecast.models.safecast import guf_blocks
from safecast.reporting.render import figure, horizon_figure, save_figure
from safecast.reporting.tables import POINT_FORECASTS
from safecast.training.module import TestPass

PICKS = ("index", "error", "lane_change")


def point_kind(module: torch.nn.Module) -> PointForecast:
    """The point forecast ``module`` is scored by (``model.evaluation.point_forecast``; the most
    probable mode for a bare network)."""
    evaluation = getattr(module, "evaluation", None)
    return evaluation.point_forecast if evaluation is not None else "mode"


def forecast(module: torch.nn.Module, samples: Sequence[dict]) -> tuple[dict, Forecast]:
    """The batch of ``samples`` and ``module``'s forecast of it (eval mode, no gradients). For
    a ``SafeCastModule`` that is its evaluation forecast — test-time mirroring and ensemble
    members included, as ``test`` and ``predict`` score it."""
    batch = collate(list(samples))
    module.eval()
    with torch.no_grad():
        return batch, module(batch)


def pick_scenes(
    data: TrajectoryDataset, count: int, how: str, ade: np.ndarray | None = None
) -> list[int]:
    """``count`` test indices: evenly spaced (``index``), the largest per-sample ``ade`` (the
    test pass's, over the samples it scored; ``error``), or evenly spaced lane changes among
    those samples (``lane_change``; an error when there are none)."""
    if how not in PICKS:
        raise ConfigError(f"--pick {how!r}: choose one of {PICKS}")
    if count < 1:
        raise ConfigError(f"--scenes {count}: expected an integer >= 1")
    if len(data) == 0:
        raise ConfigError("the test split has no samples to draw")
    if how == "index":
        return np.unique(np.linspace(0, len(data) - 1, count).round().astype(int)).tolist()
    if ade is None:
        raise ValueError(f"--pick {how} needs the test pass's per-sample ADE")
    if how == "error":
        return np.argsort(-ade, kind="stable")[:count].tolist()
    lat = np.array([int(data[i]["lat_maneuver"]) for i in range(len(ade))])
    changes = np.nonzero(lat != LatManeuver.KEEP)[0]
    if not changes.size:
        raise ConfigError(
            f"--pick lane_change: none of the {len(ade)} test samples changes lane; "
            "use --pick error or --pick index"
        )
    picks = np.linspace(0, changes.size - 1, min(count, changes.size)).round().astype(int)
    return changes[np.unique(picks)].tolist()


def write_figures(
    module: torch.nn.Module,
    data: TrajectoryDataset,
    dt: float,
    out: Path,
    count: int = 2,
    how: str = "error",
    compare: tuple[torch.nn.Module, Sequence[str]] | None = None,
    run: Path | None = None,
    scores: TestPass | None = None,
) -> tuple[list[int], list[Path]]:
    """Every figure of the module docstring for ``count`` scenes picked by ``how``, from
    ``module``'s evaluation forecast (:func:`forecast`); ``compare`` = (a second module, the two
    column labels); ``run``: the run folder whose CSV logs give ``guf_history.png``; ``scores``:
    what ``module``'s test pass saw (default: its ``test_pass``), whose curve and per-sample
    errors the horizon figure and the scene picks use. Also writes ``rmse_horizon.csv`` (the
    curve's numbers). Returns the scenes and the files written."""
    scores = scores or module.test_pass
    if scores is None:
        raise ValueError("write_figures needs a test pass of the module (trainer.test)")
    rows = pick_scenes(data, count, how, scores.sample_ade)
    samples, scenes = [data[i] for i in rows], range(len(rows))
    batch, result = forecast(module, samples)
    kind = point_kind(module)
    written = [
        multimodal_figure(batch, result, k, out / f"multimodal_{k}.png", kind) for k in scenes
    ]
    net = getattr(module, "net", module)
    if guf_blocks(net):
        written.append(guf_figure(net, out / "guf_noise.png"))
    history = guf_history_figure(run_csv_logs(run), out / "guf_history.png") if run else None
    written += [history] if history is not None else []
    if compare is not None:
        other, labels = compare
        outs, kinds = [result, forecast(other, samples)[1]], [kind, point_kind(other)]
        path = out / "comparison.png"
        written.append(comparison_figure(batch, outs, labels[:2], scenes, path, kinds))
    model, cv = scores.rmse_per_step, scores.cv_rmse_per_step
    steps = dt * np.arange(1, model.size + 1)
    written.append(horizon_figure(steps, {"model": (model, None)}, cv, out / "rmse_horizon.png"))
    written.append(horizon_table(model, cv, dt, out / "rmse_horizon.csv"))
    return rows, written


def _mixture_density(out: Forecast, row: int, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Density of the predicted mixture on the grid, summed over future steps."""
    traj = out.traj[row].double()
    weights = out.mode_log_probs()[row].exp().double()
    gx, gy = torch.meshgrid(torch.from_numpy(xs), torch.from_numpy(ys), indexing="xy")
    mx, my, sx, sy, rho = (traj[..., k][..., None, None] for k in range(5))
    zx, zy = (gx - mx) / sx, (gy - my) / sy
    one = 1 - rho.square()
    pdf = torch.exp(-(zx.square() + zy.square() - 2 * rho * zx * zy) / (2 * one))
    pdf = pdf / (2 * np.pi * sx * sy * one.sqrt())
    return (weights[:, None, None, None] * pdf).sum((0, 1)).numpy()


def _scene(ax, batch: dict, row: int, out: Forecast, kind: PointForecast) -> float:
    """Scene ``row`` on ``ax``: every agent's history, the target's true future and its ``kind``
    point forecast in ``out``; returns that forecast's ADE over the observed future steps."""
    hist, mask = batch["hist"][row].numpy(), batch["hist_mask"][row].numpy().astype(bool)
    observed = batch["fut_mask"][row].numpy().astype(bool)
    fut = batch["fut"][row].numpy()[observed]
    labelled = set()
    for n in range(hist.shape[1] - 1, -1, -1):
        seen = mask[:, n]
        if seen.any():
            color, label = ("tab:red", "target history") if n == 0 else ("tab:cyan", "neighbours")
            ax.plot(hist[seen, n, 0], hist[seen, n, 1], "-", color=color, lw=2 if n == 0 else 1,
                    label=None if label in labelled else label)  # fmt: skip
            ax.plot(hist[seen, n, 0][-1:], hist[seen, n, 1][-1:], "o", color=color, ms=3)
            labelled.add(label)
    if fut.size:
        ax.plot(np.r_[0.0, fut[:, 0]], np.r_[0.0, fut[:, 1]], "--", color="white", lw=1.5,
                label="ground truth")  # fmt: skip
    point = out.rows(slice(row, row + 1)).point(kind)[0].numpy()
    ax.plot(point[:, 0], point[:, 1], "-", color="lime", lw=1.5, label=POINT_FORECASTS[kind])
    return float(np.linalg.norm(point[observed] - fut, axis=1).mean())


def multimodal_figure(
    batch: dict, out: Forecast, row: int, path: Path, kind: PointForecast = "mode"
) -> Path:
    """Scene ``row`` with the mixture density of all modes (paper Fig. "multimodal") and the
    ``kind`` point forecast the metrics score."""
    means = out.traj[row, ..., :2].numpy()
    fut = batch["fut"][row].numpy()
    points = np.concatenate([means.reshape(-1, 2), fut, [[0.0, 0.0]]])
    lo, hi = points.min(0) - 4.0, points.max(0) + 4.0
    xs, ys = np.linspace(lo[0], hi[0], 160), np.linspace(lo[1], hi[1], 240)
    density = _mixture_density(out, row, xs, ys)
    fig = figure(5, 8)
    ax = fig.add_subplot()
    ax.imshow(np.sqrt(density), origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]),
              cmap="magma", aspect="auto")  # fmt: skip
    _scene(ax, batch, row, out, kind)
    ax.set(xlim=(xs[0], xs[-1]), ylim=(ys[0], ys[-1]))
    ax.set_title(
        f"predicted mixture ({means.shape[0]} modes), brighter = more probable", fontsize=9
    )
    ax.set(xlabel="lateral x (m)", ylabel="longitudinal y (m)")
    ax.legend(loc="lower right", fontsize=7)
    return save_figure(fig, path)


def guf_figure(net: torch.nn.Module, path: Path) -> Path:
    """The learned GUF noise of the intention and safety GATs (paper Fig. "distribution")."""
    blocks = guf_blocks(net)
    if not blocks:
        raise ValueError("this network has no GUF noise (ablation F or CS-LSTM)")
    fig = figure(11, 3.6 * len(blocks))
    axes = fig.subplots(len(blocks), 2, squeeze=False)
    for (dist, bars), (name, guf, features) in zip(axes, blocks, strict=True):
        mu, sigma = float(guf.mu.detach()), guf.sigma.detach().numpy()
        grid = np.linspace(mu - 4 * sigma.max(), mu + 4 * sigma.max(), 400)
        for label, s in zip(features, sigma, strict=True):
            dist.plot(grid, np.exp(-0.5 * ((grid - mu) / s) ** 2) / (s * np.sqrt(2 * np.pi)),
                      lw=1, label=label)  # fmt: skip
        dist.set_title(f"{name}: p_i ~ N(μ = {mu:.3f}, σ_i²)", fontsize=9)
        dist.set_xlabel("noise on the normalised feature")
        dist.legend(fontsize=6, ncol=2)
        bars.bar(range(len(sigma)), sigma, color="tab:purple")
        bars.set_xticks(range(len(sigma)), features, rotation=45, fontsize=7)
        bars.set_ylabel("σ_i")
        bars.set_title(f"{name}: learned σ per input feature", fontsize=9)
    return save_figure(fig, path)


def run_csv_logs(run: Path) -> list[Path]:
    """A run folder's Lightning CSV logs, ``csv/version_<n>/metrics.csv``, in version order (a
    resumed run writes one per start)."""
    logs = (run / "csv").glob("version_*/metrics.csv")
    return sorted(logs, key=lambda log: int(log.parent.name.removeprefix("version_")))


def guf_history(logs: Sequence[Path]) -> dict[str, dict[str, dict[int, float]]]:
    """``module -> series -> {epoch: value}`` of the ``guf/<module>/<series>`` columns that
    ``GUFNoiseLog`` writes, read from ``logs`` in order: a later log's value for an epoch replaces
    an earlier's (a resumed run logs again the epoch it was stopped in)."""
    read = pd.concat([pd.read_csv(log) for log in logs]) if logs else pd.DataFrame()
    if "epoch" not in read:
        return {}
    guf = read.filter(regex="^guf/").set_index(read.epoch).melt(ignore_index=False).dropna()
    history: dict[str, dict[str, dict[int, float]]] = {}
    for (key, epoch), value in guf.groupby(["variable", "epoch"]).value.last().items():
        _, block, series = key.split("/", 2)
        history.setdefault(block, {}).setdefault(series, {})[int(epoch)] = value
    return history


def guf_history_figure(logs: Sequence[Path], path: Path) -> Path | None:
    """σ_i per training epoch of every GUF feature, one panel per GAT, from ``logs``
    (:func:`guf_history`), ``μ``'s first and last value in each panel's title; None when the
    logs hold no GUF series (ablation F, CS-LSTM, or no ``GUFNoiseLog``)."""
    history = guf_history(logs)
    if not history:
        return None
    fig = figure(6 * len(history), 4.2)
    for k, (block, series) in enumerate(sorted(history.items())):
        ax = fig.add_subplot(1, len(history), k + 1)
        ax.set_prop_cycle(color=[colormaps["tab20"](i) for i in range(20)])
        for name, values in sorted(series.items()):
            if name.startswith("sigma_"):
                epochs = sorted(values)
                ax.plot(epochs, [values[e] for e in epochs], lw=1.2, label=name[len("sigma_") :])
        mu = series.get("mu", {})
        title = f"{block} GAT: σ_i per epoch"
        if mu:
            title += f" (μ {mu[min(mu)]:+.3f} → {mu[max(mu)]:+.3f})"
        ax.set_title(title, fontsize=9)
        ax.set(xlabel="epoch", ylabel="σ_i (normalised feature)")
        ax.grid(True, color="0.9")
        ax.legend(fontsize=6, ncol=2)
    return save_figure(fig, path)


def comparison_figure(
    batch: dict, outs: Sequence[Forecast], labels: Sequence[str], rows: Sequence[int],
    path: Path, kinds: Sequence[PointForecast] | None = None,
) -> Path:  # fmt: skip
    """The scenes ``rows`` forecast by each output in ``outs`` side by side (paper Fig.
    "visualization"): one column per model, its point forecast (``kinds``, the most probable
    mode by default) and the most probable mode's 1σ band."""
    kinds = kinds or ["mode"] * len(outs)
    fig = figure(3.2 * len(outs), 5.5 * len(rows))
    for r, row in enumerate(rows):
        for c, (out, label, kind) in enumerate(zip(outs, labels, kinds, strict=True)):
            ax = fig.add_subplot(len(rows), len(outs), r * len(outs) + c + 1)
            ax.set_facecolor("0.15")
            ade = _scene(ax, batch, row, out, kind)
            best = out.rows(slice(row, row + 1)).most_probable()[0].numpy()
            ax.fill_betweenx(best[:, 1], best[:, 0] - best[:, 2], best[:, 0] + best[:, 2],
                             color="lime", alpha=0.25, lw=0)  # fmt: skip
            ax.set_title(f"{label}\nADE {ade:.2f} m", fontsize=8)
            ax.set_aspect("equal", adjustable="datalim")
            ax.tick_params(labelsize=6)
            if r == 0 and c == 0:
                ax.legend(fontsize=6, loc="lower right")
    return save_figure(fig, path)


def horizon_table(model: np.ndarray, cv: np.ndarray, dt: float, path: Path) -> Path:
    """The RMSE-vs-horizon curve as CSV: ``step, horizon_s, model_rmse, cv_rmse``."""
    step = pd.Index(np.arange(1, model.size + 1), name="step")
    curve = pd.DataFrame({"horizon_s": dt * step, "model_rmse": model, "cv_rmse": cv}, step)
    path.parent.mkdir(parents=True, exist_ok=True)
    curve.to_csv(path, float_format="%.9g")
    return path
