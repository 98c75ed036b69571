"""Content-keyed, atomic, self-healing on-disk cache of preprocessed sample sets.

The key hashes the source file's bytes, the reader, the reader's settings and
``CACHE_VERSION``; a changed file or setting is a different entry, named ``<stem>-<key>.npz``.
An entry's header records that key and the version, and ``extra``: the reader's drop report
(``drops``) and a plausibility summary (``plausibility``, :mod:`safecast.data.plausibility`).

Writes are atomic: an entry is written to a ``*.part`` file in the cache folder and moved into
place with ``os.replace``, so a killed run never leaves a partial file under a trusted name;
``*.part`` files older than ``STALE_PART_S`` (left by killed runs) are removed whenever the
cache is used. Loads heal: an entry that cannot be read (truncated, bit-flipped, emptied: its
zip CRCs are checked first) or whose header key or version does not match its name is
reported with its path, deleted and rebuilt. On every load the drop report is logged again,
so a user sees dropped rows on every run, not only on the one that built the entry.
"""

from __future__ import annotations

import hashlib
import json
import time
import tokenize
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from safecast.core.io import PART_SUFFIX, atomic_path, cache_root
from safecast.data.errors import DropReport, log
from safecast.data.plausibility import plausibility_summary
from safecast.data.samples import SampleSet, WindowConfig
from safecast.data.tracks import DenseTracks

CACHE_VERSION = 5
STALE_PART_S = 3600.0
_DENSE = (
    "vehicle_id", "vehicle_type", "vehicle_size", "start", "first", "length", "valid", "pos",
    "kin", "lane",
)  # fmt: skip
_SAMPLES = ("target", "frame", "lat", "lon", "nbr_ptr", "nbr")
_UNREADABLE = (
    zipfile.BadZipFile, EOFError, ValueError, KeyError, TypeError, AttributeError, OSError,
    zlib.error, SyntaxError, tokenize.TokenError,
)  # fmt: skip
"""What a damaged entry raises (the last two: numpy parsing a damaged array header)."""


class StaleEntry(ValueError):
    """An entry whose header does not match its name (key) or this code (version)."""


