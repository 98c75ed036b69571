"""Batches built at once (``TrajectoryDataset.__getitems__``, ``make_batch`` over
``merge_sets``) equal ``contract.collate`` of the samples built one by one, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from safecast.core.contract import collate
from safecast.data.apolloscape import ApolloScapeDataModule
from safecast.data.dataset import TrajectoryDataset, merge_sets
from safecast.data.ngsim import read_ngsim
from safecast.data.samples import WindowConfig, build_samples
from tests.apollo_factory import REAL, moving, samples, write
from tests.ngsim_factory import scene, write_csv


def assert_same_batches(dataset: TrajectoryDataset, seed: int, rounds: int = 10) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(rounds):
        size = int(rng.integers(1, min(len(dataset), 64) + 1))
        index = rng.choice(len(dataset), size, replace=False).tolist()
        built = dataset.__getitems__(index)
        expected = collate([dataset[i] for i in index])
        assert built.keys() == expected.keys()
        for key, value in expected.items():
            assert built[key].dtype == value.dtype, key
            torch.testing.assert_close(built[key], value, rtol=0, atol=0, msg=key)


def world_sets(tmp_path) -> list:
    """Three ApolloScape-like recordings: turning objects with neighbours, a lone object (no
    neighbours at all), and one where objects enter late."""
    busy = write(
        tmp_path / "busy.txt",
        moving(1, 2, (3.0, 4.0)),
        moving(2, 2, (-2.0, 1.0), start=(104.0, 52.0)),
        moving(3, 3, (0.5, -0.8), start=(98.0, 49.0)),
        moving(4, 4, (1.0, 0.0), start=(101.0, 55.0), frames=range(5, 20)),
    )
    lone = write(tmp_path / "lone.txt", moving(7, 1, (0.0, -6.0)))
    late = write(
        tmp_path / "late.txt",
        moving(1, 1, (5.0, 5.0), start=(10.0, 10.0), frames=range(30)),
        moving(2, 2, (-5.0, 0.0), start=(15.0, 12.0), frames=range(8, 30)),
    )
    return [samples(path) for path in (busy, lone, late)]


def test_world_frame_batches_from_several_recordings_equal_collated_samples(tmp_path):
    sets = world_sets(tmp_path)
    assert len(sets[1].nbr) == 0 and any(len(s.nbr) for s in sets)
    indices = [np.arange(len(s)) for s in sets]
    assert_same_batches(TrajectoryDataset(sets, indices), seed=0)


def test_road_frame_batches_equal_collated_samples(tmp_path):
    sets = []
    for seed in (0, 1):
        (tracks,), _ = read_ngsim(write_csv(tmp_path / f"r{seed}.csv", scene(seed=seed)))
        sets.append(build_samples(tracks, WindowConfig()))
    subset = [np.arange(len(sets[0]))[::3], np.arange(len(sets[1]))[1::2]]
    assert_same_batches(TrajectoryDataset(sets, subset), seed=1)


def test_agent_counts_are_one_plus_the_neighbours(tmp_path):
    sets = world_sets(tmp_path)
    dataset = TrajectoryDataset(sets, [np.arange(len(s)) for s in sets])
    counts = [dataset[i]["hist"].shape[1] for i in range(len(dataset))]
    np.testing.assert_array_equal(dataset.agent_counts(), counts)


def test_sets_of_different_windows_are_not_merged(tmp_path):
    (tracks,), _ = read_ngsim(write_csv(tmp_path / "r.csv", scene()))
    sets = [build_samples(tracks, WindowConfig()), build_samples(tracks, WindowConfig(fut_len=10))]
    with pytest.raises(ValueError, match="different windows"):
        merge_sets(sets)


def test_real_apolloscape_training_batches_equal_collated_samples(tmp_path):
    if not REAL.is_dir() or not any(REAL.glob("*.txt")):
        pytest.skip(f"real ApolloScape files not found at {REAL} (shared data absent)")
    files = sorted(REAL.glob("*.txt"))[:6]
    dm = ApolloScapeDataModule(paths=[str(f) for f in files], cache_dir=str(tmp_path / "c"))
    dm.setup("fit")
    assert_same_batches(dm.datasets["train"], seed=2, rounds=5)


def test_a_data_module_keeps_one_copy_of_the_rows(tmp_path):
    for name in ("a", "b", "c"):
        write(tmp_path / f"{name}.txt", moving(1, 2, (3.0, 4.0)), moving(2, 1, (1.0, 1.0)))
    dm = ApolloScapeDataModule(paths=[str(tmp_path)], cache_dir=str(tmp_path / "c"))
    dm.setup()
    merged = dm.datasets["train"].merged
    assert merged is dm.datasets["test"].merged
    for sset in dm.sets:
        assert np.shares_memory(sset.dense.kin, merged.dense.kin)
        assert np.shares_memory(sset.dense.pos, merged.dense.pos)


def test_the_training_loader_deals_the_collated_samples_of_its_batch_sampler(tmp_path):
    for name in ("a", "b", "c", "d", "e"):
        write(
            tmp_path / f"{name}.txt",
            moving(1, 2, (3.0, 4.0), frames=range(30)),
            moving(2, 1, (1.0, -1.0), start=(102.0, 49.0), frames=range(4, 30)),
            moving(3, 3, (-0.5, 0.5), start=(99.0, 51.0), frames=range(30)),
        )
    dm = ApolloScapeDataModule(
        paths=[str(tmp_path)], cache_dir=str(tmp_path / "c"), batch_size=8, bucket_by_agents=True
    )
    dm.setup()
    loader = dm.train_dataloader()
    dataset = dm.datasets["train"]
    batches = list(loader)
    indices = list(loader.batch_sampler)
    assert len(batches) == len(indices) > 1
    for batch, index in zip(batches, indices, strict=True):
        expected = collate([dataset[i] for i in index])
        for key, value in expected.items():
            torch.testing.assert_close(batch[key], value, rtol=0, atol=0, msg=key)
