"""``safecast predict`` output: every sample's modes in the target and the dataset frame.

``PredictionWriter`` writes ``<output_dir>/predictions.npz`` with, for S samples, M modes
(9 = lateral × 3 + longitudinal, or 1 under ablation D) and T_f future steps:

============== ================ =========================================================
key            shape            meaning
============== ================ =========================================================
meta           [S, 3] int64     recording index, vehicle id, frame id of the last observed step
recordings     [R] str          recording names (``meta[:, 0]`` indexes them; unique)
mode_prob      [S, M] float32   P(mode) = P(lat) P(lon)
traj_target    [S, M, T_f, 5]   mu_x, mu_y, sigma_x, sigma_y, rho in the target frame (m)
traj_dataset   [S, M, T_f, 5]   the same Gaussians in the dataset frame (m)
point_dataset  [S, T_f, 2]      the point forecast (``model.evaluation.point_forecast``)
origin         [S, 2] float64   target position at t in the dataset frame
heading        [S] float64      rotation a with p_target = R(a) (p_dataset - origin)
agent_type     [S] int64        the target's AgentType code
fut_dataset    [S, T_f, 2]      the true future in the dataset frame (NaN where unobserved)
============== ================ =========================================================

With ``apolloscape=True`` it also writes, per recording, the ApolloScape challenge's result file
``<output_dir>/apolloscape/<recording>_result.txt`` (the point forecast, one line per
target and future frame; ``safecast.evaluation.apolloscape``) and the matching ground truth
``<recording>_gt.txt`` with its ``<recording>_considered.txt`` (per block, the targets forecast
in it), which ``safecast evaluate-apolloscape`` scores by the challenge's rules. Recording names
are the source files' paths relative to their common folder, so two files of one name in two
folders stay apart. Use ``--data.init_args.stride 6`` for the challenge's blocks (one prediction
per object and frame).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import BasePredictionWriter

from safecast.core.errors import ConfigError
from safecast.core.io import check_output_folder
from safecast.data.dataset import TrajectoryDataset
from safecast.evaluation.apolloscape import write_considered, write_result
from safecast.training.notes import note


def _inverse_rotation(heading: np.ndarray) -> np.ndarray:
    """``R(a)ᵀ`` per sample, ``[S, 2, 2]``."""
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)


def points_to_dataset_frame(xy: np.ndarray, origin: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Target-frame points ``[S, ..., 2]`` back to the dataset frame: ``R(a)ᵀ p + origin``."""
    extra = (1,) * (xy.ndim - 2)
    inverse = _inverse_rotation(heading).reshape(len(xy), *extra, 2, 2)
    return (inverse @ xy[..., None])[..., 0] + origin.reshape(len(xy), *extra, 2)