def file_digest(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()


def cache_key(
    path: Path, reader: str, settings: dict[str, object], digest: str | None = None
) -> str:
    """The key of (file content, reader, settings); ``digest``: the file's, if already known."""
    payload = json.dumps(
        {
            "file": digest or file_digest(path),
            "reader": reader,
            "settings": settings,
            "v": CACHE_VERSION,
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:24]


def _name_key(entry: Path) -> str:
    """The key part of an entry's file name ``<stem>-<key>.npz``."""
    return entry.stem.rsplit("-", 1)[-1]


def save(sets: list[SampleSet], target: Path, extra: dict[str, object]) -> None:
    """Write sample sets (one recording each) to ``target`` atomically."""
    arrays: dict[str, np.ndarray] = {}
    header = {"key": _name_key(target), "version": CACHE_VERSION, "extra": extra, "sets": []}
    for k, sset in enumerate(sets):
        for name in _DENSE:
            arrays[f"{k}/dense/{name}"] = getattr(sset.dense, name)
        for name in _SAMPLES:
            arrays[f"{k}/{name}"] = getattr(sset, name)
        if sset.heading is not None:
            arrays[f"{k}/heading"] = sset.heading
        header["sets"].append(
            {
                "name": sset.dense.name,
                "rate_hz": sset.dense.rate_hz,
                "config": sset.config.to_dict(),
            }
        )
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    with atomic_path(target) as tmp, open(tmp, "wb") as handle:
        np.savez(handle, **arrays)


def _header(archive: np.lib.npyio.NpzFile, source: Path) -> dict:
    header = json.loads(archive["header"].tobytes())
    if header.get("version") != CACHE_VERSION or header.get("key") != _name_key(source):
        raise StaleEntry(
            f"header has key {header.get('key')!r}, version {header.get('version')!r}; "
            f"expected {_name_key(source)!r}, {CACHE_VERSION}"
        )
    return header


def _verified(source: Path) -> None:
    """Every member's CRC checked: a flipped bit anywhere is an error, not a changed value."""
    with zipfile.ZipFile(source) as archive:
        bad = archive.testzip()
    if bad is not None:
        raise zipfile.BadZipFile(f"bad CRC-32 in member {bad!r}")


def load(source: Path) -> tuple[list[SampleSet], dict[str, object]]:
    """An entry's sample sets and ``extra``; raises one of ``_UNREADABLE`` if it is damaged."""
    _verified(source)
    with np.load(source) as archive:
        header = _header(archive, source)
        sets = []
        for k, info in enumerate(header["sets"]):
            dense = DenseTracks(
                name=info["name"],
                rate_hz=info["rate_hz"],
                **{n: archive[f"{k}/dense/{n}"] for n in _DENSE},
            )
            heading = archive.get(f"{k}/heading", None)
            sets.append(
                SampleSet(
                    dense=dense,
                    config=WindowConfig(**info["config"]),
                    heading=heading,
                    **{n: archive[f"{k}/{n}"] for n in _SAMPLES},
                )
            )
    return sets, header["extra"]


Builder = Callable[[], tuple[list[SampleSet], dict[str, object]]]


def entry_path(
    path: Path,
    reader: str,
    settings: dict[str, object],
    cache_dir: Path | None = None,
    digest: str | None = None,
) -> Path:
    """Where the entry for (file content, reader, settings) lives."""
    folder = (cache_dir or cache_root()) / "samples"
    return folder / f"{Path(path).stem}-{cache_key(Path(path), reader, settings, digest)}.npz"


def remove_stale_parts(folder: Path, older_than_s: float = STALE_PART_S) -> None:
    """Delete ``*.part`` files a killed run left in ``folder`` (those older than the limit)."""
    if not folder.is_dir():
        return
    now = time.time()
    for part in folder.glob(f"*{PART_SUFFIX}"):
        try:
            if now - part.stat().st_mtime > older_than_s:
                part.unlink()
                log.info("%s: removed a stale partial cache file", part)
        except FileNotFoundError:
            continue


def _load_healing(entry: Path) -> tuple[list[SampleSet], dict[str, object]] | None:
    """The entry, or None after deleting it when it is damaged or stale (with a warning)."""
    try:
        return load(entry)
    except _UNREADABLE as err:
        log.warning(
            "%s: unreadable cache entry (%s: %s); deleting it and rebuilding",
            entry, type(err).__name__, err,
        )  # fmt: skip
        entry.unlink(missing_ok=True)
        return None


def _announce(extra: dict[str, object], cached: bool) -> None:
    """Log what a user must see on every run: dropped rows and recordings without samples."""
    drops = extra.get("drops")
    if cached and isinstance(drops, dict):
        report = DropReport.from_dict(drops)
        if report.dropped or report.flagged:
            log.warning("%s (cached): %s", report.source, report.summary())
    summary = extra.get("plausibility", {})
    for name, reason in summary.get("no_samples", {}).items():
        log.warning("recording %s yields no samples: %s", name, reason)


def cached_samples(entry: Path, build: Builder) -> tuple[list[SampleSet], dict[str, object]]:
    """Load ``entry`` (healing a damaged one), or build the sample sets and store them there."""
    remove_stale_parts(entry.parent)
    loaded = _load_healing(entry) if entry.exists() else None
    if loaded is not None:
        _announce(loaded[1], cached=True)
        return loaded
    sets, extra = build()
    extra = {**extra, "plausibility": plausibility_summary(sets)}
    save(sets, entry, extra)
    _announce(extra, cached=False)
    return sets, extra


def ensure_samples(entry: Path, build: Builder) -> None:
    """Build and store ``entry`` unless it exists; an existing entry is not loaded."""
    remove_stale_parts(entry.parent)
    if not entry.exists():
        cached_samples(entry, build)
