"""Synthetic batches in the sample contract: highway-like scenes for the network tests."""

from __future__ import annotations

import torch


def make_batch(b: int = 4, t_h: int = 16, n: int = 6, t_f: int = 25, seed: int = 0):
    """Highway-like scene: agents on three lanes around the target, ~15 m/s, some unobserved."""
    g = torch.Generator().manual_seed(seed)
    lane = torch.randint(0, 3, (b, 1, n), generator=g).expand(b, t_h, n).clone()
    x0 = (lane[:, :1].float() - 1) * 3.7 + 0.3 * torch.randn(b, 1, n, generator=g)
    y0 = torch.randn(b, 1, n, generator=g) * 15
    vy = 15 + 3 * torch.randn(b, 1, n, generator=g)
    vx = 0.3 * torch.randn(b, 1, n, generator=g)
    steps = torch.arange(t_h, dtype=torch.float32).view(1, t_h, 1) - (t_h - 1)
    hist = torch.zeros(b, t_h, n, 6)
    hist[..., 0] = x0 + vx * steps * 0.2
    hist[..., 1] = y0 + vy * steps * 0.2
    hist[..., 2], hist[..., 3] = vx.expand(b, t_h, n), vy.expand(b, t_h, n)
    hist[..., 4:] = 0.1 * torch.randn(b, t_h, n, 2, generator=g)
    hist[:, :, 0, :2] -= hist[:, -1:, 0, :2]
    mask = torch.rand(b, t_h, n, generator=g) > 0.15
    mask[:, :, 0] = True
    mask[:, :3, 0] = torch.rand(b, 3, generator=g) > 0.5
    lane = lane.masked_fill(~mask, -1)
    lane[:, :, 1:2] = -1
    future = torch.arange(1, t_f + 1, dtype=torch.float32).view(1, t_f) * 0.2
    fut = torch.stack((vx[:, 0, :1] * future, vy[:, 0, :1] * future), -1)
    return {
        "hist": hist * mask[..., None],
        "hist_mask": mask,
        "lane": lane,
        "agent_type": torch.randint(1, 3, (b, n), generator=g),
        "fut": fut,
        "fut_mask": torch.rand(b, t_f, generator=g) > 0.1,
        "lat_maneuver": torch.randint(0, 3, (b,), generator=g),
        "lon_maneuver": torch.randint(0, 3, (b,), generator=g),
    }
