"""plot_sample / plot_from_datamodule write a PNG of one contract sample."""

from __future__ import annotations

import numpy as np
import pytest

from safecast.core.errors import ConfigError
from safecast.data.apolloscape import ApolloScapeDataModule
from safecast.data.dataset import make_sample
from safecast.data.highd import highd_window, read_highd
from safecast.data.plot import plot_from_datamodule, plot_sample
from safecast.data.samples import build_samples
from tests.apollo_factory import moving, write
from tests.highd_factory import cruise, vehicle, write_recording

PNG = b"\x89PNG\r\n\x1a\n"


def highway_sample(tmp_path):
    frames = np.arange(1, 401)
    changer = vehicle(3, frames, 95.0 + 28.0 * frames / 25.0, np.where(frames > 160, 6, 5), 2)
    rows = [cruise(1, 2, 5, 100.0, 30.0), cruise(2, 2, 6, 110.0, 26.0), changer]
    tracks, _, _ = read_highd(write_recording(tmp_path, rows))
    sset = build_samples(tracks[0], highd_window(25.0))
    veh = int(np.searchsorted(sset.dense.vehicle_id, 1))
    return make_sample(sset, int(np.nonzero((sset.target == veh) & (sset.frame == 150))[0][0]), 0)


def test_plot_sample_writes_a_png_with_lanes(tmp_path):
    sample = highway_sample(tmp_path)
    assert sample["hist"].shape[1] == 3 and (sample["lane"] >= 0).any()
    path = plot_sample(sample, tmp_path / "out" / "highd.png", title="highD sample")
    data = path.read_bytes()
    assert path.parent.name == "out" and data.startswith(PNG) and len(data) > 10_000


def test_plot_from_datamodule_picks_split_and_index(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for k in range(4):
        write(data / f"rec{k}.txt", moving(1, 1, (-3.0, 4.0)), moving(2, 3, (1.0, 0.5)))
    dm = ApolloScapeDataModule(paths=[str(data)], cache_dir=str(tmp_path / "cache"))
    path = plot_from_datamodule(dm, "train", 3, tmp_path / "apollo.png")
    assert path.read_bytes().startswith(PNG)
    with pytest.raises(ConfigError, match=r"--index 10000: the train split has \d+ samples"):
        plot_from_datamodule(dm, "train", 10_000, tmp_path / "x.png")
    with pytest.raises(ConfigError, match="--index -1"):
        plot_from_datamodule(dm, "train", -1, tmp_path / "x.png")
    with pytest.raises(ConfigError, match="--split 'dev': choose one of"):
        plot_from_datamodule(dm, "dev", 0, tmp_path / "x.png")
