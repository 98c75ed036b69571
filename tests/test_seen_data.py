"""A checkpoint is not scored on the windows it was fitted on (``safecast.training.seen_data``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from safecast.core.errors import ConfigError
from safecast.training.seen_data import check_unseen, shared_recordings

NGSIM = "safecast.data.NGSIMDataModule"


def options(paths: list[str], **split: object) -> dict[str, object]:
    base = {"data.class_path": NGSIM, "data.init_args.paths": paths}
    base |= {"data.init_args.seed": 42, "data.init_args.split_fractions": [0.7, 0.1, 0.2]}
    return base | {f"data.init_args.{k}": v for k, v in split.items()}


@pytest.fixture
def recordings(tmp_path: Path) -> tuple[Path, Path]:
    folder = tmp_path / "us101"
    folder.mkdir()
    first, second = folder / "a.txt", tmp_path / "b.txt"
    first.write_text("1\n")
    second.write_text("1\n")
    return first, second


def test_the_same_split_of_the_same_recordings_is_scored(recordings) -> None:
    first, _ = recordings
    fitted, scored = options([str(first.parent)]), options([str(first)])
    assert shared_recordings(fitted, scored) == ["a.txt"]
    check_unseen(fitted, scored, "x.ckpt")


def test_other_split_options_on_the_fitted_recordings_are_refused(recordings) -> None:
    first, second = recordings
    fitted = options([str(first.parent)])
    scored = options([str(first), str(second)], split_fractions=[0, 0, 1])
    with pytest.raises(ConfigError, match=r"x\.ckpt was fitted on a\.txt .*split_fractions: "
                       r"\[0\.7, 0\.1, 0\.2\] at fit → \[0, 0, 1\] here"):  # fmt: skip
        check_unseen(fitted, scored, "x.ckpt")
    with pytest.raises(ConfigError, match=r"data\.init_args\.seed: 42 at fit → 7 here"):
        check_unseen(fitted, options([str(first)], seed=7), "x.ckpt")


def test_recordings_the_fit_never_read_are_scored_with_any_split(recordings) -> None:
    first, second = recordings
    fitted, gone = options([str(first)]), options([str(first.parent / "moved.txt")])
    other, every = options([str(second)], split_fractions=[0, 0, 1]), options([str(first)])
    every["data.init_args.split_fractions"] = [0, 0, 1]
    assert shared_recordings(fitted, other) == [] and shared_recordings(gone, every) == []
    check_unseen(fitted, other, "x.ckpt")
    check_unseen(gone, every, "x.ckpt")
    check_unseen(None, every, "x.ckpt")


def test_a_datamodule_without_paths_is_its_own_recordings() -> None:
    sumo = {"data.class_path": "safecast.data.SUMODataModule", "data.init_args.paths": []}
    assert shared_recordings(sumo, dict(sumo)) == ["safecast.data.SUMODataModule"]
    assert shared_recordings(sumo, options(["nowhere.txt"])) == []
