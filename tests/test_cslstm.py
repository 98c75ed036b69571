"""CS-LSTM baseline: parameter count, output contract, social grid, invariances, losses,
training, and the mode helpers generalised to 2 longitudinal classes."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from safecast.core.contract import LonManeuver
from safecast.core.forecast import Forecast, lon_labels_for
from safecast.evaluation.metrics import ManeuverAccuracy
from safecast.models.baselines import constant_velocity
from safecast.models.cslstm import CSLSTM, FOOT, CSLSTMConfig, social_grid_cells
from safecast.models.safecast import parameter_table
from safecast.training.losses import (
    bivariate_nll,
    forecast_loss,
    maneuver_ce,
)
from tests.batch_factory import make_batch

pytestmark = pytest.mark.usefixtures("one_thread")

CELL = 15 * FOOT


def scene(agents: list[tuple[float, float, int]], t_h: int = 8) -> dict[str, torch.Tensor]:
    """One sample; ``agents`` are (x, y, lane) at the last step (agent 0 the target, at the
    origin), all driving at 20 m/s and observed at every step."""
    n = len(agents)
    hist = torch.zeros(1, t_h, n, 6)
    steps = (torch.arange(t_h, dtype=torch.float32) - (t_h - 1)) * 0.2
    for i, (x, y, _) in enumerate(agents):
        hist[0, :, i, 0] = x
        hist[0, :, i, 1] = y + 20 * steps
        hist[0, :, i, 3] = 20
    lane = torch.tensor([a[2] for a in agents]).view(1, 1, n).expand(1, t_h, n).clone()
    return {"hist": hist, "hist_mask": torch.ones(1, t_h, n, dtype=torch.bool), "lane": lane}


def append_agents(batch, hist, mask, lane):
    out = dict(batch)
    out["hist"] = torch.cat((batch["hist"], hist), 2)
    out["hist_mask"] = torch.cat((batch["hist_mask"], mask), 2)
    out["lane"] = torch.cat((batch["lane"], lane), 2)
    if "agent_type" in batch:
        extra = torch.ones(hist.shape[0], hist.shape[2], dtype=torch.long)
        out["agent_type"] = torch.cat((batch["agent_type"], extra), 1)
    return out


def net(seed: int = 0, **kw) -> CSLSTM:
    torch.manual_seed(seed)
    return CSLSTM(CSLSTMConfig(**kw)).eval()


def assert_same(a: Forecast, b: Forecast) -> None:
    a, b = a.tensors(), b.tensors()
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-5, atol=1e-5)


def assert_differ(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> None:
    assert (a.traj - b.traj).abs().max() > 1e-4


def test_parameter_count_from_layer_sizes() -> None:
    emb, enc, dyn, dec, conv, conv31 = 32, 64, 32, 128, 64, 16
    social = conv31 * 5  # 13 rows -3x3-> 11 -3x1-> 9 -pool 2x1, pad 1-> 5
    context = social + dyn
    lstm = lambda i, h: 4 * h * (i + h) + 2 * 4 * h  # noqa: E731  (W_ih, W_hh, b_ih, b_hh)
    expected = (
        (2 * emb + emb)  # input embedding
        + lstm(emb, enc)  # shared encoder LSTM
        + (enc * dyn + dyn)  # dynamics embedding
        + (enc * conv * 3 * 3 + conv)  # social conv 3x3
        + (conv * conv31 * 3 + conv31)  # social conv 3x1
        + (context * 3 + 3)  # lateral head
        + (context * 2 + 2)  # longitudinal head
        + lstm(context + 3 + 2, dec)  # decoder LSTM
        + (dec * 5 + 5)  # bivariate Gaussian output
    )
    assert expected == 194_954
    model = CSLSTM(CSLSTMConfig())
    assert model.config.soc_embedding == social
    assert parameter_table(model)[-1] == ("total", expected)
    assert sum(p.numel() for p in model.parameters()) == expected


@pytest.mark.parametrize(
    ("b", "n", "t_h", "t_f"), [(1, 1, 16, 25), (5, 1, 16, 25), (3, 7, 16, 25), (2, 4, 6, 6)]
)
def test_output_shapes_and_constraints(b: int, n: int, t_h: int, t_f: int) -> None:
    model = net(t_f=t_f)
    batch = make_batch(b, t_h, n, t_f)
    for train in (True, False):
        model.train(train)
        out = model(batch)
        assert out.traj.shape == (b, 6, t_f, 5)
        assert out.lat_logits.shape == (b, 3) and out.lon_logits.shape == (b, 2)
        assert torch.isfinite(out.traj).all()
        assert (out.traj[..., 2:4] > 0).all() and (out.traj[..., 4].abs() < 1).all()
        assert out.most_probable().shape == (b, t_f, 5)
        assert out.mode_log_probs().shape == (b, 6)


def test_social_grid_cells() -> None:
    batch = scene(
        [
            (0.0, 0.0, 2),  # target: never in its own grid
            (0.2, 10.0, 2),  # own lane ahead: row floor((10 + 6.5 cell) / cell) = 8
            (-3.6, -20.0, 1),  # left lane behind: row 2
            (3.6, 0.0, -1),  # unknown lane, x = +1 lane: right, row 6
            (0.0, 40.0, 2),  # beyond 6.5 cells ahead: outside
            (7.4, 0.0, 4),  # two lanes right: outside
            (-3.7, -29.0, -1),  # unknown lane, left, row 0 (last row behind)
        ]
    )
    cells = social_grid_cells(batch["hist"], batch["hist_mask"], batch["lane"])
    assert cells.tolist() == [[-1, 8 * 3 + 1, 2 * 3 + 0, 6 * 3 + 2, -1, -1, 0]]
    # Masked at the last step: dropped even though observed before.
    batch["hist_mask"][0, -1, 1] = False
    assert social_grid_cells(batch["hist"], batch["hist_mask"], batch["lane"])[0, 1] == -1
    # Two in one cell: the nearer keeps it, wherever it stands in the agent order.
    for agents in (
        [(0.0, 0.0, 1), (0.0, 11.0, 1), (0.0, 9.5, 1)],
        [(0.0, 0.0, 1), (0.0, 9.5, 1), (0.0, 11.0, 1)],
    ):
        b = scene(agents)
        cells = social_grid_cells(b["hist"], b["hist_mask"], b["lane"])[0].tolist()
        near = 1 + [a[1] for a in agents[1:]].index(9.5)
        assert cells[near] == 25 and cells[3 - near] == -1


def test_padded_and_masked_agents_change_nothing() -> None:
    model = net()
    batch = make_batch(3, 16, 5, 25)
    ref = model(batch)
    b, t = batch["hist_mask"].shape[:2]
    padded = append_agents(
        batch,
        torch.zeros(b, t, 2, 6),
        torch.zeros(b, t, 2, dtype=torch.bool),
        torch.full((b, t, 2), -1),
    )
    assert_same(model(padded), ref)
    # An agent observed in the history but not at the last step has no cell.
    hist = torch.zeros(b, t, 1, 6)
    hist[:, :, 0, 1] = 5.0
    mask = torch.ones(b, t, 1, dtype=torch.bool)
    mask[:, -1] = False
    gone = append_agents(batch, hist * mask[..., None], mask, torch.full((b, t, 1), 1))
    assert_same(model(gone), ref)
    # Values at masked history steps are never read.
    noisy = dict(batch)
    noisy["hist"] = batch["hist"] + 50.0 * (~batch["hist_mask"])[..., None]
    assert_same(model(noisy), ref)


def test_masked_steps_hold_the_encoder_state() -> None:
    model = net()
    g = torch.Generator().manual_seed(1)
    xy = torch.randn(4, 10, 2, generator=g)
    mask = torch.ones(4, 10, dtype=torch.bool)
    mask[:, :3] = False
    with torch.no_grad():
        late = model.encode(xy, mask)
        torch.testing.assert_close(late, model.encode(xy[:, 3:], mask[:, 3:]))
        gap = mask.clone()
        gap[:, 6] = False
        keep = [t for t in range(10) if gap[0, t]]
        torch.testing.assert_close(model.encode(xy, gap), model.encode(xy[:, keep], gap[:, keep]))
        assert (model.encode(xy, torch.zeros_like(mask)) == 0).all()


def test_neighbour_outside_grid_changes_nothing_inside_changes_output() -> None:
    model = net()
    base = scene([(0.0, 0.0, 1), (3.6, 8.0, 2), (-3.6, -12.0, 0)])
    ref = model(base)
    for x, y, lane in ((0.0, 40.0, 1), (0.0, -35.0, 1), (8.0, 0.0, 3), (-7.5, 5.0, -1)):
        extra = scene([(0.0, 0.0, 1), (x, y, lane)])
        out = model(append_agents(base, *(extra[k][:, :, 1:] for k in extra)))
        assert_same(out, ref)
    extra = scene([(0.0, 0.0, 1), (0.0, 15.0, 1)])
    assert_differ(model(append_agents(base, *(extra[k][:, :, 1:] for k in extra))), ref)
    assert_differ(model(scene([(0.0, 0.0, 1)])), ref)


def test_neighbour_permutation_changes_nothing() -> None:
    model = net()
    agents = [(0.0, 0.0, 1), (3.6, 8.0, 2), (-3.6, -12.0, 0), (0.0, 20.0, 1), (0.0, -9.0, 1)]
    batch = scene(agents)
    ref = model(batch)
    order = [0, 3, 1, 4, 2]
    permuted = {k: v[:, :, order] for k, v in batch.items()}
    assert_same(model(permuted), ref)


def test_batched_equals_one_by_one() -> None:
    """Each sample's grid is its own: batching (and padding ``N``) changes no sample."""
    model = net()
    batch = make_batch(3, 12, 6, 25, seed=2)
    out = model(batch)
    assert (social_grid_cells(batch["hist"], batch["hist_mask"], batch["lane"]) >= 0).sum() > 3
    for i in range(3):
        alone = model({k: batch[k][i : i + 1] for k in ("hist", "hist_mask", "lane")})
        for k, value in out.tensors().items():
            torch.testing.assert_close(alone.tensors()[k][0], value[i], rtol=1e-5, atol=1e-5)


