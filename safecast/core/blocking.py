"""Cache blocking: evaluate a batch-wise function over slices of the batch.

The pairwise tensors of a scene (``[b, T, N, N]`` agent pairs) pass through chains of
elementwise operations, each of which streams its whole input through memory. On slices of the
batch of about two million pairs the same chains run faster on CPU: the 48-agent forward pass
1.45x at 2 threads and 1.6x at 1 on this project's 2-core machine (slices of 2^17 to 2^23 pairs
tried, 2^20-2^21 best; benchmarks/history.md). Whether the gain comes from cache reuse or from
the allocator reusing its pages instead of mapping fresh ones was not separated. The result is
the same function: the slices are independent samples, concatenated back in order."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

PAIR_BLOCK = 1 << 21
"""Agent pairs (``b · T · N · N``) per slice: 8 MiB per float32 pairwise tensor."""


def samples_per_block(pairs_per_sample: int, budget: int | None = None) -> int:
    """How many samples of ``pairs_per_sample`` pairs one slice of ``budget`` pairs (default
    ``PAIR_BLOCK``) holds, at least one."""
    return max(1, (PAIR_BLOCK if budget is None else budget) // max(1, pairs_per_sample))


def in_batch_blocks(
    fn: Callable[..., Tensor],
    *tensors: Tensor,
    pairs_per_sample: int,
    budget: int | None = None,
) -> Tensor:
    """``fn(*tensors)``, computed on consecutive slices of the batch (dim 0) of at most
    ``samples_per_block`` samples each and concatenated; one call when the batch fits (and
    while a graph is being exported, whose batch size is symbolic)."""
    batch = tensors[0].shape[0]
    size = samples_per_block(pairs_per_sample, budget)
    if size >= batch or torch.compiler.is_exporting():
        return fn(*tensors)
    return torch.cat(
        [fn(*(t[start : start + size] for t in tensors)) for start in range(0, batch, size)]
    )
