"""A checkpoint is not scored on the windows it was fitted on (``safecast.training.seen_data``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from safecast.core.errors import ConfigError
from safecast.data.cache import file_digest
from safecast.training.seen_data import check_split_options, shared_recordings

NGSIM = "safecast.data.NGSIMDataModule"


def options(paths: list[Path], **split: object) -> dict[str, object]:
    base = {"data.class_path": NGSIM, "data.init_args.paths": [str(p) for p in paths]}
    base |= {"data.init_args.seed": 42, "data.init_args.split_fractions": [0.7, 0.1, 0.2]}
    return base | {f"data.init_args.{k}": v for k, v in split.items()}


def fit_state(paths: list[Path], files: list[Path] | None = None) -> dict[str, object]:
    """A ``RunFingerprint`` state; ``files=None``: one written before digests were recorded."""
    state: dict[str, object] = {"options": options(paths)}
    if files is not None:
        state["files"] = {str(p.resolve()): file_digest(p) for p in files}
    return state


@pytest.fixture
def recordings(tmp_path: Path) -> tuple[Path, Path]:
    folder = tmp_path / "us101"
    folder.mkdir()
    first, second = folder / "a.txt", tmp_path / "b.txt"
    first.write_text("1 2 3\n")
    second.write_text("4 5 6\n")
    return first, second


def test_the_same_split_of_the_same_recordings_is_scored(recordings) -> None:
    first, _ = recordings
    fitted, scored = fit_state([first.parent], [first]), options([first])
    assert shared_recordings(fitted, scored) == ["a.txt"]
    check_split_options(fitted, scored, "x.ckpt")


@pytest.mark.parametrize("digests", [True, False], ids=["by content", "by path"])
def test_other_split_options_on_the_fitted_recordings_are_refused(recordings, digests) -> None:
    first, second = recordings
    fitted = fit_state([first.parent], [first] if digests else None)
    scored = options([first, second], split_fractions=[0, 0, 1])
    with pytest.raises(ConfigError, match=r"x\.ckpt was fitted on a\.txt .*at fit → here: .*"
                       r"split_fractions: \[0\.7, 0\.1, 0\.2\] → \[0, 0, 1\]"):  # fmt: skip
        check_split_options(fitted, scored, "x.ckpt")
    with pytest.raises(ConfigError, match=r"data\.init_args\.seed: 42 → 7"):
        check_split_options(fitted, options([first], seed=7), "x.ckpt")


def test_a_copy_of_a_fitted_recording_is_that_recording(recordings, tmp_path: Path) -> None:
    first, _ = recordings
    copy = shutil.copy(first, tmp_path / "elsewhere.txt")
    fitted = fit_state([first], [first])
    assert shared_recordings(fitted, options([Path(copy)])) == ["elsewhere.txt"]


def test_recordings_the_fit_never_read_are_scored_with_any_split(recordings) -> None:
    first, second = recordings
    every = options([first], split_fractions=[0, 0, 1])
    other = options([second], split_fractions=[0, 0, 1])
    fitted, gone = fit_state([first], [first]), fit_state([first.parent / "moved.txt"])
    replaced = fit_state([first], [first])
    first.write_text("7 8 9\n")  # another recording at the fitted path
    assert shared_recordings(fitted, other) == [] and shared_recordings(gone, every) == []
    assert shared_recordings(replaced, every) == []
    for state in (fitted, gone, replaced, None):
        check_split_options(state, every if state is not fitted else other, "x.ckpt")


def test_a_datamodule_without_paths_is_its_own_recordings() -> None:
    sumo = {"data.class_path": "safecast.data.SUMODataModule", "data.init_args.paths": []}
    assert shared_recordings({"options": sumo}, dict(sumo)) == ["safecast.data.SUMODataModule"]
    assert shared_recordings({"options": sumo}, options([Path("nowhere.txt")])) == []