def test_ground_truth_never_read_and_cv_anchor() -> None:
    batch = make_batch()
    plain = net()(batch)
    stripped = {k: batch[k] for k in ("hist", "hist_mask", "lane")}
    assert_same(net()(stripped), plain)
    anchored = net(cv_anchor=True)(batch)
    cv = constant_velocity(batch, 25, 0.2)[:, None]
    torch.testing.assert_close(anchored.traj[..., :2], plain.traj[..., :2] + cv)
    torch.testing.assert_close(anchored.traj[..., 2:], plain.traj[..., 2:])


def test_config_round_trip() -> None:
    config = CSLSTMConfig(t_f=12, dt=0.5, cv_anchor=True)
    assert CSLSTMConfig.from_dict(config.to_dict()) == config
    assert config.cell_length_m == pytest.approx(4.572)
    with pytest.raises(ValueError, match="grid_cells_lon"):
        CSLSTMConfig(grid_cells_lon=4)


def test_lon_labels_for() -> None:
    lon = torch.tensor([LonManeuver.CONSTANT, LonManeuver.ACCELERATE, LonManeuver.DECELERATE])
    assert lon_labels_for(lon, 3).tolist() == [0, 1, 2]
    assert lon_labels_for(lon, 2).tolist() == [0, 0, 1]
    with pytest.raises(ValueError, match="4 classes"):
        lon_labels_for(lon, 4)


