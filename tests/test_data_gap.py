"""``safecast data-stats --compare_config``: the distances between two datasets' features, the
windows they are taken on, the command's files and errors, and the ``data-gap`` table kind."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from safecast.cli import main
from safecast.core.contract import AgentType
from safecast.core.errors import ConfigError
from safecast.data.distribution_gap import (
    FEATURES,
    feature_values,
    gap_frame,
    window_counts,
    windows,
)
from safecast.data.samples import WindowConfig, build_samples
from safecast.data.tracks import Tracks
from safecast.reporting.docs_tables import engine
from tests.ngsim_factory import scene, write_raw
from tests.tiny_config import US101

NAMES = [f.name for f in FEATURES]


def _sides(first: np.ndarray, second: np.ndarray) -> tuple[dict, dict]:
    return dict.fromkeys(NAMES, first), dict.fromkeys(NAMES, second)


def test_the_same_values_are_no_distance_apart() -> None:
    values = np.random.default_rng(0).normal(size=500)
    frame = gap_frame(*_sides(values, values.copy()), ["a", "b"])
    assert list(frame.index) == NAMES
    assert (frame.wasserstein == 0).all() and (frame.ks == 0).all()
    assert frame.loc["speed", "a n"] == 500 and frame.loc["speed", "a mean"] == values.mean()


def test_a_shift_moves_wasserstein_by_it_and_disjoint_values_have_ks_one() -> None:
    values = np.random.default_rng(1).uniform(0.0, 0.5, size=400)
    frame = gap_frame(*_sides(values, values + 1.0), ["a", "b"])
    np.testing.assert_allclose(frame.wasserstein, 1.0)
    np.testing.assert_allclose(frame.ks, 1.0)
    np.testing.assert_allclose(frame["b p50"] - frame["a p50"], 1.0)


def test_a_side_without_values_has_no_distance() -> None:
    frame = gap_frame(*_sides(np.zeros(0), np.ones(3)), ["a", "b"])
    assert frame.wasserstein.isna().all() and frame.ks.isna().all() and frame["a n"].isna().all()
    assert (frame["b n"] == 3).all()


def test_windows_cover_each_target_from_its_first_history_to_its_last_future_point() -> None:
    n = 12
    tracks = Tracks(
        "one", 10.0, np.ones(n, int), np.arange(n), np.full(n, 1.8), 10.0 * np.arange(n) / 10,
        np.ones(n, np.int16), np.full(n, int(AgentType.SMALL_VEHICLE)),
    )  # fmt: skip
    sset = build_samples(tracks, WindowConfig(hist_len=3, fut_len=2, step=1, stride=4))
    w = windows(sset)
    assert sset.frame.tolist() == [4, 8]  # t with 2 frames before and 2 after, frame % 4 == 0
    assert w.first.tolist() == [2, 6] and w.last.tolist() == [6, 10]
    assert w.covered.tolist() == [False, False, *[True] * 9, False]
    assert window_counts([sset]) == {"recordings": 1, "vehicles": 1, "windows": 2, "rows": 9}
    values = feature_values([sset])
    np.testing.assert_allclose(values["speed"], 10.0)  # rows 2..10, each once
    assert values["speed"].size == 9 and values["lane-change rate"].tolist() == [0.0, 0.0]


def _config(folder: Path, seed: int, **window: int) -> Path:
    """A config whose data is one small NGSIM file (no SUMO)."""
    folder.mkdir()
    write_raw(folder / "rec.txt", scene(n_vehicles=12, seed=seed))
    init = {"paths": [str(folder / "rec.txt")], "cache_dir": str(folder / "cache")}
    if window:
        init["window"] = window
    config = {"data": {"class_path": "safecast.data.NGSIMDataModule", "init_args": init}}
    path = folder / "data.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def _said(capsys) -> str:
    return " ".join(capsys.readouterr().out.split())


def test_compare_config_writes_the_table_figure_and_record(tmp_path: Path, capsys) -> None:
    first, second = _config(tmp_path / "a", 0), _config(tmp_path / "b", 1)
    out = tmp_path / "gap"
    argv = ["data-stats", "--config", str(first), "--compare_config", str(second)]
    main([*argv, "--out", str(out), "--labels", "[one, two]"])
    said = _said(capsys)
    assert "one against two" in said and f"wrote {out / 'data_gap.csv'}" in said
    frame = pd.read_csv(out / "data_gap.csv", index_col="feature")
    assert list(frame.index) == NAMES
    assert frame.loc["speed", "one n"] > 0 and frame.loc["speed", "two n"] > 0
    assert frame.loc["lane-change duration"].isna()["wasserstein"]  # the scenes keep their lanes
    facts = json.loads((out / "data_gap.json").read_text())
    assert facts["labels"] == ["one", "two"] and facts["wall_s"] > 0
    assert facts["command"].startswith("safecast data-stats --config")
    assert facts["data"]["one"]["windows"] > 0 and facts["windows"]["step"] == 2
    assert (out / "data_gap.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the table kind of safecast tables renders the same table from the record
    text = (out / "data_gap.md").read_text()
    table = engine.render(tmp_path, "data-gap", "gap", {})
    assert table.split("\nRecords:")[0] == text.split("\nRecords:")[0]
    assert "Records: `gap` (`safecast data-stats --config" in table
    copied = engine.copy_records(out, tmp_path / "docs" / "results" / "gap")  # tables --collect
    assert sorted(p.name for p in copied) == ["data_gap.csv", "data_gap.json"]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--labels", "[one]"], "error: --labels ['one']: expected two different names"),
        (["--compare_config", "nope.yaml"], "error: --compare_config nope.yaml: no such file"),
        (["--out", "{file}"], "is a file, not a folder"),
        (["--compare_config", "{stepped}"], "its windows differ: step 1 (the first data's: 2)"),
    ],
)
def test_bad_comparisons_are_one_line(tmp_path: Path, capsys, options, message) -> None:
    first, second = _config(tmp_path / "a", 0), _config(tmp_path / "b", 1)
    stepped = _config(tmp_path / "c", 1, step=1)
    names = {"file": str(first), "stepped": str(stepped)}
    options = [o.format(**names) for o in options]
    with pytest.raises(SystemExit) as stop:
        main(["data-stats", "--config", str(first), "--compare_config", str(second), *options])
    assert stop.value.code == 2
    assert message in _said(capsys)


def test_a_broken_record_is_one_error_naming_it(tmp_path: Path) -> None:
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "data_gap.json").write_text(json.dumps({"labels": ["a", "b"]}))
    with pytest.raises(ConfigError, match=r"data_gap\.csv is missing"):
        engine.render(tmp_path, "data-gap", "rec", {})


@pytest.mark.slow
@pytest.mark.skipif(not US101.is_dir(), reason=f"shared US-101 recordings not found at {US101}")
def test_the_shared_us101_file_against_itself(tmp_path: Path, capsys) -> None:
    """The command on the real file, compared with itself: every distance 0, and its features
    in the range of highway traffic."""
    window = {"hist_len": 16, "fut_len": 25, "step": 2, "stride": 1}  # sim2real.yaml's
    init = {"paths": [str(US101)], "window": window, "cache_dir": str(tmp_path / "cache")}
    config = tmp_path / "us101.yaml"
    config.write_text(yaml.safe_dump(
        {"data": {"class_path": "safecast.data.NGSIMDataModule", "init_args": init}}
    ))  # fmt: skip
    out = tmp_path / "gap"
    main(["data-stats", "--config", str(config), "--compare_config", str(config),
          "--labels", "[us101, again]", "--out", str(out)])  # fmt: skip
    assert "wrote" in _said(capsys)
    frame = pd.read_csv(out / "data_gap.csv", index_col="feature")
    assert (frame.wasserstein == 0).all() and (frame.ks == 0).all()
    facts = json.loads((out / "data_gap.json").read_text())
    assert facts["data"]["us101"]["windows"] == 858 and facts["data"]["us101"]["recordings"] == 1
    row = frame["us101 p50"]
    assert 5.0 < row["speed"] < 20.0 and 1.0 < row["time headway"] < 4.0
    assert 5.0 < row["gap to the leader"] < 40.0
    assert 1.0 < row["lane-change duration"] < 8.0 and frame.loc["lane-change duration", "us101 n"]


def _record(folder: Path, labels: list[str], ks: float) -> None:
    folder.mkdir(parents=True)
    rows = {"feature": ["speed", "jerk"], "unit": ["m/s", "m/s³"], "wasserstein": [2.0, 5.0],
            "ks": [ks, 0.5], **{f"{k} mean": [1.0, 0.0] for k in labels}}  # fmt: skip
    pd.DataFrame(rows).to_csv(folder / "data_gap.csv", index=False)
    facts = {"labels": labels, "command": "safecast data-stats", "wall_s": 3}
    (folder / "data_gap.json").write_text(json.dumps(facts))


def test_the_steps_table_sets_each_records_distances_side_by_side(tmp_path: Path) -> None:
    _record(tmp_path / "a", ["before", "real"], 0.25)
    _record(tmp_path / "b", ["after", "real"], 0.125)
    table = engine.render(tmp_path, "data-gap-steps", "a,b", {})
    head, rule, speed, jerk, _, *notes = table.splitlines()
    assert head == "| feature: KS (Wasserstein) against real | before | after |"
    assert rule == "|---|---:|---:|"
    assert speed == "| speed | 0.250 (2.00 m/s) | 0.125 (2.00 m/s) |"
    assert jerk == "| jerk | 0.500 (5.00 m/s³) | 0.500 (5.00 m/s³) |"
    assert notes[0].startswith("Records: `a`") and notes[1].startswith("Records: `b`")
    _record(tmp_path / "c", ["other", "simulated"], 0.5)
    with pytest.raises(ConfigError, match="not one dataset"):
        engine.render(tmp_path, "data-gap-steps", "a,c", {})
