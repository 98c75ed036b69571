"""A/B timing of variants of one function inside SafeCast: each variant swaps a module attribute
for the time of a block, and the variants take turns within every round, so that all of them
see the same machine state (this machine's speed drifts by several times within an hour)."""

from __future__ import annotations

import statistics
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager
from types import ModuleType
from typing import Any


@contextmanager
def patched(modules: Iterable[ModuleType], name: str, value: Any) -> Iterator[None]:
    """``module.<name> = value`` in every module while the block runs, restored after."""
    saved = [(module, getattr(module, name)) for module in modules]
    for module, _ in saved:
        setattr(module, name, value)
    try:
        yield
    finally:
        for module, original in saved:
            setattr(module, name, original)


def alternating_medians(
    variants: Mapping[str, Callable[[], AbstractContextManager[Any]]],
    measure: Callable[[], float],
    rounds: int,
) -> dict[str, float]:
    """Per variant, the median over ``rounds`` of ``measure()`` run inside its context, the
    variants taking turns within each round."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, variant in variants.items():
            with variant():
                times[name].append(measure())
    return {name: statistics.median(values) for name, values in times.items()}
