"""What makes a run the run it is: a fingerprint of its resolved options, and the code version.

A run's fingerprint is a hash of every resolved option that can change its result — the model,
the data, the seed, the monitor and the trainer's settings — leaving out what only says where or
how it is shown (loggers, callbacks, folders, progress bars, workers, the cache). Every checkpoint
``fit`` writes carries it (:class:`RunFingerprint`, a callback state), and matrix cells record it
in ``results.json``: a finished cell is reused only under the same one, and a run resumes only
under the same options but for its training budget (:data:`BUDGET`: training longer continues it).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from collections.abc import Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import lightning as L
from jsonargparse import Namespace
from lightning.pytorch.callbacks import Callback

import safecast
from safecast.core.io import check_checkpoint
from safecast.data.datamodule import TrajectoryDataModule

SECTIONS = ("seed_everything", "monitor", "monitor_mode", "model", "data", "trainer")
"""The top-level options a fingerprint covers."""
LEFT_OUT = (
    "trainer.logger",
    "trainer.callbacks",
    "trainer.default_root_dir",
    "trainer.enable_progress_bar",
    "trainer.enable_model_summary",
    "trainer.log_every_n_steps",
    "trainer.accelerator",
    "data.init_args.num_workers",
    "data.init_args.cache_dir",
    "data.init_args.progress",
    "model.evaluation.ensemble_members",
    "model.net.init_args.config.t_f",
    "model.net.init_args.config.dt",
)
"""Dotted options (and everything under them) that change where or how a run is shown, not what
it computes; ``model.evaluation.ensemble_members`` is an evaluation option ``fit`` refuses, and
the network's time base is linked from the data (whose options are covered) when it is built."""


def _flatten(value: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(value, Namespace):
        value = value.as_dict()
    if isinstance(value, Mapping) and value:
        for key, item in value.items():
            _flatten(item, f"{prefix}.{key}" if prefix else str(key), out)
    else:
        out[prefix] = json.loads(json.dumps(value, default=str))


def run_options(section: Namespace | Mapping[str, Any]) -> dict[str, Any]:
    """The dotted options of a parsed config section that the fingerprint covers."""
    flat: dict[str, Any] = {}
    for key in SECTIONS:
        if key in section:
            _flatten(section[key], key, flat)
    return {
        key: value
        for key, value in sorted(flat.items())
        if not any(key == left or key.startswith(f"{left}.") for left in LEFT_OUT)
    }


BUDGET = ("trainer.max_epochs", "trainer.max_steps", "trainer.max_time")
"""Options a resumed ``fit`` may change: training longer continues the same run."""


def resumable(options: Mapping[str, Any], stored: Mapping[str, Any]) -> bool:
    """Whether a run with ``options`` may resume a checkpoint written under ``stored``: the same
    options but for the training budget."""
    return _without(options, BUDGET) == _without(stored, BUDGET)


def _without(options: Mapping[str, Any], keys: tuple[str, ...]) -> dict[str, Any]:
    return {k: v for k, v in options.items() if k not in keys}


def digest(options: Mapping[str, Any]) -> str:
    """A short hash of ``options``."""
    text = json.dumps(dict(sorted(options.items())), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def differences(
    ours: Mapping[str, Any], theirs: Mapping[str, Any], limit: int = 5, ignore: tuple[str, ...] = ()
) -> str:
    """The first ``limit`` options whose values differ (``ignore`` left out), as
    ``key: theirs → ours``."""
    keys = sorted(
        k for k in set(ours) | set(theirs) if ours.get(k) != theirs.get(k) and k not in ignore
    )
    shown = [f"{k}: {theirs.get(k)!r} → {ours.get(k)!r}" for k in keys[:limit]]
    more = f" and {len(keys) - limit} more" if len(keys) > limit else ""
    return "; ".join(shown) + more


class RunFingerprint(Callback):
    """Stores the run's fingerprint and options in every checkpoint it writes, the content
    digest of each recording the fit read (``files``: resolved path → SHA-256) and what it
    trained on (``tracks``: the track signatures of ``TrajectoryDataModule.trained_tracks``, with
    those of a fine-tuned run's start), by which a later ``test`` knows the windows it trained
    on (``safecast.training.seen_data``)."""

    def __init__(self, options: Mapping[str, Any]) -> None:
        self.options = dict(options)
        self.digest = digest(self.options)
        self.files: dict[str, str] = {}
        self.tracks: list[int] = []

    @property
    def state_key(self) -> str:
        return "RunFingerprint"

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if stage == "fit" and isinstance(trainer.datamodule, TrajectoryDataModule):
            self.files = trainer.datamodule.source_digests()
            tracks = [trainer.datamodule.trained_tracks().tolist()]
            if start := getattr(pl_module.hparams, "init_checkpoint", None):
                inherited = stored_fingerprint(check_checkpoint(start, "model.init_checkpoint"))
                tracks.append((inherited or {}).get("tracks") or [])
            self.tracks = joined(*tracks)

    def state_dict(self) -> dict[str, Any]:
        state = {"digest": self.digest, "options": self.options, "code": code_version()}
        return state | {"files": self.files, "tracks": self.tracks}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Resuming keeps this run's own fingerprint (the CLI checked that they agree)."""


def joined(*tracks: Sequence[int]) -> list[int]:
    """The union of track-signature lists, sorted (a fine-tuned network or an ensemble trained on
    every part's data)."""
    return sorted(set().union(*map(set, tracks)))


def stored_fingerprint(checkpoint: Mapping[str, Any]) -> dict[str, Any] | None:
    """The :class:`RunFingerprint` state of a loaded checkpoint (None if it has none, or one
    that is not a mapping: a checkpoint edited by hand)."""
    callbacks = checkpoint.get("callbacks")
    state = callbacks.get("RunFingerprint") if isinstance(callbacks, Mapping) else None
    return dict(state) if isinstance(state, Mapping) else None


@cache
def code_version() -> dict[str, Any]:
    """The package version, and the git commit of the source tree with whether it had
    uncommitted changes (None where the package is not a git checkout)."""
    root = Path(safecast.__file__).resolve().parents[1]

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10
            )
        except (OSError, subprocess.TimeoutExpired):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "--short=12", "HEAD")
    dirty = None if commit is None else bool(git("status", "--porcelain", "--untracked-files=no"))
    return {"version": safecast.__version__, "commit": commit, "dirty": dirty}


def machine() -> dict[str, Any]:
    """Where a number was measured: CPU, cores and torch threads, the GPU if one is used, and
    the versions of the libraries that change results."""
    import platform
    from importlib.metadata import version

    import torch

    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "gpu": gpu,
        "python": platform.python_version(),
        **{name: version(name) for name in ("torch", "lightning", "numpy")},
    }
