"""Predicted collisions: the forecast target's bounding box overlapping another agent's box at
its *true* future position.

Boxes are oriented rectangles (``agent_size``: length along the direction of travel, width
across it, centred ``agent_size[..., 2]`` behind the position: NGSIM records the front centre),
in the target frame at ``t``. An agent's direction of
travel at a step is that of its last displacement of at least ``MIN_STEP_M``; before it has
one, its velocity at ``t`` (``hist``), else the target frame's ``+y``. Two boxes overlap when
no separating axis exists among their four edge normals (separating-axis test).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor

MIN_STEP_M = 0.1
"""Displacements shorter than this keep the previous direction of travel (standing still)."""


def _unit(v: Tensor) -> tuple[Tensor, Tensor]:
    norm = v.norm(dim=-1, keepdim=True)
    return v / norm.clamp(min=1e-9), norm[..., 0] >= MIN_STEP_M


def directions(path: Tensor, start: Tensor, initial: Tensor, valid: Tensor) -> Tensor:
    """Unit direction of travel ``[B, T, ..., 2]`` along ``path [B, T, ..., 2]`` (valid where
    ``valid [B, T, ...]``), from ``start [B, ..., 2]`` with ``initial`` direction."""
    heading, _ = _unit(initial)
    previous = start
    out = []
    for k in range(path.shape[1]):
        step, moved = _unit(path[:, k] - previous)
        moved = moved & valid[:, k]
        heading = torch.where(moved[..., None], step, heading)
        previous = torch.where(valid[:, k, ..., None], path[:, k], previous)
        out.append(heading)
    return torch.stack(out, 1)


def boxes_overlap(
    centre_a: Tensor, axis_a: Tensor, size_a: Tensor, centre_b: Tensor, axis_b: Tensor,
    size_b: Tensor,
) -> Tensor:  # fmt: skip
    """Whether oriented boxes A and B overlap (broadcast): centres ``[..., 2]``, unit length
    axes ``[..., 2]``, sizes ``[..., 2]`` (length, width)."""
    d = centre_b - centre_a
    separated = None
    for n in (axis_a, _normal(axis_a), axis_b, _normal(axis_b)):
        gap = (d * n).sum(-1).abs() > _reach(axis_a, size_a, n) + _reach(axis_b, size_b, n)
        separated = gap if separated is None else separated | gap
    return ~separated


def _normal(axis: Tensor) -> Tensor:
    return torch.stack((-axis[..., 1], axis[..., 0]), -1)


def _reach(axis: Tensor, size: Tensor, n: Tensor) -> Tensor:
    """Half-extent of a box (``axis``, ``size``) projected on the unit vector ``n``."""
    along = (axis * n).sum(-1).abs()
    across = (_normal(axis) * n).sum(-1).abs()
    return size[..., 0] / 2 * along + size[..., 1] / 2 * across


def colliding_steps(target: Tensor, valid: Tensor, batch: Mapping[str, Tensor]) -> Tensor:
    """``[B, T_f]`` bool: the steps at which the box of ``target [B, T_f, 2]`` (a forecast or the
    truth, its points valid where ``valid [B, T_f]``) overlaps some other agent's box at its true
    future position. Agents of unknown size (0) never collide; nor does a target of unknown
    size, or at an invalid step."""
    size = batch["agent_size"].to(target.dtype)
    known = (size[..., :2] > 0).all(-1)
    hist = batch["hist"].to(target.dtype)
    last, last_ok = hist[:, -1, :, :2], batch["hist_mask"][:, -1].bool()
    velocity = torch.where(last_ok[..., None], hist[:, -1, :, 2:4], torch.zeros_like(last))
    forward = torch.zeros_like(velocity)
    forward[..., 1] = 1.0
    initial = torch.where(_unit(velocity)[1][..., None], velocity, forward)
    others = batch["agents_fut"][:, :, 1:].to(target.dtype)
    others_ok = batch["agents_fut_mask"][:, :, 1:].bool() & known[:, None, 1:]
    other_axis = directions(others, last[:, 1:], initial[:, 1:], others_ok)
    origin = torch.zeros_like(last[:, 0])
    target_axis = directions(target, origin, initial[:, 0], valid)
    back = size[..., 2:3]
    target_centre = target - back[:, None, 0] * target_axis
    others_centre = others - back[:, None, 1:] * other_axis
    hit = boxes_overlap(
        target_centre[:, :, None], target_axis[:, :, None], size[:, None, :1, :2],
        others_centre, other_axis, size[:, None, 1:, :2],
    )  # fmt: skip
    return (hit & others_ok).any(-1) & valid & known[:, :1]
