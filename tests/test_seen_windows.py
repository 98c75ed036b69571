"""No window a scored network trained on is scored as test or validation, whatever the options
(``safecast.training.seen_data.check_scored``): renamed files, subsets of the fitted folder,
copies under other names, an edited group table and ensemble members fitted on another split.

The fast tests compare the real shared recordings' splits with the training windows a fit on
them records (``TrajectoryDataModule.trained_tracks``, written into a checkpoint as ``fit``
writes it); the slow ones fit through the CLI and test the checkpoint."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch

from safecast.cli import main
from safecast.core.errors import ConfigError
from safecast.data import NGSIMDataModule
from safecast.data.apolloscape import ApolloScapeDataModule
from safecast.data.datamodule import TrajectoryDataModule
from safecast.training.fingerprint import joined
from safecast.training.seen_data import check_scored
from tests.cli_errors import error_text
from tests.tiny_config import APOLLO, US101, write_tiny_apollo_config

TABLE = US101 / "meta" / "scenario_groups.csv"
US101_FILE = US101 / "trajectories-us101-a.txt"
needs_apollo = pytest.mark.skipif(
    not APOLLO.is_dir(), reason=f"shared ApolloScape files not found at {APOLLO}"
)
needs_us101 = pytest.mark.skipif(
    not TABLE.is_file(), reason=f"shared US-101 file and group table not found at {US101}"
)


def _checkpoint(dm: TrajectoryDataModule, path: Path) -> str:
    """A checkpoint whose run fingerprint records a fit on ``dm``."""
    dm.setup("fit")
    state = {"options": {}, "files": dm.source_digests(), "tracks": dm.trained_tracks().tolist()}
    torch.save({"state_dict": {}, "callbacks": {"RunFingerprint": state}}, path)
    return str(path)


def _apollo(paths: list[Path], cache: Path, **options: object) -> ApolloScapeDataModule:
    return ApolloScapeDataModule(paths=[str(p) for p in paths], cache_dir=str(cache), **options)


@pytest.fixture
def ten_recordings(tmp_path: Path) -> Path:
    folder = tmp_path / "apollo"
    folder.mkdir()
    for path in sorted(APOLLO.glob("*.txt"))[:10]:
        shutil.copy(path, folder / path.name)
    return folder


@needs_apollo
def test_the_fits_own_test_split_is_scored_and_a_renamed_file_is_refused(
    ten_recordings: Path, tmp_path: Path
) -> None:
    ckpt = _checkpoint(_apollo([ten_recordings], tmp_path), tmp_path / "fit.ckpt")
    networks = [("--ckpt_path", ckpt)]
    check_scored(_apollo([ten_recordings], tmp_path), "test", networks, {})
    check_scored(_apollo([ten_recordings], tmp_path), "val", networks, {})
    renamed = sorted(ten_recordings.glob("*.txt"))[9]  # a training file; the split moves
    renamed.rename(renamed.with_name("result_0000_0_frame.txt"))
    with pytest.raises(ConfigError, match=r"--ckpt_path .*fit\.ckpt trained on \d+ of the \d+ "
                       r"test windows .*--allow_training_data true"):  # fmt: skip
        check_scored(_apollo([ten_recordings], tmp_path), "test", networks, {})


@needs_apollo
def test_a_subset_of_the_fitted_folder_is_refused(ten_recordings: Path, tmp_path: Path) -> None:
    fitted = _apollo([ten_recordings], tmp_path)
    ckpt = _checkpoint(fitted, tmp_path / "fit.ckpt")
    trained = [p for p, s in zip(fitted.set_sources, fitted.split, strict=True) if (s == 0).all()]
    subset = tmp_path / "subset"
    subset.mkdir()
    for path in trained[:3]:
        shutil.copy(path, subset / path.name)
    with pytest.raises(ConfigError, match="trained on"):
        check_scored(_apollo([subset], tmp_path), "test", [("--ckpt_path", ckpt)], {})


@needs_apollo
def test_an_ensemble_member_fitted_on_another_split_is_refused(
    ten_recordings: Path, tmp_path: Path
) -> None:
    ours = _checkpoint(_apollo([ten_recordings], tmp_path), tmp_path / "ours.ckpt")
    member = _checkpoint(_apollo([ten_recordings], tmp_path, seed=7), tmp_path / "member.ckpt")
    networks = [("--ckpt_path", ours), ("model.evaluation.ensemble_members", member)]
    with pytest.raises(ConfigError, match=r"model\.evaluation\.ensemble_members .*member\.ckpt"):
        check_scored(_apollo([ten_recordings], tmp_path), "test", networks, {})


@needs_us101
def test_a_copy_under_another_name_is_refused_by_vehicle(tmp_path: Path) -> None:
    ckpt = _checkpoint(NGSIMDataModule(paths=[str(US101_FILE)], cache_dir=str(tmp_path)),
                       tmp_path / "fit.ckpt")  # fmt: skip
    copy = shutil.copy(US101_FILE, tmp_path / "trajectories-us101-z.txt")
    scored = NGSIMDataModule(paths=[str(copy)], cache_dir=str(tmp_path))
    with pytest.raises(ConfigError, match=r"trained on \d+ of the \d+ test windows \(\d+ target "
                       r"vehicles of trajectories-us101-z\.txt\)"):  # fmt: skip
        check_scored(scored, "test", [("--ckpt_path", ckpt)], {})


@needs_us101
def test_a_group_table_edited_in_place_is_refused(tmp_path: Path) -> None:
    table = Path(shutil.copy(TABLE, tmp_path / "groups.csv"))

    def by_group() -> NGSIMDataModule:
        return NGSIMDataModule(paths=[str(US101_FILE)], groups=str(table), cache_dir=str(tmp_path))

    ckpt = _checkpoint(by_group(), tmp_path / "fit.ckpt")
    check_scored(by_group(), "test", [("--ckpt_path", ckpt)], {})
    header, *rows = table.read_text().splitlines()
    column = header.split(",").index("group")
    moved = [row.split(",") for row in rows]
    for row in moved:  # a training group (2) joins the test group (6)
        row[column] = "6" if row[column] == "2" else row[column]
    table.write_text("\n".join([header, *(",".join(row) for row in moved)]) + "\n")
    with pytest.raises(ConfigError, match="trained on"):
        check_scored(by_group(), "test", [("--ckpt_path", ckpt)], {})


@pytest.mark.slow
@needs_apollo
def test_safecast_test_refuses_a_renamed_fitted_file_with_the_same_options(
    ten_recordings: Path, tmp_path: Path, capsys
) -> None:
    config = write_tiny_apollo_config(tmp_path, tmp_path / "cache", max_steps=1)
    paths = ["--data.init_args.paths", f"[{ten_recordings}]"]
    main(["fit", "--config", str(config), *paths])
    ckpt = tmp_path / "out" / "checkpoints" / "last.ckpt"
    argv = ["test", "--config", str(config), *paths, "--ckpt_path", str(ckpt),
            "--trainer.logger", "false"]  # fmt: skip
    main(argv)  # its own test split
    renamed = sorted(ten_recordings.glob("*.txt"))[9]  # a training file; the split moves
    renamed.rename(renamed.with_name("result_0000_0_frame.txt"))
    text = error_text(argv, capsys)
    assert "last.ckpt trained on" in text and "--allow_training_data true" in text
    main([*argv, "--allow_training_data", "true"])


def test_a_fine_tuned_network_carries_what_its_start_trained_on() -> None:
    assert joined([5, 1], [1, 3], []) == [1, 3, 5]


@needs_apollo
def test_copies_of_other_bytes_and_cut_copies_are_known_by_their_tracks(
    ten_recordings: Path, tmp_path: Path
) -> None:
    fitted = _apollo([ten_recordings], tmp_path)
    ckpt = _checkpoint(fitted, tmp_path / "fit.ckpt")
    trained = [p for p, s in zip(fitted.set_sources, fitted.split, strict=True) if (s == 0).all()]
    crlf, half = tmp_path / "crlf", tmp_path / "half"
    crlf.mkdir()
    half.mkdir()
    for path in trained[:3]:
        lines = path.read_text().splitlines()
        (crlf / path.name).write_text("\r\n".join(lines) + "\r\n")
        (half / f"cut_{path.name}").write_text("\n".join(lines[: len(lines) // 2]) + "\n")
    for folder in (crlf, half):
        scored = _apollo([folder], tmp_path, split_fractions=(0.0, 0.0, 1.0))
        with pytest.raises(ConfigError, match="trained on"):
            check_scored(scored, "test", [("--ckpt_path", ckpt)], {})


@needs_apollo
def test_a_recording_with_the_content_of_another_is_read_once(
    ten_recordings: Path, tmp_path: Path, caplog
) -> None:
    first = sorted(ten_recordings.glob("*.txt"))[0]
    shutil.copy(first, ten_recordings / "copy_of_the_first.txt")
    dm = _apollo([ten_recordings], tmp_path)
    with caplog.at_level("WARNING"):
        files = dm.source_files()
    names = {p.name for p in files}
    assert len(files) == 10 and len(names & {first.name, "copy_of_the_first.txt"}) == 1
    assert "1 recording(s) with the content of another, read once" in caplog.text


@pytest.mark.parametrize(
    ("callbacks", "warning"),
    [
        ({}, "records no run fingerprint"),
        ({"RunFingerprint": ["edited", "by", "hand"]}, "records no run fingerprint"),
        ({"RunFingerprint": {"options": {}, "tracks": []}}, "records no training tracks"),
        ({"RunFingerprint": {"options": {}, "members": ["?"]}}, "records no training tracks"),
    ],
)
def test_a_checkpoint_without_a_usable_fingerprint_is_scored_with_a_warning(
    tmp_path: Path, callbacks: dict, warning: str
) -> None:
    bare = tmp_path / "bare.ckpt"
    torch.save({"state_dict": {}, "callbacks": callbacks}, bare)
    dm = NGSIMDataModule(paths=[str(US101_FILE)], cache_dir=str(tmp_path))
    if not US101_FILE.is_file():
        pytest.skip(f"shared US-101 file not found at {US101_FILE}")
    with pytest.warns(UserWarning, match=warning):
        check_scored(dm, "test", [("--ckpt_path", str(bare))], {})
