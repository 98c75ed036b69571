"""Training-order sampler whose permutation is a function of (seeds, epoch) alone.

``DataLoader(shuffle=True)`` draws its order from the global RNG, so a run resumed from a
checkpoint repeats epoch 0's order; with this sampler the order of epoch ``e`` is the same
whether the run got there uninterrupted or resumed (Lightning calls ``set_epoch`` on a
loader's sampler at the start of every training epoch).
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import Sampler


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


def derived_seed(*entropy: int) -> int:
    """A 63-bit seed for a tuple of integers (e.g. seed, epoch, rank) from numpy's
    ``SeedSequence``: well mixed, so neighbouring tuples do not give correlated streams."""
    state = np.random.SeedSequence([int(e) for e in entropy]).generate_state(1, np.uint64)
    return int(state[0] >> np.uint64(1))


def global_seed() -> int:
    """The seed ``seed_everything`` set for this run (Lightning's ``PL_GLOBAL_SEED``; 0 if none)."""
    return int(os.environ.get("PL_GLOBAL_SEED", 0))
