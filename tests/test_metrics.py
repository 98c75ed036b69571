"""Metrics and the CV baseline against direct numpy computations."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from safecast.core.contract import collate
from safecast.evaluation.metrics import (
    ADEFDE,
    APOLLO_WEIGHTS,
    CollisionRate,
    HorizonRMSE,
    ManeuverAccuracy,
    MeanNLL,
    PerTypeADEFDE,
    horizon_index,
)
from safecast.models.baselines import ConstantVelocity, constant_velocity

T_F = 25
RATE = 5.0


def make_batches(
    seed: int = 0, sizes: tuple[int, ...] = (7, 13, 5), t_f: int = T_F, dead_step: int = 9
) -> list[dict]:
    """Random batches with random masks, some samples fully masked, ``dead_step`` of the
    second batch masked for every sample (9 = the 2 s horizon at 5 Hz)."""
    rng = np.random.default_rng(seed)
    batches = []
    for b in sizes:
        fut = rng.normal(0, 5, (b, t_f, 2))
        pred = fut + rng.normal(0, 1, (b, t_f, 2))
        mask = rng.random((b, t_f)) < 0.7
        mask[0] = False  # a sample with no valid step
        mask[1, -1] = False  # final step missing: FDE at an earlier step
        fut[~mask] = 0.0
        batches.append(
            {
                "pred": torch.tensor(pred, dtype=torch.float32),
                "fut": torch.tensor(fut, dtype=torch.float32),
                "fut_mask": torch.tensor(mask),
                "agent_type": torch.tensor(rng.integers(0, 6, b)),
                "nll": torch.tensor(np.where(mask, rng.normal(2, 1, (b, t_f)), np.nan)),
                "lat": torch.tensor(rng.random((b, 3))),
                "lon": torch.tensor(rng.random((b, 3))),
                "lat_y": torch.tensor(rng.integers(0, 3, b)),
                "lon_y": torch.tensor(rng.integers(0, 3, b)),
            }
        )
    batches[1]["fut_mask"][:, dead_step] = False
    return batches


def cat(batches: list[dict]) -> dict:
    return {k: torch.cat([b[k] for b in batches]) for k in batches[0]}


def np_of(batches: list[dict]) -> dict:
    return {
        k: v.double().numpy() if v.is_floating_point() else v.numpy()
        for k, v in cat(batches).items()
    }


def np_ade_fde(pred, fut, mask):
    ade, fde, keep = [], [], []
    for p, f, m in zip(pred, fut, mask, strict=True):
        idx = np.flatnonzero(m)
        keep.append(idx.size > 0)
        if idx.size:
            d = np.linalg.norm(p[idx] - f[idx], axis=-1)
            ade.append(d.mean())
            fde.append(d[-1])
        else:
            ade.append(np.nan)
            fde.append(np.nan)
    return np.array(ade), np.array(fde), np.array(keep)


def feed(metric, batches, keys):
    for b in batches:
        metric.update(*(b[k] for k in keys))
    return metric.compute()


def assert_dicts_close(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(
            np.asarray(a[k], dtype=float),
            np.asarray(b[k], dtype=float),
            rtol=1e-9,
            atol=1e-9,
            err_msg=k,
        )


@pytest.mark.parametrize(("h", "rate", "idx"), [(1, 5, 4), (5, 5, 24), (1, 2, 1), (3, 2, 5)])
def test_horizon_index(h: float, rate: float, idx: int) -> None:
    assert horizon_index(h, rate) == idx


def test_horizon_rmse_matches_numpy() -> None:
    batches = make_batches()
    a = np_of(batches)
    sq = ((a["pred"] - a["fut"]) ** 2).sum(-1)
    ref = {}
    for h in (1, 2, 3, 4, 5):
        i = horizon_index(h, RATE)
        ref[f"rmse_{h}s"] = np.sqrt(sq[a["fut_mask"][:, i], i].mean())
    ref["rmse_avg"] = np.mean(list(ref.values()))
    metric = HorizonRMSE(RATE)
    out = feed(metric, batches, ("pred", "fut", "fut_mask"))
    assert_dicts_close({k: v.item() for k, v in out.items()}, ref)
    curve = [np.sqrt(sq[a["fut_mask"][:, i], i].mean()) for i in range(T_F)]
    np.testing.assert_allclose(metric.compute_per_step().numpy(), curve, rtol=1e-9)


def test_horizon_rmse_apollo_rate() -> None:
    batches = make_batches(seed=3, t_f=6, dead_step=2)
    a = np_of(batches)
    sq = ((a["pred"] - a["fut"]) ** 2).sum(-1)
    out = feed(HorizonRMSE(2.0, (1, 2, 3)), batches, ("pred", "fut", "fut_mask"))
    for h, i in ((1, 1), (2, 3), (3, 5)):
        m = a["fut_mask"][:, i]
        assert out[f"rmse_{h}s"].item() == pytest.approx(np.sqrt(sq[m, i].mean()), rel=1e-9)


def test_horizon_with_no_valid_sample_is_nan() -> None:
    b = make_batches()[1]
    out = HorizonRMSE(RATE)(b["pred"], b["fut"], b["fut_mask"])
    assert torch.isnan(out["rmse_2s"]) and torch.isfinite(out["rmse_1s"])


def test_ade_fde_matches_numpy() -> None:
    batches = make_batches()
    a = np_of(batches)
    ade, fde, keep = np_ade_fde(a["pred"], a["fut"], a["fut_mask"])
    out = feed(ADEFDE(), batches, ("pred", "fut", "fut_mask"))
    assert_dicts_close(
        {k: v.item() for k, v in out.items()}, {"ade": ade[keep].mean(), "fde": fde[keep].mean()}
    )


def test_per_type_wsade_matches_numpy() -> None:
    batches = make_batches(seed=1, sizes=(40, 30, 50))
    a = np_of(batches)
    ade, fde, keep = np_ade_fde(a["pred"], a["fut"], a["fut_mask"])
    ref = {}
    for name, codes in (("vehicle", (1, 2)), ("pedestrian", (3,)), ("bicycle", (4,))):
        sel = np.isin(a["agent_type"], codes) & keep
        ref[f"ade_{name}"], ref[f"fde_{name}"] = ade[sel].mean(), fde[sel].mean()
    ref["wsade"] = sum(w * ref[f"ade_{g}"] for g, w in APOLLO_WEIGHTS.items())
    ref["wsfde"] = sum(w * ref[f"fde_{g}"] for g, w in APOLLO_WEIGHTS.items())
    out = feed(PerTypeADEFDE(), batches, ("pred", "fut", "fut_mask", "agent_type"))
    assert_dicts_close({k: v.item() for k, v in out.items()}, ref)


def test_mean_nll_matches_numpy_and_ignores_masked_values() -> None:
    batches = make_batches(seed=2)
    a = np_of(batches)
    m = a["fut_mask"]
    ref = {"nll": a["nll"][m].mean()}
    ref.update(
        {
            f"nll_{h}s": a["nll"][m[:, i], i].mean()
            for h in (1, 2, 3, 4, 5)
            for i in [horizon_index(h, RATE)]
        }
    )
    metric = MeanNLL(RATE)
    out = feed(metric, batches, ("nll", "fut_mask"))
    assert_dicts_close({k: v.item() for k, v in out.items()}, ref)
    assert metric.compute_per_step().shape == (T_F,)


def test_maneuver_accuracy_matches_numpy() -> None:
    batches = make_batches(seed=4)
    a = np_of(batches)
    out = feed(ManeuverAccuracy(), batches, ("lat", "lat_y", "lon", "lon_y"))
    assert out["lat_acc"].item() == pytest.approx((a["lat"].argmax(1) == a["lat_y"]).mean())
    assert out["lon_acc"].item() == pytest.approx((a["lon"].argmax(1) == a["lon_y"]).mean())
    labels = ManeuverAccuracy()(
        batches[0]["lat_y"], batches[0]["lat_y"], batches[0]["lon_y"], (batches[0]["lon_y"] + 1) % 3
    )
    assert labels["lat_acc"].item() == 1.0 and labels["lon_acc"].item() == 0.0


METRICS = [
    (lambda: HorizonRMSE(RATE), ("pred", "fut", "fut_mask")),
    (ADEFDE, ("pred", "fut", "fut_mask")),
    (PerTypeADEFDE, ("pred", "fut", "fut_mask", "agent_type")),
    (lambda: MeanNLL(RATE), ("nll", "fut_mask")),
    (ManeuverAccuracy, ("lat", "lat_y", "lon", "lon_y")),
]


@pytest.mark.parametrize(("make", "keys"), METRICS)
def test_accumulation_equals_one_shot_and_reset(make, keys) -> None:
    batches = make_batches(seed=5, sizes=(30, 40, 20))
    metric = make()
    accumulated = feed(metric, batches, keys)
    assert_dicts_close(accumulated, feed(make(), [cat(batches)], keys))
    metric.reset()
    assert_dicts_close(feed(metric, batches[:1], keys), feed(make(), batches[:1], keys))


def test_bad_shapes_raise() -> None:
    b = make_batches()[0]
    pred, fut, mask = b["pred"], b["fut"], b["fut_mask"]
    with pytest.raises(ValueError, match="pred"):
        ADEFDE().update(pred[..., :1], fut, mask)
    with pytest.raises(ValueError, match="fut "):
        ADEFDE().update(pred, fut[:, :-1], mask)
    with pytest.raises(ValueError, match="fut_mask"):
        HorizonRMSE(RATE).update(pred, fut, mask[:, :-1])
    with pytest.raises(ValueError, match="T_f"):
        HorizonRMSE(RATE).update(pred[:, :20], fut[:, :20], mask[:, :20])
    with pytest.raises(ValueError, match="num_steps"):
        HorizonRMSE(RATE, num_steps=20)
    with pytest.raises(ValueError, match="does not fall"):
        HorizonRMSE(RATE, (0.1,))
    with pytest.raises(ValueError, match="agent_type"):
        PerTypeADEFDE().update(pred, fut, mask, b["agent_type"][:, None].expand(-1, 3))
    with pytest.raises(ValueError, match="weights"):
        PerTypeADEFDE(weights={"vehicle": 1.0})
    with pytest.raises(ValueError, match="nll"):
        MeanNLL(RATE).update(b["nll"][0], mask[0])
    with pytest.raises(ValueError, match="lat_pred"):
        ManeuverAccuracy().update(b["lat"][:, :2], b["lat_y"], b["lon"], b["lon_y"])
    with pytest.raises(ValueError, match="hist"):
        constant_velocity({"hist": torch.zeros(2, 16, 6), "hist_mask": torch.ones(2, 16)}, 25, 0.2)


def cv_sample(hist_xy: np.ndarray, vel: np.ndarray, mask: np.ndarray, t_f: int = T_F) -> dict:
    """A contract sample with the target only; ``vel`` fills the recorded vx, vy."""
    t_h = len(hist_xy)
    hist = np.zeros((t_h, 1, 6), np.float32)
    hist[:, 0, :2], hist[:, 0, 2:4] = hist_xy, vel
    return {
        "hist": hist,
        "hist_mask": mask[:, None],
        "lane": np.full((t_h, 1), -1),
        "agent_type": np.ones(1, np.int64),
        "fut": np.zeros((t_f, 2), np.float32),
        "fut_mask": np.ones(t_f, bool),
        "lat_maneuver": np.int64(0),
        "lon_maneuver": np.int64(0),
        "origin": np.zeros(2),
        "heading": np.float64(0),
        "meta": np.zeros(3, np.int64),
    }


def test_constant_velocity_straight_line_and_masked_previous_point() -> None:
    dt, t_h = 0.2, 16
    v, shift = np.array([0.3, 12.0]), np.array([1.0, -2.0])
    line = (np.arange(t_h) - (t_h - 1))[:, None] * dt * v  # ends at the origin
    masked = np.ones(t_h, bool)
    masked[-2] = False
    samples = [
        cv_sample(line, np.zeros((t_h, 2)), np.ones(t_h, bool)),  # recorded v ignored
        cv_sample(line + shift, np.tile([1.0, 20.0], (t_h, 1)), masked),
    ]
    batch = collate(samples)
    out = constant_velocity(batch, T_F, dt).numpy()
    steps = np.arange(1, T_F + 1)[:, None] * dt
    np.testing.assert_allclose(out[0], steps * v, atol=1e-5)
    np.testing.assert_allclose(out[1], shift + steps * [1.0, 20.0], atol=1e-5)

    traj = ConstantVelocity(dt, T_F)(batch).traj
    assert traj.shape == (2, 1, T_F, 5)
    np.testing.assert_array_equal(traj[:, 0, :, :2].numpy(), out)
    assert (traj[..., 2:4] == 1).all() and (traj[..., 4] == 0).all()


def test_ellipse_coverage_is_nominal_for_samples_of_the_predicted_gaussians() -> None:
    from torch.distributions import MultivariateNormal

    from safecast.evaluation.metrics import ELLIPSE_NOMINAL, EllipseCoverage

    g = torch.Generator().manual_seed(0)
    b, t_f = 4000, 10
    mode = torch.zeros(b, t_f, 5)
    mode[..., :2] = torch.randn(b, t_f, 2, generator=g) * 5
    mode[..., 2:4] = 0.2 + torch.rand(b, t_f, 2, generator=g) * 3
    mode[..., 4] = torch.rand(b, t_f, generator=g) * 1.8 - 0.9
    sx, sy, rho = mode[..., 2], mode[..., 3], mode[..., 4]
    cov = torch.stack(
        [torch.stack([sx * sx, rho * sx * sy], -1), torch.stack([rho * sx * sy, sy * sy], -1)], -2
    )
    torch.manual_seed(1)
    fut = MultivariateNormal(mode[..., :2], covariance_matrix=cov).sample()
    mask = torch.ones(b, t_f, dtype=torch.bool)
    for k in (1, 2):
        metric = EllipseCoverage(5.0, k, horizons_s=(1.0, 2.0), num_steps=t_f)
        metric.update(mode, fut, mask)
        values = metric.compute()
        assert float(values[f"cover{k}sigma"]) == pytest.approx(ELLIPSE_NOMINAL[k], abs=0.01)
        assert float(values[f"cover{k}sigma_2s"]) == pytest.approx(ELLIPSE_NOMINAL[k], abs=0.03)
    overconfident = mode.clone()
    overconfident[..., 2:4] /= 3
    metric = EllipseCoverage(5.0, 1, horizons_s=(1.0,), num_steps=t_f)
    metric.update(overconfident, fut, mask)
    assert float(metric.compute()["cover1sigma"]) < 0.2


def _scene(others_xy: list[tuple[float, float]], speed: float = 10.0, t_f: int = 5) -> dict:
    """Target at the origin and other agents at fixed offsets, all driving at ``speed`` along
    +y at 5 Hz; one sample."""
    n = 1 + len(others_xy)
    start = torch.tensor([(0.0, 0.0), *others_xy])
    times = torch.arange(1, t_f + 1, dtype=torch.float32)[:, None, None] * 0.2
    agents_fut = start[None] + times * torch.tensor([0.0, speed])
    hist = torch.zeros(1, 2, n, 6)
    hist[0, -1, :, :2] = start
    return {
        "hist": hist,
        "hist_mask": torch.ones(1, 2, n, dtype=torch.bool),
        "agents_fut": agents_fut[None],
        "agents_fut_mask": torch.ones(1, t_f, n, dtype=torch.bool),
        "fut": agents_fut[None, :, 0].clone(),
        "fut_mask": torch.ones(1, t_f, dtype=torch.bool),
    }


def test_rss_violation_rate_hand_made_scenes() -> None:
    from safecast.evaluation.metrics import RSSViolationRate
    from safecast.safety.params import RSSParams
    from safecast.safety.rss import rss_lateral, rss_longitudinal

    p = RSSParams(rho=0.5, a_max=2.0, b_min=4.0, b_max=8.0, alpha_max_lat=0.2, beta_min_lat=0.8,
                  mu=0.5)  # fmt: skip
    gap = float(rss_longitudinal(10.0, 10.0, p))
    assert 5.0 < gap < 40.0
    assert float(rss_lateral(0.0, 0.0, p)) < 3.7

    def rates(others, pred=None, **kw):
        batch = _scene(others, **kw)
        metric = RSSViolationRate(dt=0.2)
        metric.update(batch["fut"] if pred is None else pred, batch, p)
        return {k: float(v) for k, v in metric.compute().items()}

    close = rates([(0.0, 5.0)])
    assert close == {"rss_violation": 1.0, "rss_violation_true": 1.0}
    assert rates([(0.0, gap + 1.0)])["rss_violation"] == 0.0
    assert rates([(0.0, -5.0)])["rss_violation"] == 1.0  # the other agent is the rear one
    assert rates([(3.7, 0.0)])["rss_violation"] == 0.0  # alongside, laterally safe (Eq. rss2)
    assert rates([(0.3, 0.0)])["rss_violation"] == 1.0  # alongside and laterally too close
    assert rates([(0.3, gap + 1.0)])["rss_violation"] == 0.0  # longitudinally safe
    slow = _scene([(0.0, 5.0)])["fut"] * 0.0  # a forecast that stands still stays behind
    standing = rates([(0.0, 5.0)], pred=slow)
    assert standing["rss_violation"] < 1.0 and standing["rss_violation_true"] == 1.0
    batch = _scene([(0.0, 5.0)])
    batch["agents_fut_mask"][:, :, 1] = False
    metric = RSSViolationRate(dt=0.2)
    metric.update(batch["fut"], batch, p)
    assert float(metric.compute()["rss_violation"]) == 0.0  # unobserved agents are ignored
    batch = _scene([(0.0, 5.0)])
    batch["fut_mask"][:, 2] = False
    metric = RSSViolationRate(dt=0.2)
    metric.update(batch["fut"], batch, p)
    assert float(metric.steps) == 3  # step 2 and the step after it have no true velocity


@pytest.mark.parametrize("sigmas", [1, 2])
def test_mixture_coverage_is_nominal_for_points_drawn_from_the_mixture(sigmas) -> None:
    """Two well-separated modes (weights 0.3/0.7) and a single Gaussian: true points drawn from
    the forecast itself fall inside its 39.3 % / 86.5 % highest-density region at that rate."""
    from safecast.evaluation.metrics import ELLIPSE_NOMINAL, EllipseCoverage, MixtureCoverage

    g = torch.Generator().manual_seed(0)
    b, t_f = 3000, 2
    traj = torch.zeros(b, 2, t_f, 5)
    traj[:, 1, :, 0] = 30.0
    traj[..., 2], traj[..., 3], traj[..., 4] = 1.0, 2.0, 0.5
    log_w = torch.tensor([0.3, 0.7]).log().expand(b, 2)
    mode = (torch.rand(b, generator=g) < 0.7).long()
    eps = torch.randn(b, t_f, 2, generator=g)
    chosen = traj[torch.arange(b), mode]
    fut = (
        chosen[..., :2]
        + torch.stack((eps[..., 0], 0.5 * eps[..., 0] + 0.75**0.5 * eps[..., 1]), -1)
        * chosen[..., 2:4]
    )
    mask = torch.ones(b, t_f, dtype=torch.bool)
    mixture = MixtureCoverage(RATE, per_batch=b, horizons_s=(0.2,), num_steps=t_f)
    mixture.update(traj, log_w, fut, mask)
    assert float(mixture.compute()[f"mixture_cover{sigmas}sigma"]) == pytest.approx(
        ELLIPSE_NOMINAL[sigmas], abs=0.03
    )
    single = EllipseCoverage(RATE, sigmas, horizons_s=(0.2,), num_steps=t_f)
    single.update(chosen, fut, mask)
    one_mode = MixtureCoverage(RATE, per_batch=b, horizons_s=(0.2,), num_steps=t_f)
    one_mode.update(chosen[:, None], torch.zeros(b, 1), fut, mask)
    assert float(one_mode.compute()[f"mixture_cover{sigmas}sigma"]) == pytest.approx(
        float(single.compute()[f"cover{sigmas}sigma"]), abs=0.03
    )


def test_mixture_coverage_draws_the_same_points_after_a_reset() -> None:
    """A second test pass in the same process (``reset`` in between) scores exactly alike."""
    from safecast.evaluation.metrics import MixtureCoverage

    g = torch.Generator().manual_seed(1)
    b, t_f = 64, 3
    traj = torch.randn(b, 2, t_f, 5, generator=g)
    traj[..., 2:4] = traj[..., 2:4].abs() + 0.5
    traj[..., 4] = 0.0
    log_w = torch.randn(b, 2, generator=g).log_softmax(-1)
    fut = torch.randn(b, t_f, 2, generator=g)
    mask = torch.ones(b, t_f, dtype=torch.bool)
    metric = MixtureCoverage(RATE, draws=16, per_batch=b, horizons_s=(0.2,), num_steps=t_f)
    passes = []
    for _ in range(2):
        metric.update(traj, log_w, fut, mask)
        passes.append({k: float(v) for k, v in metric.compute().items()})
        metric.reset()
    assert passes[0] == passes[1]


def test_oriented_boxes_overlap_by_the_separating_axis_test() -> None:
    from safecast.safety.collisions import boxes_overlap

    size, up = torch.tensor([4.0, 2.0]), torch.tensor([0.0, 1.0])
    at = lambda *xy: torch.tensor(xy)  # noqa: E731
    assert boxes_overlap(at(0.0, 0.0), up, size, at(0.0, 3.9), up, size)
    assert not boxes_overlap(at(0.0, 0.0), up, size, at(0.0, 4.1), up, size)
    side = torch.tensor([1.0, 0.0])  # B turned 90°: its half-length 2 m reaches across
    assert boxes_overlap(at(0.0, 0.0), up, size, at(2.9, 0.0), side, size)
    assert not boxes_overlap(at(0.0, 0.0), up, size, at(3.1, 0.0), side, size)
    # Two 4 x 1 m boxes at 45°, side by side: their axis-aligned hulls overlap, they do not.
    diagonal, thin = torch.tensor([1.0, 1.0]) / 2**0.5, torch.tensor([4.0, 1.0])
    assert not boxes_overlap(at(0.0, 0.0), diagonal, thin, at(1.5, -1.5), diagonal, thin)
    assert boxes_overlap(at(0.0, 0.0), diagonal, thin, at(0.5, -0.5), diagonal, thin)


def test_collision_rate_hand_made_scene() -> None:
    """A 4 x 2 m car ahead comes back towards the target: the forecast meets it at the last of
    three steps (gaps 9, 5, 2 m), the true future never (9.8, 6.6, 4.4 m); a third agent of
    unknown size right on the target is ignored."""
    hist = torch.zeros(1, 2, 3, 6)
    hist[0, :, 1, 1], hist[0, :, 1, 3] = 12.0, -5.0
    hist[0, :, 2, 1] = 0.5
    batch = {
        "hist": hist,
        "hist_mask": torch.ones(1, 2, 3, dtype=torch.bool),
        "fut": torch.tensor([[[0.0, 0.2], [0.0, 0.4], [0.0, 0.6]]]),
        "fut_mask": torch.ones(1, 3, dtype=torch.bool),
        "agent_size": torch.tensor([[[4.0, 2.0, 0.0], [4.0, 2.0, 0.0], [0.0, 0.0, 0.0]]]),
        "agents_fut": torch.zeros(1, 3, 3, 2),
        "agents_fut_mask": torch.ones(1, 3, 3, dtype=torch.bool),
    }
    batch["agents_fut"][0, :, 1, 1] = torch.tensor([10.0, 7.0, 5.0])
    batch["agents_fut"][0, :, 2, 1] = torch.tensor([1.0, 2.0, 3.0])
    pred = torch.tensor([[[0.0, 1.0], [0.0, 2.0], [0.0, 3.0]]])
    metric = CollisionRate()
    metric.update(pred, batch)
    out = metric.compute()
    assert out["collision"].item() == pytest.approx(1 / 3)
    assert out["collision_true"].item() == 0.0
    batch["fut_mask"][0, 2] = False  # the colliding step is unobserved: not scored
    metric.reset()
    metric.update(pred, batch)
    assert metric.compute()["collision"].item() == 0.0
    assert metric.steps.item() == 2


def test_collision_boxes_sit_behind_front_centre_positions() -> None:
    """NGSIM positions are front centres: a 4 m car whose front is at 3 m and a 2 m car whose
    front is at 5.5 m are 1 m apart (no collision); read as box centres they would overlap."""
    batch = {
        "hist": torch.zeros(1, 1, 2, 6),
        "hist_mask": torch.ones(1, 1, 2, dtype=torch.bool),
        "fut": torch.tensor([[[0.0, 3.0]]]),
        "fut_mask": torch.ones(1, 1, dtype=torch.bool),
        "agents_fut": torch.tensor([[[[0.0, 3.0], [0.0, 5.5]]]]),
        "agents_fut_mask": torch.ones(1, 1, 2, dtype=torch.bool),
    }
    for back, expected in (((2.0, 1.0), 0.0), ((0.0, 0.0), 1.0)):
        batch["agent_size"] = torch.tensor([[[4.0, 2.0, back[0]], [2.0, 2.0, back[1]]]])
        metric = CollisionRate()
        metric.update(batch["fut"], batch)
        assert metric.compute()["collision"].item() == expected, back
