"""Whether a ``test``/``validate`` may score windows its checkpoint was fitted on.

A checkpoint's :class:`~safecast.training.fingerprint.RunFingerprint` holds the data options of
its ``fit`` and the content digest of every recording it read. Scored on the same recordings
under the same split options, the test split is the one that fit held out. Scored on the same
recordings under other split options (e.g. ``split_fractions: [0, 0, 1]`` to score every window,
another split seed, fold or group table), the test split may hold windows the network trained
on: that is refused, naming the options, unless ``--allow_training_data true`` says it is meant.

A test recording is one the fit read when its content digest is one of the fit's (wherever the
file lies now; a file replaced at the same path is another recording). A checkpoint written
before the digests were recorded is compared by resolved path (paths that no longer exist are
not compared). A DataModule without paths (the simulated default) is compared by its class.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from safecast.core.errors import ConfigError
from safecast.data.cache import file_digest
from safecast.data.datamodule import expand_paths
from safecast.training.fingerprint import differences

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


def check_unseen(
    fitted: Mapping[str, Any] | None, scored: Mapping[str, Any], ckpt_path: str
) -> None:
    """``ConfigError`` when the options ``scored`` read recordings that the fit of ``ckpt_path``
    (its ``RunFingerprint`` state ``fitted``; None: it recorded none) read, under other split
    options."""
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
        f"--ckpt_path {ckpt_path} was fitted on {', '.join(shared[:3])}{more} with other split "
        f"options (at fit → here: {named}), so this test split may hold windows it trained on. "
        "Score it with the fit's split options (its own test split), on recordings it never "
        "read, or add --allow_training_data true if that is meant"
    )
