"""Training-order sampler whose permutation is a function of (seed, epoch) alone.

``DataLoader(shuffle=True)`` draws its order from the global RNG, so a run resumed from a
checkpoint repeats epoch 0's order; with this sampler the order of epoch ``e`` is the same
whether the run got there uninterrupted or resumed (Lightning calls ``set_epoch`` on a
loader's sampler at the start of every training epoch).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import Sampler


class EpochShuffleSampler(Sampler[int]):
    """Random permutation of ``range(size)`` seeded by ``(seed, epoch)``."""

    def __init__(self, size: int, seed: int) -> None:
        self.size = size
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return self.size

    def __iter__(self) -> Iterator[int]:
        generator = torch.Generator().manual_seed(epoch_seed(self.seed, self.epoch))
        yield from torch.randperm(self.size, generator=generator).tolist()


def epoch_seed(seed: int, epoch: int, rank: int = 0) -> int:
    """A 63-bit seed for ``(seed, epoch, rank)`` from numpy's ``SeedSequence`` (well mixed, so
    neighbouring epochs, seeds or ranks do not give correlated streams)."""
    entropy = [int(seed), int(epoch), int(rank)]
    state = np.random.SeedSequence(entropy).generate_state(1, np.uint64)
    return int(state[0] >> np.uint64(1))
