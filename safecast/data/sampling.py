"""Training-order samplers whose order is a function of (seeds, epoch) alone.

``DataLoader(shuffle=True)`` draws its order from the global RNG, so a run resumed from a
checkpoint repeats epoch 0's order; with these samplers the order of epoch ``e`` is the same
whether the run got there uninterrupted or resumed (Lightning calls ``set_epoch`` on a
loader's sampler at the start of every training epoch).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Sequence

import numpy as np
import torch
from torch.utils.data import BatchSampler, Sampler


class EpochShuffleSampler(Sampler[int]):
    """Random permutation of ``range(size)`` seeded by ``(*seed, epoch)``."""

    def __init__(self, size: int, seed: int | tuple[int, ...]) -> None:
        self.size = size
        self.seed = seed if isinstance(seed, tuple) else (seed,)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return self.size

    def __iter__(self) -> Iterator[int]:
        generator = torch.Generator().manual_seed(derived_seed(*self.seed, self.epoch))
        yield from torch.randperm(self.size, generator=generator).tolist()


class AgentCountBatchSampler(BatchSampler):
    """Batches of samples with similar agent counts, in random order.

    Every batch is padded to its largest scene (as ``contract.collate`` pads), and all per-agent
    tensors are ``[B, T, N, ...]``, so a batch that mixes a 3-agent and a 40-agent scene spends
    most of its work on padding. Here the ``sampler``'s order (shuffled per epoch) is cut into
    pools of ``pool`` batches; each pool is sorted by agent count (stable) and cut into
    batches, and the pool's batches are visited in a random order seeded by ``(*seed, epoch)``
    (the epoch the sampler was set to). Every sample is in exactly one batch per epoch, as with
    ``BatchSampler``, and only the last batch may be short. Lightning re-creates it around its
    distributed sampler under DDP (the constructor takes ``sampler``), so each rank buckets its
    own share.
    """

    def __init__(
        self,
        sampler: Sampler[int] | Iterable[int],
        batch_size: int,
        drop_last: bool,
        counts: Sequence[int],
        seed: tuple[int, ...] = (0,),
        pool: int = 16,
    ) -> None:
        super().__init__(sampler, batch_size, drop_last)
        self.counts = np.asarray(counts)
        self.seed = tuple(seed)
        self.pool = pool

    def __iter__(self) -> Iterator[list[int]]:
        order = np.fromiter(iter(self.sampler), dtype=np.int64)
        rng = np.random.default_rng(derived_seed(*self.seed, getattr(self.sampler, "epoch", 0)))
        size = self.batch_size * self.pool
        for start in range(0, order.size, size):
            chunk = order[start : start + size]
            chunk = chunk[np.argsort(self.counts[chunk], kind="stable")]
            batches = np.split(chunk, range(self.batch_size, chunk.size, self.batch_size))
            if self.drop_last and batches[-1].size < self.batch_size:
                batches.pop()
            for k in rng.permutation(len(batches)):
                yield batches[k].tolist()


def derived_seed(*entropy: int) -> int:
    """A 63-bit seed for a tuple of integers (e.g. seed, epoch, rank) from numpy's
    ``SeedSequence``: well mixed, so neighbouring tuples do not give correlated streams."""
    state = np.random.SeedSequence([int(e) for e in entropy]).generate_state(1, np.uint64)
    return int(state[0] >> np.uint64(1))


def global_seed() -> int:
    """The seed ``seed_everything`` set for this run (Lightning's ``PL_GLOBAL_SEED``; 0 if none)."""
    return int(os.environ.get("PL_GLOBAL_SEED", 0))