def test_loss_helpers_on_cslstm_output() -> None:
    batch = make_batch(6, 16, 5, 25, seed=4)
    batch["lon_maneuver"] = torch.tensor([0, 1, 2, 2, 0, 1])
    out = net()(batch)
    lat, lon = batch["lat_maneuver"], batch["lon_maneuver"]
    braking = (lon == LonManeuver.DECELERATE).long()
    gt = out.maneuver_mode(lat, lon)
    torch.testing.assert_close(gt, out.traj[torch.arange(6), lat * 2 + braking])
    ce = F.cross_entropy(out.lat_logits, lat) + F.cross_entropy(out.lon_logits, braking)
    torch.testing.assert_close(maneuver_ce(out, lat, lon), ce)
    nll = out.nll(batch["fut"])
    assert nll.shape == (6, 25) and torch.isfinite(nll).all()
    near = out.traj[:, 3, :, :2] + 0.1 * torch.randn(6, 25, 2)
    p_lat, p_lon = out.lat_logits.softmax(-1), out.lon_logits.softmax(-1)
    dens = torch.zeros(6, 25)
    for m in range(6):
        w = p_lat[:, m // 2] * p_lon[:, m % 2]
        dens += w[:, None] * torch.exp(-bivariate_nll(out.traj[:, m], near))
    torch.testing.assert_close(out.nll(near), -dens.log(), rtol=1e-4, atol=1e-4)
    best = out.lat_logits.argmax(-1) * 2 + out.lon_logits.argmax(-1)
    torch.testing.assert_close(out.most_probable(), out.mode(best))
    parts = forecast_loss(out, batch)
    assert torch.isfinite(parts["loss"]) and parts["ce"] > 0

    acc = ManeuverAccuracy()(out.lat_logits, lat, out.lon_logits, lon)
    expect = (out.lon_logits.argmax(-1) == braking).float().mean()
    torch.testing.assert_close(acc["lon_acc"], expect)
    labels = ManeuverAccuracy(n_lon=2)(lat, lat, braking, lon)
    assert labels["lat_acc"] == 1.0 and labels["lon_acc"] == 1.0


def test_generalised_helpers_unchanged_for_nine_modes() -> None:
    g = torch.Generator().manual_seed(5)
    b = 7
    out = Forecast(
        traj=torch.randn(b, 9, 4, 5, generator=g),
        lat_logits=torch.randn(b, 3, generator=g),
        lon_logits=torch.randn(b, 3, generator=g),
    )
    lat, lon = torch.randint(0, 3, (b,), generator=g), torch.randint(0, 3, (b,), generator=g)
    assert torch.equal(out.maneuver_mode(lat, lon), out.traj[torch.arange(b), lat * 3 + lon])
    best = out.lat_logits.argmax(-1) * 3 + out.lon_logits.argmax(-1)
    assert torch.equal(out.most_probable(), out.traj[torch.arange(b), best])
    ce = F.cross_entropy(out.lat_logits, lat) + F.cross_entropy(out.lon_logits, lon)
    torch.testing.assert_close(maneuver_ce(out, lat, lon), ce)
    acc = ManeuverAccuracy()(out.lat_logits, lat, out.lon_logits, lon)
    expect = (out.lon_logits.argmax(-1) == lon).float().mean()
    torch.testing.assert_close(acc["lon_acc"], expect)
    with pytest.raises(ValueError, match="lon_pred"):
        ManeuverAccuracy()(out.lat_logits, lat, torch.zeros(b, 4), lon)


@pytest.mark.slow  # it trains: 2 x 30 optimizer steps
def test_few_steps_reduce_the_loss() -> None:
    torch.manual_seed(0)
    model = CSLSTM(CSLSTMConfig(t_f=10))
    batch = make_batch(b=8, t_h=8, n=5, t_f=10, seed=3)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for nll in (False, True):
        losses = []
        for _ in range(30):
            loss = forecast_loss(model(batch), batch, nll=nll)["loss"]
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        assert all(math.isfinite(v) for v in losses)
        assert losses[-1] < losses[0] - 0.2 * abs(losses[0]), (nll, losses[0], losses[-1])
