"""Whether a ``test``/``validate`` may score windows a scored network was fitted on.

A checkpoint's :class:`~safecast.training.fingerprint.RunFingerprint` holds the data options of
its ``fit``, the content digest of every recording it read and, per digest, the target vehicles
of its training windows (and whether they were every window of the recording). Before a
``test``/``validate`` scores a split, :func:`check_scored` compares the windows about to be
scored with what every scored network (the checkpoint and its ensemble members) trained on: a
window of a recording that was wholly training data, or whose target vehicle was a training
target in that recording, is a window the network trained on — whatever the file is called
now, wherever it lies and whatever the split options are. Such a split is refused, naming the
network and the count, unless ``--allow_training_data true`` says it is meant.

A checkpoint written before the training vehicles were recorded is compared by its split
options instead (:func:`check_split_options`): the same recordings (by content digest, or by
resolved path before the digests were recorded) under other split options are refused. A
DataModule without paths (the simulated default) is compared by its class there.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from safecast.core.errors import ConfigError
from safecast.core.io import check_checkpoint
from safecast.data.cache import file_digest
from safecast.data.datamodule import SplitTargets, TrajectoryDataModule, expand_paths
from safecast.training.fingerprint import differences, stored_fingerprint

SPLIT_OPTIONS = (
    "seed",
    "split_fractions",
    "folds",
    "fold",
    "fold_by",
    "val_fraction",
    "groups",
    "val_split",
)
"""``data.init_args`` options that decide which windows are in which split."""
SPLIT_KEYS = tuple(f"data.init_args.{name}" for name in SPLIT_OPTIONS)
PATHS = "data.init_args.paths"
CLASS = "data.class_path"


def _files(paths: Any) -> set[Path]:
    """The resolved files of ``paths`` that exist now."""
    found: set[Path] = set()
    for entry in paths or []:
        try:
            found |= {p.resolve() for p in expand_paths([entry])}
        except FileNotFoundError:
            continue
    return found


def shared_recordings(fitted: Mapping[str, Any], scored: Mapping[str, Any]) -> list[str]:
    """The recordings (file names, or the DataModule class) that the fit recorded in ``fitted``
    (a ``RunFingerprint`` state: ``options`` and ``files``) read and the options ``scored``
    read too."""
    options = fitted.get("options") or {}
    if not scored.get(PATHS):
        same = not options.get(PATHS) and options.get(CLASS) == scored.get(CLASS)
        return [str(scored.get(CLASS))] if same else []
    ours = _files(scored.get(PATHS))
    if digests := set((fitted.get("files") or {}).values()):
        return sorted(p.name for p in ours if file_digest(p) in digests)
    return sorted(p.name for p in ours & _files(options.get(PATHS)))


def check_split_options(
    fitted: Mapping[str, Any] | None, scored: Mapping[str, Any], ckpt_path: str,
    option: str = "--ckpt_path",
) -> None:  # fmt: skip
    """``ConfigError`` when the options ``scored`` read recordings that the fit of ``ckpt_path``
    (its ``RunFingerprint`` state ``fitted``; None: it recorded none) read, under other split
    options (for checkpoints that recorded no training vehicles)."""
    options = (fitted or {}).get("options")
    if not options:
        return
    at_fit = {key: options.get(key) for key in SPLIT_KEYS}
    here = {key: scored.get(key) for key in SPLIT_KEYS}
    shared = shared_recordings(fitted, scored) if at_fit != here else []
    if not shared:
        return
    named = differences(here, at_fit, limit=len(SPLIT_KEYS))
    more = f" and {len(shared) - 3} more" if len(shared) > 3 else ""
    raise ConfigError(
        f"{option} {ckpt_path} was fitted on {', '.join(shared[:3])}{more} with other split "
        f"options (at fit → here: {named}), so this test split may hold windows it trained on. "
        "Score it with the fit's split options (its own test split), on recordings it never "
        "read, or add --allow_training_data true if that is meant"
    )


def seen_tracks(
    tracks: Sequence[int], scored: Mapping[str, SplitTargets]
) -> tuple[int, int, list[str]]:
    """Of the windows ``scored`` (per recording, ``TrajectoryDataModule.split_targets``), those
    whose target's track is one a fit trained on (``tracks``: ``RunFingerprint.tracks``): their
    count, the number of their target vehicles and the names of their recordings."""
    known = np.asarray(tracks, dtype=np.uint64)
    windows, vehicles, names = 0, 0, []
    for entry in scored.values():
        hits = [signatures[np.isin(signatures, known)] for signatures in entry.tracks]
        seen = sum(hit.size for hit in hits)
        if seen:
            windows += seen
            vehicles += np.unique(np.concatenate(hits)).size
            names.append(entry.name)
    return windows, vehicles, sorted(names)


def trained_windows(
    trained: Mapping[str, Mapping[str, Any]], scored: Mapping[str, SplitTargets]
) -> tuple[int, int, list[str]]:
    """:func:`seen_tracks` for a checkpoint that recorded, per recording digest, the target
    vehicle ids of its training windows and whether they were every window of the recording
    (``trained``: written before the track signatures)."""
    windows, vehicles, names = 0, 0, []
    for sha, entry in scored.items():
        fit = trained.get(sha)
        if fit is None:
            continue
        seen, targets = 0, 0
        for index, ids in enumerate(entry.vehicles):
            known = fit["vehicles"][index] if index < len(fit["vehicles"]) else []
            hit = np.ones(ids.shape, bool) if fit["every_window"] else np.isin(ids, known)
            seen += int(hit.sum())
            targets += np.unique(ids[hit]).size
        if seen:
            windows, vehicles = windows + seen, vehicles + targets
            names.append(entry.name)
    return windows, vehicles, sorted(names)


def check_scored(
    datamodule: TrajectoryDataModule, split: str, networks: Sequence[tuple[str, str]],
    options: Mapping[str, Any],
) -> None:  # fmt: skip
    """``ConfigError`` when a window of ``datamodule``'s ``split`` (``val`` or ``test``) was a
    training window of one of ``networks`` (``(option, checkpoint path)``: the tested checkpoint
    and its ensemble members, and the networks an ensemble checkpoint holds: ``members`` of its
    fingerprint); ``options``, the run's fingerprinted options, for checkpoints that recorded
    no training data (:func:`check_split_options`). A checkpoint without a fingerprint is
    scored with a warning that nothing was checked."""
    datamodule.setup({"val": "validate", "test": "test"}[split])
    scored = datamodule.split_targets(split)
    total = sum(ids.size for entry in scored.values() for ids in entry.vehicles)
    for option, path in networks:
        fitted = stored_fingerprint(check_checkpoint(path, option))
        if fitted is None:
            unchecked = f"whether the {split} split holds windows it trained on is unchecked"
            warnings.warn(f"{option} {path} records no run fingerprint: {unchecked}", stacklevel=2)
            continue
        for state in (fitted, *(fitted.get("members") or [])):
            if not isinstance(state, Mapping) or (
                "tracks" in state and not len(state["tracks"] or [])
            ):
                warnings.warn(
                    f"{option} {path} records no training tracks: whether the {split} split "
                    "holds windows it trained on is unchecked", stacklevel=2,
                )  # fmt: skip
                continue
            if "tracks" in state:
                windows, vehicles, names = seen_tracks(state["tracks"], scored)
            elif "trained" in state:
                windows, vehicles, names = trained_windows(state["trained"], scored)
            else:
                check_split_options(state, options, path, option)
                continue
            if windows:
                more = f" and {len(names) - 3} more" if len(names) > 3 else ""
                raise ConfigError(
                    f"{option} {path} trained on {windows} of the {total} {split} windows "
                    f"({vehicles} target vehicles of {', '.join(names[:3])}{more}): score "
                    "recordings or vehicles it never trained on (the fit's own split options "
                    "give the split it held out), or add --allow_training_data true if that is "
                    "meant"
                )
