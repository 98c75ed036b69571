"""LightningDataModule base over the shared sample pipeline: cache, splits, loaders."""

from __future__ import annotations

import errno
import fnmatch
import glob
import os
import stat
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader

from safecast.core.errors import ConfigError, require
from safecast.data import cache
from safecast.data.dataset import TrajectoryDataset, merge_sets, passthrough, share_rows
from safecast.data.errors import DataFormatError, log
from safecast.data.folds import fold_split
from safecast.data.groups import group_folds, group_of, group_splits, read_groups
from safecast.data.samples import SampleSet, WindowConfig, target_split
from safecast.data.sampling import AgentCountBatchSampler, EpochShuffleSampler, global_seed
from safecast.data.tracks import track_signatures

SPLITS = ("train", "val", "test")
STAGE_SPLITS = {
    "fit": ("train", "val"),
    "validate": ("val",),
    "test": ("test",),
    "predict": ("test",),
}
"""Splits a Lightning stage cannot run without (``predict`` writes the test split)."""


RECORDING_SUFFIXES = (".txt", ".csv", ".mat")
"""The suffixes a folder's recordings are found by (the DataModules' ``file_patterns`` then
pick their format's files among them)."""


@dataclass
class FoundFiles:
    """What :func:`find_files` found: the regular files, each once, in order; the entries of
    folders and globs it skipped as no regular file (what each is); the number of paths that
    reached a file already found."""

    files: list[Path] = field(default_factory=list)
    skipped: dict[Path, str] = field(default_factory=dict)
    duplicates: int = 0


def not_a_file(path: Path) -> str | None:
    """What ``path`` is when it is no regular file (nor a link to one), else None."""
    try:
        mode = path.stat().st_mode
    except OSError as error:
        if error.errno == errno.ELOOP:
            return "a symlink loop"
        return "a broken symlink" if path.is_symlink() else f"unreadable ({error.strerror})"
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "a folder"
    return "a FIFO" if stat.S_ISFIFO(mode) else "a socket or device"


def find_files(paths: Sequence[str | Path]) -> FoundFiles:
    """Files from explicit paths, directories (their ``*.txt``/``*.csv``/``*.mat``) and globs.
    A file reached twice (the same resolved path: ``[d, d/]``, a link) is listed once; the
    entries of folders and globs that are no regular file (a folder named ``x.txt``, a FIFO, a
    broken link, a symlink loop) are skipped; an explicit path that is none is an error."""
    found = FoundFiles()
    seen: set[Path] = set()
    for entry in map(Path, paths):
        if entry.is_dir():
            listed = sorted(p for p in entry.iterdir() if p.suffix in RECORDING_SUFFIXES)
        elif any(ch in str(entry) for ch in "*?["):
            listed = sorted(Path(p) for p in glob.glob(str(entry)))
        elif not entry.exists() and not entry.is_symlink():
            raise FileNotFoundError(
                f"data.init_args.paths: {entry}: no such file or directory (point it at your "
                "copy: --data.init_args.paths '[<folder or files>]')"
            )
        elif kind := not_a_file(entry):
            raise DataFormatError(entry, f"{kind}, not a recording file")
        else:
            listed = [entry]
        for path in listed:
            if kind := not_a_file(path):
                found.skipped[path] = kind
            elif path.resolve() in seen:
                found.duplicates += 1
            else:
                seen.add(path.resolve())
                found.files.append(path)
    if not found.files:
        raise FileNotFoundError(f"no trajectory files found in {list(map(str, paths))}")
    return found


def expand_paths(paths: Sequence[str | Path]) -> list[Path]:
    """The files of ``paths``, each once (:func:`find_files`)."""
    return find_files(paths).files


@dataclass
class SplitTargets:
    """The windows of one split in one recording: its file name, per sample set of the file (in
    the file's order) the target vehicle id and the target's track signature
    (``tracks.track_signatures``) of each window, and whether they are every window of the
    file."""

    name: str
    vehicles: list[np.ndarray] = field(default_factory=list)
    tracks: list[np.ndarray] = field(default_factory=list)
    every_window: bool = True