def to_dataset_frame(traj: np.ndarray, origin: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Rotate Gaussians [S, M, T, 5] back: mean R(a)ᵀ μ + origin, covariance R(a)ᵀ Σ R(a)."""
    inverse = _inverse_rotation(heading)[:, None, None]
    mean = points_to_dataset_frame(traj[..., :2], origin, heading)
    sx, sy, rho = traj[..., 2], traj[..., 3], traj[..., 4]
    cov = np.stack(
        [np.stack([sx * sx, rho * sx * sy], -1), np.stack([rho * sx * sy, sy * sy], -1)], -2
    )
    cov = inverse @ cov @ np.swapaxes(inverse, -1, -2)
    sx2, sy2 = np.sqrt(cov[..., 0, 0]), np.sqrt(cov[..., 1, 1])
    rho2 = cov[..., 0, 1] / (sx2 * sy2)
    return np.concatenate([mean, sx2[..., None], sy2[..., None], rho2[..., None]], -1)


OWN_OUTPUTS = ("predictions.npz", "apolloscape")
"""What the writer puts in its folder (``overwrite`` replaces exactly these)."""
CHALLENGE_FILE = re.compile(r".+_(result|gt|considered)\.txt")
"""The files the writer puts in ``apolloscape/`` (one triple per recording)."""


def remove_own_outputs(folder: Path) -> list[Path]:
    """Delete what a :class:`PredictionWriter` wrote in ``folder`` (``predictions.npz`` and the
    challenge files in ``apolloscape/``); return the other entries of ``apolloscape/`` (a file
    put there by hand), which stay."""
    (folder / "predictions.npz").unlink(missing_ok=True)
    challenge = folder / "apolloscape"
    if challenge.is_symlink() or challenge.is_file():
        challenge.unlink()
    if not challenge.is_dir():
        return []
    kept = []
    for path in sorted(challenge.iterdir()):
        if path.is_file() and not path.is_symlink() and CHALLENGE_FILE.fullmatch(path.name):
            path.unlink()
        else:
            kept.append(path)
    if not kept:
        challenge.rmdir()
    return kept


class PredictionWriter(BasePredictionWriter):
    """Collects ``predict_step`` outputs and writes the documented ``predictions.npz``.

    ``output_dir`` must be empty or absent: a folder that holds files is refused (before the
    predict pass) unless ``overwrite``, which replaces the writer's own outputs there. Under DDP
    each rank saves its shard and rank 0 joins them into one file.
    """

    def __init__(
        self, output_dir: str = "outputs/predictions", apolloscape: bool = False,
        overwrite: bool = False,
    ) -> None:  # fmt: skip
        super().__init__(write_interval="epoch")
        self.output_dir = Path(output_dir)
        self.apolloscape = apolloscape
        self.overwrite = overwrite

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if stage != "predict":
            return
        if self.apolloscape:
            datamodule = trainer.datamodule
            span = datamodule.window.step * datamodule.window.fut_len
            check_blocks(datamodule.datasets["test"], datamodule.recording_names(), span)
        if trainer.global_rank != 0:
            return
        folder = check_output_folder(self.output_dir, "PredictionWriter output_dir")
        held = sorted(p.name for p in folder.iterdir())
        if held and not self.overwrite:
            raise ConfigError(
                f"PredictionWriter output_dir {folder} is not empty ({', '.join(held[:5])}): "
                "choose another folder, or set --trainer.callbacks.overwrite=true to replace "
                f"{' and '.join(OWN_OUTPUTS)} there"
            )
        kept = remove_own_outputs(folder)
        if kept:
            note(f"overwrite: kept {', '.join(map(str, kept))}, which the writer does not write")

    def write_on_epoch_end(
        self,
        trainer: L.Trainer,
        pl_module: L.LightningModule,
        predictions: Any,
        batch_indices: Any,
    ) -> None:
        batches = (
            predictions[0] if predictions and isinstance(predictions[0], list) else predictions
        )
        joined = {k: torch.cat([b[k] for b in batches]).cpu().numpy() for k in batches[0]}
        if trainer.world_size > 1:
            joined = self._gather(trainer, joined)
            if joined is None:
                return
        self._write(trainer, joined)

    def _gather(
        self, trainer: L.Trainer, joined: dict[str, np.ndarray]
    ) -> dict[str, np.ndarray] | None:
        """Every rank's shard joined on rank 0 (ordered by recording, vehicle and frame); None
        on the other ranks."""
        shards = self.output_dir / ".shards"
        shards.mkdir(parents=True, exist_ok=True)
        np.savez(shards / f"rank{trainer.global_rank}.npz", **joined)
        trainer.strategy.barrier("prediction_shards")
        if trainer.global_rank != 0:
            return None
        parts = [dict(np.load(shards / f"rank{r}.npz")) for r in range(trainer.world_size)]
        shutil.rmtree(shards)
        merged = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        meta = merged["meta"]
        _, first = np.unique(meta, axis=0, return_index=True)
        order = first[np.lexsort(meta[first].T[::-1])]
        return {k: v[order] for k, v in merged.items()}

    def _write(self, trainer: L.Trainer, joined: dict[str, np.ndarray]) -> None:
        traj = joined["traj"].astype(np.float64)
        dataset_traj = to_dataset_frame(traj, joined["origin"], joined["heading"])
        datamodule = trainer.datamodule
        names = datamodule.recording_names() if hasattr(datamodule, "recording_names") else []
        fut = np.where(joined["fut_mask"][..., None], joined["fut"], np.nan).astype(np.float64)
        fut_dataset = points_to_dataset_frame(fut, joined["origin"], joined["heading"])
        point = joined["point"].astype(np.float64)
        point_dataset = points_to_dataset_frame(point, joined["origin"], joined["heading"])
        self.output_dir.mkdir(parents=True, exist_ok=True)
        np.savez(
            self.output_dir / "predictions.npz",
            meta=joined["meta"],
            recordings=np.array(names),
            mode_prob=joined["mode_prob"].astype(np.float32),
            traj_target=traj.astype(np.float32),
            traj_dataset=dataset_traj.astype(np.float32),
            point_dataset=point_dataset.astype(np.float32),
            origin=joined["origin"],
            heading=joined["heading"],
            agent_type=joined["agent_type"],
            fut_dataset=fut_dataset.astype(np.float32),
        )
        if self.apolloscape:
            step = datamodule.window.step
            folder = self.output_dir / "apolloscape"
            for k, name in enumerate(names or ["predictions"]):
                rows = joined["meta"][:, 0] == k
                if not rows.any():
                    continue
                forecast = _points(joined, point_dataset, rows, step)
                write_result(folder / f"{name}_result.txt", forecast)
                truth = _points(joined, fut_dataset, rows, step)
                write_result(folder / f"{name}_gt.txt", truth[np.isfinite(truth[:, 3])])
                write_considered(folder / f"{name}_considered.txt", _blocks(joined["meta"][rows]))
        where = " and the challenge's files in apolloscape/" if self.apolloscape else ""
        note(f"predictions of {len(traj):,} samples: {self.output_dir / 'predictions.npz'}{where}")


def check_blocks(dataset: TrajectoryDataset, names: list[str], span: int) -> None:
    """The challenge's blocks must hold the forecasts of ``dataset`` (the predicted split):
    futures (``span`` raw frames) of two last-observed frames of a recording less than ``span``
    frames apart would overlap, which no block layout can hold; a ``ConfigError`` then, before
    the predict pass writes anything."""
    frames = dataset.frames()
    for k, name in enumerate(names or ["predictions"]):
        found = np.unique(frames[dataset.recording == k])
        close = np.nonzero(np.diff(found) < span)[0]
        if close.size:
            a, b = found[close[0]], found[close[0] + 1]
            raise ConfigError(
                f"{name}: forecasts from frames {a} and {b} overlap, so the challenge's blocks "
                f"of 6 frames cannot hold them; set --data.init_args.stride to {span} "
                "(window.fut_len × window.step raw frames)"
            )


def _blocks(meta: np.ndarray) -> list[list[int]]:
    """Per challenge block (one last-observed frame, in frame order), the targets forecast in
    it: the considered objects of that block (:func:`check_blocks` holds them apart)."""
    return [sorted(meta[meta[:, 2] == frame, 1].tolist()) for frame in np.unique(meta[:, 2])]


def _points(
    joined: dict[str, np.ndarray], xy: np.ndarray, rows: np.ndarray, step: int
) -> np.ndarray:
    """Rows (frame, object, type, x, y) of the ``rows`` samples' future ``xy [S, T_f, 2]``."""
    meta, xy = joined["meta"][rows], xy[rows]
    t_f = xy.shape[1]
    frames = meta[:, 2:3] + step * np.arange(1, t_f + 1)[None]
    objects = np.repeat(meta[:, 1:2], t_f, 1)
    types = np.repeat(joined["agent_type"][rows][:, None], t_f, 1)
    return np.stack([frames, objects, types, xy[..., 0], xy[..., 1]], -1).reshape(-1, 5)
