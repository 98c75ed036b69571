"""Shared file helpers: atomic writes and the one cache folder."""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from safecast.core.errors import ConfigError, DataFormatError

PART_SUFFIX = ".part"
"""Suffix of the temporary files of :func:`atomic_path` (a killed writer leaves them behind)."""


@contextmanager
def atomic_path(target: Path) -> Iterator[Path]:
    """A private temporary path beside ``target`` to write to; it replaces ``target`` when the
    block ends and is deleted when the block raises, so no reader ever sees a partial file
    under the trusted name, even with several processes writing the same target."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f"{target.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}{PART_SUFFIX}")
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(target: Path, text: str) -> Path:
    """Write ``text`` to ``target`` atomically (:func:`atomic_path`)."""
    with atomic_path(target) as tmp:
        tmp.write_text(text)
    return target


def check_output_file(
    path: str | Path, option: str, inputs: Sequence[str | Path] = (),
    replaces: tuple[Callable[[Path], bool], str] | None = None,
) -> Path:  # fmt: skip
    """``path`` as a file to be written, its folder created: a path that is a folder, or whose
    folder would be under a regular file, is a :class:`ConfigError` naming ``option``; so is
    one of the command's ``inputs``, and, with ``replaces`` (a test and what it accepts), an
    existing file (not a link) that the test does not accept."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option} {path} is a folder; expected a file path")
    if (blocking := file_in_the_way(path.parent)) is not None:
        raise ConfigError(f"{option} {path}: {blocking} is a file, not a folder")
    for given in inputs:
        if path.exists() and Path(given).exists() and path.samefile(given):
            raise ConfigError(f"{option} {path} is {given}, an input of this command: give "
                              "another path")  # fmt: skip
    if replaces is not None and path.is_file() and not path.is_symlink():
        accepts, what = replaces
        if not accepts(path):
            raise ConfigError(f"{option} {path} exists and is not {what}: give another path "
                              "(or move that file away)")  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def is_checkpoint_file(path: Path) -> bool:
    """Whether ``path`` is a file ``torch.save`` wrote (a zip archive holding ``data.pkl``),
    looked up without loading it."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            return any(name.endswith("/data.pkl") for name in archive.namelist())
    except (zipfile.BadZipFile, OSError):
        return False


def is_png(path: Path) -> bool:
    """Whether ``path`` is a PNG image (by its signature)."""
    try:
        with path.open("rb") as handle:
            return handle.read(len(PNG_SIGNATURE)) == PNG_SIGNATURE
    except OSError:
        return False


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
"""The first bytes of every PNG file."""


def is_scores_json(path: Path) -> bool:
    """Whether ``path`` is named ``*.json`` and holds the JSON scores ``evaluate-apolloscape``
    writes (an object with ``wsade`` and ``scored_points``)."""
    import json

    if path.suffix != ".json":
        return False
    try:
        held = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(held, dict) and {"wsade", "scored_points"} <= held.keys()


def read_utf8(path: Path, bom: bool = False) -> str:
    """The text of ``path``, UTF-8 (``bom``: a leading byte-order mark is dropped); bytes that
    are not UTF-8 (Latin-1, UTF-16) are a :class:`DataFormatError` naming the file and line."""
    data = path.read_bytes()
    try:
        return data.decode("utf-8-sig" if bom else "utf-8")
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        byte = data[error.start : error.start + 1]
        raise DataFormatError(
            path, f"not UTF-8 text (byte 0x{byte.hex()}); save the file as UTF-8", line
        ) from None


def check_output_folder(path: str | Path, option: str) -> Path:
    """``path`` as a folder to write into, created: a path that is, or lies under, a regular
    file is a :class:`ConfigError` naming ``option``."""
    path = check_folder(path, option)
    path.mkdir(parents=True, exist_ok=True)
    return path


def file_in_the_way(path: Path) -> Path | None:
    """The first of ``path`` and its parents that exists and is no folder (so ``path`` cannot
    be one); None when there is none."""
    return next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), None)


def check_folder(path: str | Path, option: str) -> Path:
    """``path`` as a folder that may be created later (nothing is created now): a path that is,
    or lies under, a regular file is a :class:`ConfigError` naming ``option``."""
    path = Path(path)
    if (blocking := file_in_the_way(path)) is not None:
        raise ConfigError(f"{option} {path}: {blocking} is a file, not a folder")
    return path


def check_checkpoint(path: str | Path, option: str) -> dict[str, Any]:
    """The Lightning checkpoint at ``path``, loaded on the CPU: a missing file, or one that is
    not a Lightning checkpoint, is a :class:`ConfigError` naming ``option`` and the file."""
    import pickle

    import torch

    file = Path(path)
    if not file.is_file():
        raise ConfigError(f"{option} {path}: no such checkpoint file")
    try:
        checkpoint = torch.load(file, map_location="cpu", weights_only=False)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, OSError) as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ConfigError(f"{option} {path} is not a checkpoint file ({first})") from None
    if not isinstance(checkpoint, dict) or "state_dict" not in checkpoint:
        raise ConfigError(f"{option} {path} is not a Lightning checkpoint (no state_dict)")
    hparams = checkpoint.get("hyper_parameters") or {}
    nested = hparams.get("model") if isinstance(hparams.get("model"), dict) else {}
    removed = [f"model.{k}" for k in REMOVED_OPTIONS if k in hparams]
    removed += [f"model.model.{k}" for k in REMOVED_MODEL_OPTIONS if k in nested]
    moved = [f"model.{k}" for k in MOVED_OPTIONS if k in hparams]
    if moved:
        raise ConfigError(
            f"{option} {path} was written by safecast 0.2, whose evaluation options "
            f"({', '.join(moved)}) moved under model.evaluation in 0.3.0 (see CHANGELOG.md): "
            "retrain it with this version"
        )
    if removed:
        raise ConfigError(
            f"{option} {path} was written by safecast 0.1 with options removed in 0.2.0 "
            f"({', '.join(removed)}; see CHANGELOG.md): retrain it with this version"
        )
    return checkpoint


REMOVED_OPTIONS = ("mse_weight", "type_weights", "mirror_prob", "ema_decay", "swa_cycles")
"""``SafeCastModule`` options removed in 0.2.0 (measured, not adopted: docs/options.md)."""
MOVED_OPTIONS = (
    "horizons_s", "per_type_metrics", "point_forecast", "test_time_mirror", "ensemble_members",
)  # fmt: skip
"""``SafeCastModule`` options that moved under ``model.evaluation`` in 0.3.0."""
REMOVED_MODEL_OPTIONS = ("type_heads",)
"""``SafeCastConfig`` options removed in 0.2.0."""


def cache_root() -> Path:
    """Where every cache lives: ``$SAFECAST_CACHE``, else ``$XDG_CACHE_HOME/safecast``
    (``~/.cache/safecast``); preprocessed samples and simulations have sub-folders in it. A root
    that is, or lies under, a regular file is a :class:`ConfigError` naming the variable."""
    if os.environ.get("SAFECAST_CACHE"):
        variable, root = "SAFECAST_CACHE", Path(os.environ["SAFECAST_CACHE"])
    else:
        home = os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")
        variable, root = "XDG_CACHE_HOME", Path(home) / "safecast"
    if (blocking := file_in_the_way(root)) is not None:
        raise ConfigError(
            f"the cache folder {root} ({variable}): {blocking} is a file, not a folder; point "
            "SAFECAST_CACHE at a folder"
        )
    return root