class TrajectoryDataModule(L.LightningDataModule):
    """Shared machinery: cached sample sets per file, deterministic splits, loaders.

    ``paths`` are files, directories or globs; the recordings among them are the files whose
    names match the subclass's ``file_patterns`` (:meth:`source_files`). Subclasses say how one
    file becomes sample sets (:meth:`build_file`) and how samples are split
    (:meth:`split_labels`).

    ``folds``/``fold`` replace that split by fold ``fold`` of a k-fold cross-validation by
    recording (``safecast.data.folds``): its recordings are the test split, and
    ``val_fraction`` of the other recordings' vehicles the validation split. ``fold_by:
    vehicle`` folds by target vehicle inside each recording instead (one or two recordings);
    it leaks, since a recording's vehicles share its traffic (and a recording cut into
    overlapping scenarios holds some vehicles twice).

    ``groups`` (a group table, ``safecast.data.groups``) splits by scenario group instead of by
    vehicle: the ``split_fractions`` split, and with ``fold_by: group`` the k-fold and the
    validation inside each fold, assign whole groups, so no scene and no physical vehicle is on
    both sides.

    ``bucket_by_agents`` (default off): training batches group samples of similar agent counts
    (:class:`~safecast.data.sampling.AgentCountBatchSampler`), which cuts the padding of the
    per-agent tensors (ApolloScape training steps 4x faster) but makes batches non-iid: the
    GATs' BatchNorm then normalises each batch by statistics of one kind of scene and evaluates
    with the running mix, and on the SUMO quick profile that cost 10 % test RMSE AVG (1.82
    against 1.65 m). Off, batches are drawn from the shuffled order as it comes.
    """

    reader_name = "base"
    file_patterns: tuple[str, ...] = ("*.txt", "*.csv", "*.mat")
    """``fnmatch`` patterns of the recordings' file names (the format's files)."""
    file_kind = "trajectory files"
    """What those files are, for the error when ``paths`` holds none."""
    raw_rate_hz: float = 10.0
    """Frame rate of the recordings (Hz); with ``window.step`` it fixes the model rate."""

    def __init__(
        self,
        paths: Sequence[str] = (),
        window: WindowConfig | None = None,
        batch_size: int = 128,
        num_workers: int = 0,
        seed: int = 42,
        split_fractions: tuple[float, float, float] = (0.7, 0.1, 0.2),
        max_samples: dict[str, int] | None = None,
        cache_dir: str | None = None,
        folds: int | None = None,
        fold: int = 0,
        val_fraction: float = 0.1,
        fold_by: Literal["recording", "vehicle", "group"] = "recording",
        bucket_by_agents: bool = False,
        groups: str | None = None,
    ) -> None:
        super().__init__()
        if folds is not None:
            require(folds >= 2, "data.folds", folds, "an integer >= 2 (or null: no k-fold)")
            require(0 <= fold < folds, "data.fold", fold, f"0 <= fold < data.folds = {folds}")
            require(0 < val_fraction < 1, "data.val_fraction", val_fraction, "in (0, 1)")
        require(
            fold_by in ("recording", "vehicle", "group"), "data.fold_by", fold_by,
            "'recording', 'vehicle' or 'group'",
        )  # fmt: skip
        require(
            fold_by != "group" or groups is not None, "data.fold_by", fold_by,
            "'group' only with data.groups (a group table)",
        )  # fmt: skip
        require(batch_size >= 1, "data.batch_size", batch_size, "an integer >= 1")
        require(num_workers >= 0, "data.num_workers", num_workers, "an integer >= 0")
        require(
            len(split_fractions) == 3
            and all(0 <= f <= 1 for f in split_fractions)
            and abs(sum(split_fractions) - 1.0) < 1e-6,
            "data.split_fractions", split_fractions,
            "three fractions (train, val, test) in [0, 1] that sum to 1",
        )  # fmt: skip
        for name, limit in (max_samples or {}).items():
            require(name in SPLITS, "data.max_samples", name, f"a split name out of {SPLITS}")
            require(limit >= 1, f"data.max_samples.{name}", limit, "an integer >= 1")
        self.paths = list(paths)
        self.window = window or WindowConfig()
        self.batch_size = batch_size
        self.num_workers = num_workers
        self.seed = seed
        self.split_fractions = tuple(split_fractions)
        self.max_samples = max_samples or {}
        self.cache_dir = Path(cache_dir) if cache_dir else None
        self.folds = folds
        self.fold = fold
        self.val_fraction = val_fraction
        self.fold_by = fold_by
        self.bucket_by_agents = bucket_by_agents
        self.groups = groups
        self.sets: list[SampleSet] = []
        self.split: list[np.ndarray] = []
        self.datasets: dict[str, TrajectoryDataset] = {}
        self.extras: dict[Path, dict[str, object]] = {}
        """Per source file, what its cache entry keeps beside the samples (drop report,
        plausibility summary)."""
        self.set_sources: list[Path] = []
        """The source file of each of ``sets``."""
        self._signatures: dict[int, np.ndarray] = {}
        self.digests: dict[Path, str] = {}
        """SHA-256 per resolved source file, as :meth:`file_digest` read it."""
        self._scan_reported = False

    @property
    def model_rate_hz(self) -> float:
        """Rate of the windows' points (Hz), ``raw_rate_hz / window.step``: the CLI links the
        network's step ``dt`` to it (docs/design.md, "Time base")."""
        return self.raw_rate_hz / self.window.step

    @property
    def future_steps(self) -> int:
        """Future points per window (``window.fut_len``): the CLI links the network's ``t_f``
        to it."""
        return self.window.fut_len

    def source_files(self) -> list[Path]:
        """The recordings of ``paths``: the files whose names match ``file_patterns``, each once
        (a second file of the same content is skipped); the first call warns of the paths that
        reached a file twice, of the copies and of the entries named like a recording that are
        no regular file (skipped)."""
        scan = find_files(self.paths)
        found, copies, seen = [], [], {}
        for path in (p for p in scan.files if self._is_recording(p)):
            sha = self.file_digest(path)
            if sha in seen:
                copies.append(f"{path} (a copy of {seen[sha]})")
            else:
                seen[sha] = path
                found.append(path)
        skipped = {p: kind for p, kind in scan.skipped.items() if self._is_recording(p)}
        if not self._scan_reported:
            self._scan_reported = True
            self._report_scan(skipped, scan.duplicates)
            if copies:
                log.warning("%d recording(s) with the content of another, read once: %s",
                            len(copies), "; ".join(copies[:3]))  # fmt: skip
        if not found:
            patterns = ", ".join(self.file_patterns)
            raise FileNotFoundError(f"no {self.file_kind} ({patterns}) in {self.paths}")
        return found

    def _is_recording(self, path: Path) -> bool:
        return any(fnmatch.fnmatch(path.name, pattern) for pattern in self.file_patterns)

    @staticmethod
    def _report_scan(skipped: dict[Path, str], duplicates: int) -> None:
        """Warn of what :meth:`source_files` left out of ``paths``."""
        if duplicates:
            log.warning(
                "data.paths: %d path(s) reach a recording already listed; each recording is "
                "read once", duplicates,
            )  # fmt: skip
        if skipped:
            named = "; ".join(f"{p} is {kind}" for p, kind in list(skipped.items())[:3])
            more = f" and {len(skipped) - 3} more" if len(skipped) > 3 else ""
            log.warning(
                "data.paths: skipped %d entry(ies) that are no regular file: %s%s",
                len(skipped), named, more,
            )  # fmt: skip

    def build_file(self, path: Path) -> tuple[list[SampleSet], dict[str, object]]:
        raise NotImplementedError

    def split_labels(self, sset: SampleSet, extra: dict[str, object]) -> np.ndarray:
        """Per-sample split (0/1/2): the file's own (``extra["split"]``, e.g. a CS-LSTM
        ``TestSet.mat``), else by target vehicle id within the recording."""
        if "split" in extra:
            return np.full(len(sset), int(extra["split"]), np.int8)
        return target_split(sset, self.seed, self.split_fractions)

    def _group_split(self) -> list[np.ndarray]:
        """Split codes by scenario group (``groups``): ``split_fractions`` of the windows in
        whole groups, or with ``folds`` fold ``fold``'s groups as the test split and
        ``val_fraction`` of the other groups' windows as validation (groups without a window
        are in no split)."""
        table = read_groups(self.groups)
        per_track = [group_of(s.dense.vehicle_id, table, s.dense.name) for s in self.sets]
        sizes: dict[int, int] = {}  # windows per group: the splits are balanced by them
        for sset, track_groups in zip(self.sets, per_track, strict=True):
            found, counts = np.unique(track_groups[sset.target], return_counts=True)
            for group, count in zip(found.tolist(), counts.tolist(), strict=True):
                sizes[group] = sizes.get(group, 0) + count
        if self.folds is None:
            code = group_splits(sizes, self.seed, self.split_fractions)
        else:
            fold_of = group_folds(sizes, self.folds, self.seed)
            rest = {g: n for g, n in sizes.items() if fold_of[g] != self.fold}
            code = group_splits(rest, self.seed, (1 - self.val_fraction, self.val_fraction, 0))
            code.update({g: 2 for g in sizes if fold_of[g] == self.fold})
        return [
            np.array([code[int(g)] for g in track_groups[sset.target]], np.int8)
            for sset, track_groups in zip(self.sets, per_track, strict=True)
        ]

    def scored(self, sset: SampleSet) -> np.ndarray | None:
        """Which samples may be validated and tested on (``None``: all); the others, training
        targets only, are left out of the validation and test splits."""
        return None

    def cache_settings(self, path: Path) -> dict[str, object]:
        """Everything besides the file's bytes that changes what :meth:`build_file` returns."""
        return {"window": asdict(self.window)}

    def file_digest(self, path: Path) -> str:
        """The SHA-256 of ``path``, read once per DataModule (``prepare_data`` and ``setup`` key
        the cache by it, the run fingerprint records it)."""
        key = path.resolve()
        if key not in self.digests:
            self.digests[key] = cache.file_digest(path)
        return self.digests[key]

    def source_digests(self) -> dict[str, str]:
        """Resolved path → SHA-256 of every recording the loaded sets came from."""
        return {str(p.resolve()): self.file_digest(p) for p in dict.fromkeys(self.set_sources)}

    def split_targets(self, name: str) -> dict[str, SplitTargets]:
        """Per recording (its SHA-256), the target vehicle ids of the ``name`` split's windows:
        ``train`` by the split labels (before ``max_samples``: every window the split gave to
        training), ``val``/``test`` the windows their datasets hold (what is scored)."""
        self._load()
        if name == "train":
            indices = [np.nonzero(labels == 0)[0] for labels in self.split]
        else:
            dataset = self.datasets[name]
            indices = [dataset.local[dataset.recording == k] for k in range(len(self.sets))]
        found: dict[str, SplitTargets] = {}
        for k, (sset, source) in enumerate(zip(self.sets, self.set_sources, strict=True)):
            entry = found.setdefault(self.file_digest(source), SplitTargets(source.name))
            targets = sset.target[indices[k]]
            entry.vehicles.append(sset.dense.vehicle_id[targets])
            entry.tracks.append(self.track_signatures(k)[targets])
            entry.every_window &= len(indices[k]) == len(sset)
        return found

    def trained_tracks(self) -> np.ndarray:
        """The track signatures a fit on this DataModule trains on (sorted, unique): of its
        training windows' targets, and of every vehicle of a recording all of whose windows are
        training windows."""
        whole = {sha: entry.every_window for sha, entry in self.split_targets("train").items()}
        found = [np.zeros(0, np.uint64)]
        for k, (sset, labels) in enumerate(zip(self.sets, self.split, strict=True)):
            signatures = self.track_signatures(k)
            if not whole[self.file_digest(self.set_sources[k])]:
                signatures = signatures[np.unique(sset.target[labels == 0])]
            found.append(signatures)
        return np.unique(np.concatenate(found))

    def track_signatures(self, k: int) -> np.ndarray:
        """The track signature of every vehicle of sample set ``k`` (computed once)."""
        if k not in self._signatures:
            self._signatures[k] = track_signatures(self.sets[k].dense)
        return self._signatures[k]

    def _entry(self, path: Path) -> Path:
        settings = self.cache_settings(path)
        digest = self.file_digest(path)
        return cache.entry_path(path, self.reader_name, settings, self.cache_dir, digest)

    def load_file(self, path: Path) -> tuple[list[SampleSet], dict[str, object]]:
        return cache.cached_samples(self._entry(path), lambda: self.build_file(path))

    def prepare_data(self) -> None:
        """Preprocess every file that has no cache entry yet (entries are not loaded here)."""
        for path in self.source_files():
            cache.ensure_samples(self._entry(path), lambda p=path: self.build_file(p))

    def setup(self, stage: str | None = None) -> None:
        self._load()
        for name in STAGE_SPLITS.get(stage or "", ()):
            self._require(name)

    def _load(self) -> None:
        if self.sets:
            return
        for path in self.source_files():
            sets, extra = self.load_file(path)
            self.extras[path] = extra
            if self.folds is not None and "split" in extra:
                raise ConfigError(
                    f"data.folds: {path} brings its own split (a Train/Val/Test .mat set); "
                    "k-fold needs recordings"
                )
            for sset in sets:
                self.sets.append(sset)
                self.set_sources.append(path)
                self.split.append(self.split_labels(sset, extra))
        if self.groups is not None and (self.folds is None or self.fold_by == "group"):
            self.split = self._group_split()
        elif self.folds is not None:
            self.split = fold_split(
                self.sets, self.folds, self.fold, self.val_fraction, self.seed, self.fold_by
            )
        for sset, labels in zip(self.sets, self.split, strict=True):
            scored = self.scored(sset)
            if scored is not None:
                labels[(labels != 0) & ~scored] = -1
        merged = merge_sets(self.sets) if self.sets else None
        if merged is not None:
            self.sets = share_rows(merged, self.sets)
        for code, name in enumerate(SPLITS):
            indices = [np.nonzero(s == code)[0] for s in self.split]
            indices = self._limit(indices, self.max_samples.get(name), code)
            self.datasets[name] = TrajectoryDataset(self.sets, indices, merged)
        counts = ", ".join(f"{name} {len(self.datasets[name]):,}" for name in SPLITS)
        recordings = len(dict.fromkeys(self.set_sources))
        log.info("%s: %d recording(s), samples %s", type(self).__name__, recordings, counts)

    def recording_names(self) -> list[str]:
        """A unique name per sample set: its source file's path relative to the folder common
        to every source file, without the suffix (``a/x``, ``b/x`` for two ``x.txt``), and
        ``#<set name>`` after it when one file holds several sets."""
        self._load()
        if not self.sets:
            return []
        resolved = [p.resolve() for p in self.set_sources]
        common = Path(os.path.commonpath([p.parent for p in resolved]))
        per_file = Counter(resolved)
        return [
            str(p.relative_to(common).with_suffix(""))
            + (f"#{s.dense.name}" if per_file[p] > 1 else "")
            for p, s in zip(resolved, self.sets, strict=True)
        ]

    def _require(self, name: str) -> TrajectoryDataset:
        """The ``name`` split's dataset; an empty one is a :class:`ConfigError` naming it."""
        dataset = self.datasets[name]
        if len(dataset) == 0:
            files = ", ".join(str(p) for p in self.source_files())
            raise ConfigError(
                f"the {name} split has no samples (files: {files}; split_fractions "
                f"{self.split_fractions}, max_samples {self.max_samples}): give more or longer "
                "recordings or change the split"
            )
        return dataset

    def _limit(self, indices: list[np.ndarray], limit: int | None, code: int) -> list[np.ndarray]:
        """Keep a deterministic random subset of ``limit`` samples (sorted per recording)."""
        total = sum(len(ix) for ix in indices)
        if limit is None or total <= limit:
            return indices
        rng = np.random.default_rng([self.seed, code])
        keep = np.zeros(total, bool)
        keep[rng.choice(total, size=limit, replace=False)] = True
        out, offset = [], 0
        for ix in indices:
            out.append(ix[keep[offset : offset + len(ix)]])
            offset += len(ix)
        return out

    def _loader(self, name: str, shuffle: bool) -> DataLoader:
        dataset = self._require(name)
        order = EpochShuffleSampler(len(dataset), self._shuffle_seed()) if shuffle else None
        batching: dict[str, Any] = {"batch_size": self.batch_size, "sampler": order}
        if shuffle and self.bucket_by_agents:
            batches = AgentCountBatchSampler(
                order, self.batch_size, False, dataset.agent_counts(), self._shuffle_seed()
            )
            batching = {"batch_sampler": batches}
        return DataLoader(
            dataset,
            **batching,
            # Its own generator: creating an iterator must not draw from the global RNG, or
            # the training noise would depend on when the loader was (re)built.
            generator=torch.Generator().manual_seed(self.seed),
            num_workers=self.num_workers,
            collate_fn=passthrough,
            persistent_workers=self.num_workers > 0,
        )

    def _shuffle_seed(self) -> tuple[int, int]:
        """``(data.seed, seed_everything's seed)``: the split stays fixed by ``data.seed`` while
        runs with different global seeds also see different training orders."""
        return self.seed, global_seed()

    def train_dataloader(self) -> DataLoader:
        """Shuffled by (``_shuffle_seed``, epoch), so a resumed run sees the same order as an
        uninterrupted one."""
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)
