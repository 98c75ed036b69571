"""Splits by scenario group: no group on both sides of a split, every group tested once over
the folds, and clear errors for a bad or incomplete group table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from safecast.core.errors import ConfigError
from safecast.data import NGSIMDataModule
from safecast.data.errors import DataFormatError
from safecast.data.groups import group_folds, group_of, group_splits, read_groups
from tests.tiny_config import US101

TABLE = US101 / "meta" / "scenario_groups.csv"
SIZES = {g: n for g, n in enumerate([354, 171, 120, 60, 50, 40, 30, 20, 10, 3])}


def test_group_splits_keep_groups_whole_and_follow_the_fractions() -> None:
    code = group_splits(SIZES, seed=0, fractions=(0.7, 0.1, 0.2))
    assert set(code) == set(SIZES) and set(code.values()) == {0, 1, 2}
    share = [
        sum(n for g, n in SIZES.items() if code[g] == c) / sum(SIZES.values()) for c in (0, 1, 2)
    ]
    assert share[0] == pytest.approx(0.7, abs=0.15) and share[2] == pytest.approx(0.2, abs=0.15)
    assert group_splits(SIZES, seed=0, fractions=(0.7, 0.1, 0.2)) == code  # seeded
    assert set(group_splits(SIZES, 0, (0.0, 0.0, 1.0)).values()) == {2}
    with pytest.raises(ConfigError, match="cannot fill"):
        group_splits({1: 5, 2: 5}, 0, (0.7, 0.1, 0.2))


def test_group_folds_test_every_group_once() -> None:
    fold_of = group_folds(SIZES, folds=5, seed=3)
    assert set(fold_of) == set(SIZES) and set(fold_of.values()) == set(range(5))
    with pytest.raises(ConfigError, match="needs 5 groups"):
        group_folds({1: 1, 2: 1}, 5, 0)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("Vehicle_ID,scenario\n1,a\n", "no column group"),
        ("Vehicle_ID,group\n1,x\n", "line 2: Vehicle_ID '1', group 'x'"),
        ("Vehicle_ID,group\n1,0\n1,2\n", "line 3: Vehicle_ID 1 is in two groups"),
        ("Vehicle_ID,group\n", "no rows"),
    ],
)
def test_a_bad_group_table_is_named(content: str, message: str, tmp_path: Path) -> None:
    path = tmp_path / "groups.csv"
    path.write_text(content)
    with pytest.raises(DataFormatError, match=message):
        read_groups(path)


def test_vehicles_missing_from_the_table_are_an_error() -> None:
    with pytest.raises(ConfigError, match="2 vehicle"):
        group_of(np.array([1, 2, 3]), {1: 0}, "rec.txt")
    with pytest.raises(ConfigError, match=r"only with data\.groups"):
        NGSIMDataModule(fold_by="group", folds=5)


def _groups_per_split(dm: NGSIMDataModule) -> list[set[int]]:
    table = read_groups(TABLE)
    found: list[set[int]] = [set(), set(), set()]
    for sset, labels in zip(dm.sets, dm.split, strict=True):
        groups = group_of(sset.dense.vehicle_id, table, sset.dense.name)[sset.target]
        for code in range(3):
            found[code] |= set(groups[labels == code].tolist())
    return found


@pytest.mark.skipif(not TABLE.is_file(), reason=f"shared US-101 group table not found at {TABLE}")
def test_shared_us101_split_and_folds_by_group(tmp_path: Path) -> None:
    common = {"paths": [str(US101)], "groups": str(TABLE), "cache_dir": str(tmp_path)}
    dm = NGSIMDataModule(**common)
    dm.setup("fit")
    train, val, test = _groups_per_split(dm)
    assert train and val and test and not (train & val or train & test or val & test)
    tested = []
    for fold in range(5):
        dm = NGSIMDataModule(**common, folds=5, fold=fold, fold_by="group")
        dm.setup("fit")
        train, val, test = _groups_per_split(dm)
        assert not (train & test or val & test or train & val)
        tested += sorted(test)
    assert len(tested) == len(set(tested))  # no group tested twice
    assert set(tested) == train | val | test  # every group with windows tested once


def test_a_group_table_with_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    path = tmp_path / "groups.csv"
    path.write_text("Vehicle_ID,group\n1,0\n2,1\n", encoding="utf-8-sig")  # a spreadsheet's
    assert read_groups(path) == {1: 0, 2: 1}


@pytest.mark.parametrize(
    ("data", "line"),
    [("Vehicle_ID,group\n1,0\n".encode("utf-16"), 1), (b"Vehicle_ID,group\n1,0\n2,\xe9\n", 3)],
    ids=["utf-16", "latin-1"],
)
def test_a_group_table_that_is_not_utf8_is_named(data: bytes, line: int, tmp_path: Path) -> None:
    path = tmp_path / "groups.csv"
    path.write_bytes(data)
    with pytest.raises(DataFormatError, match=f"groups.csv, line {line}: not UTF-8 text"):
        read_groups(path)
