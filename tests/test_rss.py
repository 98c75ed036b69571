"""RSS distances (Eq. rss1/rss2), DSG node features and RSS parameter estimation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from safecast.core.errors import ConfigError
from safecast.safety import (
    RSSParams,
    estimate_rss_params,
    lane_relations,
    rss_lateral,
    rss_longitudinal,
    rss_node_features,
)
from safecast.safety.rss import LANE_WIDTH

P = RSSParams(rho=1.0, a_max=2.0, b_min=4.0, b_max=8.0, alpha_max_lat=0.5, beta_min_lat=1.0, mu=0.5)


def test_longitudinal_hand_computed() -> None:
    # 10·1 + ½·2·1² + (10 + 1·2)²/(2·4) − 10²/(2·8) = 10 + 1 + 18 − 6.25
    assert rss_longitudinal(10.0, 10.0, P) == pytest.approx(22.75)
    # front much faster: negative before the clamp
    assert rss_longitudinal(0.0, 20.0, P) == 0.0
    # standing rear vehicle behind a standing front one: ½ a ρ² + (ρ a)²/(2 b_min)
    assert rss_longitudinal(0.0, 0.0, P) == pytest.approx(1.0 + 0.5)


def test_lateral_hand_computed() -> None:
    # left moves right at 0.2, right moves left at 0.3 (v2 = −0.3):
    # (0.2 + 0.7)/2 + 0.7²/2 − ((−0.3 − 0.8)/2 − 0.8²/2) = 0.695 + 0.87
    assert rss_lateral(0.2, -0.3, P) == pytest.approx(0.5 + 1.565)
    # moving apart fast: clamp, margin only
    assert rss_lateral(-2.0, 2.0, P) == pytest.approx(0.5)
    # symmetric in the roles
    assert rss_lateral(0.1, -0.4, P) == pytest.approx(rss_lateral(0.4, -0.1, P))


def test_numpy_and_torch_agree() -> None:
    v_r = np.linspace(0, 40, 9)
    v_f = np.linspace(40, 0, 9)
    np.testing.assert_allclose(
        rss_longitudinal(v_r, v_f, P),
        rss_longitudinal(torch.from_numpy(v_r), torch.from_numpy(v_f), P).numpy(),
    )
    np.testing.assert_allclose(
        rss_lateral(v_r / 10, -v_f / 10, P),
        rss_lateral(torch.from_numpy(v_r / 10), torch.from_numpy(-v_f / 10), P).numpy(),
    )


def test_monotonicity_and_sign() -> None:
    v = torch.linspace(-5.0, 45.0, 101)
    d = rss_longitudinal(v[:, None], v[None, :], RSSParams.highway())
    assert (d >= 0).all()
    assert (d.diff(dim=0) >= 0).all(), "non-decreasing in the rear speed"
    assert (d.diff(dim=1) <= 0).all(), "non-increasing in the front speed"
    u = torch.linspace(-3.0, 3.0, 61)
    lat = rss_lateral(u[:, None], -u[None, :], RSSParams.highway())
    assert (lat >= RSSParams.highway().mu).all()
    assert (lat.diff(dim=0) >= 0).all() and (lat.diff(dim=1) >= 0).all()


def _scene() -> dict[str, torch.Tensor]:
    """Agent 0 behind agent 1 in lane 1; agent 2 in lane 2; agent 3 masked in lane 1."""
    hist = torch.zeros(1, 1, 4, 6)
    hist[0, 0, 0] = torch.tensor([0.0, 0.0, 0.2, 10.0, 0, 0])
    hist[0, 0, 1] = torch.tensor([0.0, 20.0, 0.0, 5.0, 0, 0])
    hist[0, 0, 2] = torch.tensor([3.7, 5.0, -0.3, 12.0, 0, 0])
    hist[0, 0, 3] = torch.tensor([0.0, -10.0, 0.0, 30.0, 0, 0])
    mask = torch.tensor([[[True, True, True, False]]])
    lane = torch.tensor([[[1, 1, 2, 1]]])
    return {"hist": hist, "mask": mask, "lane": lane}


def test_node_features_hand_computed() -> None:
    s = _scene()
    f = rss_node_features(s["hist"], s["mask"], s["lane"], P)[0, 0]
    lon01 = rss_longitudinal(10.0, 5.0, P)
    torch.testing.assert_close(f[:, 0], torch.tensor([lon01, lon01, 0.0, 0.0], dtype=torch.float32))
    lat02, lat12 = rss_lateral(0.2, -0.3, P), rss_lateral(0.0, -0.3, P)
    torch.testing.assert_close(
        f[:, 1], torch.tensor([lat02, lat12, max(lat02, lat12), 0.0], dtype=torch.float32)
    )


def test_node_features_ignore_masked_agents() -> None:
    s = _scene()
    base = rss_node_features(s["hist"], s["mask"], s["lane"], P)
    s["hist"][0, 0, 3] = torch.tensor([0.1, 1.0, 5.0, 50.0, 3.0, 3.0])
    s["lane"][0, 0, 3] = 2
    torch.testing.assert_close(rss_node_features(s["hist"], s["mask"], s["lane"], P), base)


def test_node_features_unknown_lanes_use_offsets() -> None:
    s = _scene()
    known = rss_node_features(s["hist"], s["mask"], s["lane"], P)
    unknown = rss_node_features(s["hist"], s["mask"], torch.full_like(s["lane"], -1), P)
    torch.testing.assert_close(unknown, known)
    same, adjacent = lane_relations(torch.tensor([0.0, 1.0, 2.0, 6.0]), torch.full((4,), -1))
    assert same[0].tolist() == [True, True, False, False]
    assert adjacent[0].tolist() == [False, False, True, False]


def test_node_features_equivariant_and_tie_symmetric() -> None:
    g = torch.Generator().manual_seed(0)
    hist = torch.randn(2, 3, 6, 6, generator=g) * 3
    hist[..., 1] = hist[..., 1].round()  # many exact ties in y
    mask = torch.rand(2, 3, 6, generator=g) > 0.2
    lane = torch.randint(-1, 3, (2, 3, 6), generator=g)
    f = rss_node_features(hist, mask, lane, P)
    perm = torch.randperm(6, generator=g)
    f_perm = rss_node_features(hist[:, :, perm], mask[:, :, perm], lane[:, :, perm], P)
    torch.testing.assert_close(f_perm, f[:, :, perm])
    assert (f[~mask] == 0).all()


def test_params_defaults_and_round_trip() -> None:
    hw, urban = RSSParams.highway(), RSSParams.urban()
    assert (hw.rho, hw.mu) == (0.8, 1.0)
    assert urban.mu == 2.5
    assert RSSParams.from_dict(hw.to_dict()) == hw
    with pytest.raises(dataclasses.FrozenInstanceError):
        hw.rho = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        RSSParams(b_min=0.0)
    with pytest.raises(ConfigError, match="a_max = nan: expected a finite positive number"):
        RSSParams(a_max=float("nan"))  # e.g. a checkpoint's net.rss edited: one line, no trace
    with pytest.raises(ValueError):
        RSSParams.from_dict({"rho": 1.0, "bogus": 2.0})


def test_estimate_rss_params() -> None:
    rng = np.random.default_rng(0)
    lon = rng.normal(0.0, 1.0, 200_000)
    lat = rng.normal(0.0, 0.3, 200_000)
    p = estimate_rss_params(lon, lat, RSSParams.highway())
    assert p.rho == 0.8 and p.mu == 1.0
    active_lat = np.abs(lat)[np.abs(lat) > 0.1]
    assert p.a_max == pytest.approx(np.percentile(lon[lon > 0.1], 99.0))
    assert p.b_max == pytest.approx(np.percentile(-lon[lon < -0.1], 99.9))
    assert p.b_min == pytest.approx(np.percentile(-lon[lon < -0.1], 90.0))
    assert p.alpha_max_lat == pytest.approx(np.percentile(active_lat, 99.0))
    assert p.b_min <= p.b_max
    steady = np.concatenate([np.zeros(100_000), lon[:1000]])
    assert estimate_rss_params(steady, lat, RSSParams.highway()).b_min == pytest.approx(
        p.b_min, rel=0.1
    )


def test_estimate_rss_params_floors_and_errors() -> None:
    gentle = np.array([-0.2, 0.2, -0.3, 0.3])
    p = estimate_rss_params(gentle, np.full(4, 0.11), RSSParams.urban())
    assert (p.a_max, p.b_min, p.b_max, p.beta_min_lat) == (0.5, 1.0, 1.0, 0.11)
    assert p.mu == 2.5
    base = RSSParams.urban()
    idle = estimate_rss_params(np.array([0.0, 0.01, -0.05]), np.zeros(3), base)
    assert (idle.a_max, idle.b_min, idle.alpha_max_lat) == (
        base.a_max,
        base.b_min,
        base.alpha_max_lat,
    )
    with pytest.raises(ValueError, match="empty"):
        estimate_rss_params(np.array([]), np.zeros(3), RSSParams.highway())
    with pytest.raises(ValueError, match="non-finite"):
        estimate_rss_params(np.array([1.0, np.nan, -1.0]), np.zeros(3), RSSParams.highway())


def _pairwise_reference(hist, mask, lane, p):
    """Every pair's Eq. rss1/rss2 distance in both role orders, then the largest per agent."""
    x, y, vx, vy = hist[..., 0], hist[..., 1], hist[..., 2], hist[..., 3]
    n = hist.shape[2]
    pair = mask[..., :, None] & mask[..., None, :] & ~torch.eye(n, dtype=torch.bool)
    both_known = (lane[..., :, None] >= 0) & (lane[..., None, :] >= 0)
    lane_gap = (lane[..., :, None] - lane[..., None, :]).abs().float()
    offset_gap = (x[..., :, None] - x[..., None, :]).abs() / LANE_WIDTH
    gap = torch.where(both_known, lane_gap, offset_gap)
    same, adjacent = gap < 0.5, (gap >= 0.5) & (gap < 1.5)

    def role_max(first, second, coord, related):
        i_first = (coord[..., :, None] <= coord[..., None, :]) & related
        i_second = (coord[..., :, None] >= coord[..., None, :]) & related
        return torch.maximum(first * i_first, second * i_second).amax(-1)

    v_i, v_j = vy[..., :, None], vy[..., None, :]
    lon = role_max(rss_longitudinal(v_i, v_j, p), rss_longitudinal(v_j, v_i, p), y, pair & same)
    u_i, u_j = vx[..., :, None], vx[..., None, :]
    lat = role_max(rss_lateral(u_i, u_j, p), rss_lateral(u_j, u_i, p), x, pair & adjacent)
    return torch.stack((lon, lat), -1)


@pytest.mark.parametrize("lanes", ["mixed", "known", "unknown"])
@pytest.mark.parametrize("seed", range(4))
def test_node_features_equal_the_pairwise_maximum(seed, lanes) -> None:
    g = torch.Generator().manual_seed(seed)
    b, t, n = 3, 4, 9
    hist = torch.randn(b, t, n, 6, generator=g) * torch.tensor([4.0, 30.0, 1.0, 8.0, 1.0, 1.0])
    hist[..., 3] += 10.0
    hist[..., 0, 0] = hist[..., 1, 0]  # a tie in x
    mask = torch.rand(b, t, n, generator=g) > 0.2
    lane = torch.randint(-1 if lanes == "mixed" else 0, 4, (b, t, n), generator=g)
    if lanes == "unknown":
        lane.fill_(-1)
    for p in (P, RSSParams.urban()):
        torch.testing.assert_close(
            rss_node_features(hist * mask[..., None], mask, lane, p),
            _pairwise_reference(hist * mask[..., None], mask, lane, p),
        )
