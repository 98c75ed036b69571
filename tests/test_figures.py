"""``safecast figures`` writes every figure, non-empty PNGs, on a tiny run; scene picks are
reproducible."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch

from safecast.cli import main
from safecast.core.contract import LatManeuver
from safecast.core.errors import ConfigError
from safecast.reporting.figures import pick_scenes
from safecast.training.cli import RUN_FIGURES
from tests.tiny_config import write_tiny_config

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def trained(tmp_path_factory, sumo_cache) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("figures")
    config = write_tiny_config(root, sumo_cache)
    main(["fit", "--config", str(config)])
    return config, next((root / "out" / "checkpoints").glob("last*.ckpt"))


def test_figures_are_written(trained, tmp_path: Path, capsys) -> None:
    config, ckpt = trained
    out = tmp_path / "figs"
    argv = ["figures", "--config", str(config), "--ckpt_path", str(ckpt), "--scenes", "2",
            "--compare_ckpt", str(ckpt), "--out", str(out)]  # fmt: skip
    main(argv)
    names = {p.name for p in out.glob("*.png")}
    expected = {"multimodal_0.png", "multimodal_1.png", "guf_noise.png", "comparison.png",
                "rmse_horizon.png"}  # fmt: skip
    assert (out / "rmse_horizon.csv").read_text().startswith("step,horizon_s,model_rmse")
    assert names == expected
    assert all(RUN_FIGURES.match(p.name) for p in out.iterdir())  # --overwrite deletes them
    assert all((out / n).stat().st_size > 5000 for n in names)
    first = capsys.readouterr().out
    main(argv)  # the same scenes again
    assert first.split("(error)")[0] == capsys.readouterr().out.split("(error)")[0]


def test_unknown_pick_is_an_error(trained, capsys) -> None:
    config, ckpt = trained
    with pytest.raises(SystemExit):
        main(["figures", "--config", str(config), "--ckpt_path", str(ckpt), "--pick", "best"])
    assert "Got value: best" in capsys.readouterr().out


def test_default_folder_is_the_checkpoints_own(trained) -> None:
    config, ckpt = trained
    main(["figures", "--config", str(config), "--ckpt_path", str(ckpt), "--scenes", "1"])
    assert (ckpt.with_suffix(".figures") / "rmse_horizon.png").is_file()


def test_pick_lane_change_without_lane_changes_is_an_error() -> None:
    data = [{"lat_maneuver": torch.tensor(int(LatManeuver.KEEP))} for _ in range(5)]
    with pytest.raises(ConfigError, match="none of the 5 test samples changes lane"):
        pick_scenes(data, 2, "lane_change", np.zeros(5))
    data[3]["lat_maneuver"] = torch.tensor(int(LatManeuver.LEFT))
    assert pick_scenes(data, 2, "lane_change", np.zeros(5)) == [3]
    with pytest.raises(ConfigError, match="--scenes 0"):
        pick_scenes(data, 0, "index")


def test_figures_refuse_a_test_split_of_training_windows(trained, tmp_path: Path, capsys) -> None:
    config, ckpt = trained
    argv = ["figures", "--config", str(config), "--ckpt_path", str(ckpt), "--scenes", "1",
            "--out", str(tmp_path / "figs"), "--data.init_args.seed", "7"]  # fmt: skip
    with pytest.raises(SystemExit):
        main(argv)
    captured = capsys.readouterr()
    text = " ".join((captured.out + captured.err).split())
    assert re.search(r"--ckpt_path \S+ trained on \d+ of the \d+ test windows", text), text
    assert not (tmp_path / "figs").exists()
    main([*argv, "--allow_training_data", "true"])
    assert (tmp_path / "figs" / "rmse_horizon.png").is_file()
