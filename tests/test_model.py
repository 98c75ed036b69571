"""SafeCast assembly, invariances, ablations, parameter counts, losses and an overfit check."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch
from torch.distributions import MultivariateNormal

from safecast.core.forecast import Forecast
from safecast.models.ablations import ABLATIONS
from safecast.models.safecast import SafeCast, SafeCastConfig, parameter_table
from safecast.safety import RSSParams
from safecast.training.losses import (
    bivariate_nll,
    forecast_loss,
    maneuver_ce,
    masked_mse,
    masked_nll,
)
from tests.batch_factory import make_batch
from tests.tiny_config import REPO

PAPER_PARAMS = {
    variant: 1000 * k
    for variant, k in json.loads((REPO / "docs/results/paper_parameters.json").read_text())[
        "parameters_k"
    ].items()
}


pytestmark = pytest.mark.usefixtures("one_thread")


def pad_agents(batch: dict[str, torch.Tensor], extra: int) -> dict[str, torch.Tensor]:
    b, t, _ = batch["hist_mask"].shape
    out = dict(batch)
    out["hist"] = torch.cat((batch["hist"], torch.zeros(b, t, extra, 6)), 2)
    out["hist_mask"] = torch.cat(
        (batch["hist_mask"], torch.zeros(b, t, extra, dtype=torch.bool)), 2
    )
    out["lane"] = torch.cat((batch["lane"], torch.full((b, t, extra), -1)), 2)
    out["agent_type"] = torch.cat((batch["agent_type"], torch.zeros(b, extra, dtype=torch.long)), 1)
    return out


def model(seed: int = 0, **kw) -> SafeCast:
    torch.manual_seed(seed)
    return SafeCast(SafeCastConfig(**kw))


def assert_same_output(a: Forecast, b: Forecast) -> None:
    a, b = a.tensors(), b.tensors()
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("variant", ["full", "small"])
@pytest.mark.parametrize(("b", "n", "t_h", "t_f"), [(1, 1, 16, 25), (3, 7, 16, 25), (2, 4, 6, 6)])
def test_output_shapes_and_constraints(variant: str, b: int, n: int, t_h: int, t_f: int) -> None:
    net = model(variant=variant, t_f=t_f)
    for train in (True, False):
        net.train(train)
        out = net(make_batch(b, t_h, n, t_f))
        assert out.traj.shape == (b, 9, t_f, 5)
        assert out.lat_logits.shape == (b, 3) and out.lon_logits.shape == (b, 3)
        assert torch.isfinite(out.traj).all()
        assert (out.traj[..., 2:4] > 0).all() and (out.traj[..., 4].abs() < 1).all()
        assert out.most_probable().shape == (b, t_f, 5)


def test_ground_truth_never_read() -> None:
    net = model().eval()
    batch = make_batch()
    out = net(batch)
    stripped = {k: batch[k] for k in ("hist", "hist_mask", "lane", "agent_type")}
    assert_same_output(net(stripped), out)


@pytest.mark.parametrize(
    ("variant", "ablation", "train"),
    [
        ("full", "G", False),
        ("small", "G", False),
        ("full", "F", True),
        ("small", "F", True),
    ],
)
def test_padding_invariance(variant: str, ablation: str, train: bool) -> None:
    net = model(variant=variant, ablation=ablation, dropout=0.0).train(train)
    batch = make_batch(n=5)
    assert_same_output(net(pad_agents(batch, 4)), net(batch))


@pytest.mark.parametrize("variant", ["full", "small"])
def test_masked_values_change_nothing(variant: str) -> None:
    net = model(variant=variant).eval()
    batch = make_batch()
    out = net(batch)
    changed = dict(batch)
    hidden = ~batch["hist_mask"]
    changed["hist"] = batch["hist"].masked_fill(hidden[..., None], 123.0)
    changed["lane"] = batch["lane"].masked_fill(hidden, 2)
    assert_same_output(net(changed), out)


@pytest.mark.parametrize("variant", ["full", "small"])
def test_neighbour_permutation_invariance(variant: str) -> None:
    net = model(variant=variant).eval()
    batch = make_batch(n=6)
    perm = torch.tensor([0, 4, 2, 5, 1, 3])
    permuted = dict(batch)
    for key in ("hist", "hist_mask", "lane"):
        permuted[key] = batch[key][:, :, perm]
    permuted["agent_type"] = batch["agent_type"][:, perm]
    assert_same_output(net(permuted), net(batch))


def test_every_parameter_gets_a_gradient() -> None:
    net = model(variant="full")
    batch = make_batch(b=6, n=6)
    loss = forecast_loss(net(batch), batch)["loss"]
    loss.backward()
    missing = [n for n, p in net.named_parameters() if p.grad is None or not p.grad.abs().sum()]
    assert not missing


def test_config_ablation_letters_and_round_trip() -> None:
    cfg = SafeCastConfig(ablation="C")
    assert not cfg.use_safety_temporal and cfg.use_intention
    assert SafeCastConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError):
        SafeCastConfig(ablation="Z")
    with pytest.raises(ValueError):
        SafeCastConfig(variant="small", ablation="A")
    with pytest.raises(ValueError, match="ablation D switches multimodal off"):
        SafeCastConfig(ablation="D", multimodal=True)  # typed beside it: not silently dropped
    assert SafeCastConfig(ablation="D").multimodal is False
    assert SafeCastConfig(multimodal=False).multimodal is False  # a switch set directly


def _count(net: SafeCast) -> int:
    return parameter_table(net)[-1][1]


@pytest.mark.parametrize("letter", [k for k in ABLATIONS if k != "G"])
def test_each_ablation_changes_the_model(letter: str) -> None:
    full, ablated = model(), model(ablation=letter)
    batch = make_batch()
    outs = []
    for net in (full, ablated):  # training mode: F's GUF noise acts only there
        torch.manual_seed(1)
        outs.append(net.train()(batch).traj)
    assert _count(full) != _count(ablated)  # every ablation removes or swaps a block
    assert outs[0].shape != outs[1].shape or not torch.allclose(*outs)


@pytest.mark.parametrize("letter", ["D", "E", "F"])
def test_small_ablations(letter: str) -> None:
    small = model(variant="small", ablation=letter)
    assert _count(small) != _count(model(variant="small"))
    out = small(make_batch())
    assert out.traj.shape[1] == (1 if letter == "D" else 9)


def test_single_mode_under_d() -> None:
    net = model(ablation="D")
    out = net(make_batch())
    assert out.traj.shape == (4, 1, 25, 5) and out.lat_logits is None
    torch.testing.assert_close(out.most_probable(), out.traj[:, 0])


@pytest.mark.parametrize("variant", ["full", "small"])
def test_parameter_count_near_paper(variant: str) -> None:
    table = parameter_table(model(variant=variant))
    assert table[-1][0] == "total"
    assert sum(n for _, n in table[:-1]) == table[-1][1]
    assert abs(table[-1][1] / PAPER_PARAMS[variant] - 1) < 0.10


def test_bivariate_nll_matches_torch_distribution() -> None:
    g = torch.Generator().manual_seed(0)
    mu = torch.randn(50, 2, generator=g) * 3
    sigma = torch.rand(50, 2, generator=g) * 2 + 0.1
    rho = torch.rand(50, generator=g) * 1.9 - 0.95
    y = torch.randn(50, 2, generator=g) * 3
    cov = torch.stack(
        (
            torch.stack((sigma[:, 0] ** 2, rho * sigma[:, 0] * sigma[:, 1]), -1),
            torch.stack((rho * sigma[:, 0] * sigma[:, 1], sigma[:, 1] ** 2), -1),
        ),
        -2,
    )
    ref = -MultivariateNormal(mu.double(), cov.double()).log_prob(y.double())
    pred = torch.cat((mu, sigma, rho[:, None]), -1)
    torch.testing.assert_close(bivariate_nll(pred, y).double(), ref, rtol=1e-5, atol=1e-5)


def test_losses_ignore_masked_steps_exactly() -> None:
    pred = torch.randn(3, 5, 5)
    pred[..., 2:4] = pred[..., 2:4].exp()
    pred[..., 4] = pred[..., 4].tanh() * 0.9
    target = torch.randn(3, 5, 2)
    mask = torch.rand(3, 5) > 0.4
    mask[0, 0] = True
    poisoned = pred.clone()
    poisoned[~mask] = float("nan")
    for loss in (masked_mse, masked_nll):
        value = loss(poisoned, target, mask)
        assert torch.isfinite(value)
        torch.testing.assert_close(
            value,
            loss(
                pred[mask][None],
                target[mask][None],
                torch.ones(1, int(mask.sum()), dtype=torch.bool),
            ),
        )
    sq = (pred[..., :2] - target).square().sum(-1)
    torch.testing.assert_close(masked_mse(pred, target, mask), sq[mask].mean())
    assert masked_nll(pred, target, torch.zeros_like(mask)) == 0


def test_mixture_nll_and_ground_truth_mode() -> None:
    net = model().eval()
    batch = make_batch()
    out = net(batch)
    target = out.traj[:, 4, :, :2] + 0.5 * torch.randn(4, 25, 2)
    nll = out.nll(target)
    assert nll.shape == (4, 25)
    p_lat, p_lon = out.lat_logits.softmax(-1), out.lon_logits.softmax(-1)
    dens = torch.zeros(4, 25)
    for m in range(9):
        w = p_lat[:, m // 3] * p_lon[:, m % 3]
        dens += w[:, None] * torch.exp(-bivariate_nll(out.traj[:, m], target))
    torch.testing.assert_close(nll, -dens.log(), rtol=1e-4, atol=1e-4)
    gt = out.maneuver_mode(batch["lat_maneuver"], batch["lon_maneuver"])
    m = batch["lat_maneuver"] * 3 + batch["lon_maneuver"]
    torch.testing.assert_close(gt, out.traj[torch.arange(4), m])
    assert maneuver_ce(out, batch["lat_maneuver"], batch["lon_maneuver"]) > 0
    single = model(ablation="D").eval()(batch)
    torch.testing.assert_close(
        single.nll(batch["fut"]), bivariate_nll(single.traj[:, 0], batch["fut"])
    )


@pytest.mark.slow  # it trains: 100 optimizer steps
def test_overfit_tiny_batch() -> None:
    torch.manual_seed(0)
    net = SafeCast(SafeCastConfig(t_f=10, dropout=0.0))
    batch = make_batch(b=8, t_h=8, n=4, t_f=10, seed=3)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    first = None
    for _ in range(100):
        opt.zero_grad()
        loss = forecast_loss(net(batch), batch, nll=False)["traj"]
        first = loss.item() if first is None else first
        loss.backward()
        opt.step()
    assert loss.item() < 0.1 * first, (first, loss.item())


def test_config_is_a_dataclass_with_paper_defaults() -> None:
    cfg = SafeCastConfig()
    assert dataclasses.is_dataclass(cfg)
    assert (cfg.hidden, cfg.gat_heads, cfg.attn_heads, cfg.d_close) == (64, 2, 4, 25.0)
    assert SafeCast(cfg).rss.params == RSSParams.highway()  # until a module puts its run's there


@pytest.mark.parametrize("variant", ["full", "small"])
def test_no_rss_switch_changes_the_output_not_the_blocks(variant: str) -> None:
    """SafeCast(−RSS): same blocks and parameter counts, RSS features zeroed, other output."""
    full = model(variant=variant)
    no_rss = model(variant=variant, use_rss=False)
    assert parameter_table(no_rss) == parameter_table(full)
    batch = make_batch()
    out_full, out_no_rss = full.eval()(batch), no_rss.eval()(batch)
    assert not torch.allclose(out_full.traj, out_no_rss.traj)
    zero_limits = model(variant=variant, use_rss=False)
    zero_limits.rss.set(RSSParams(a_max=9.0, b_max=9.5))
    torch.testing.assert_close(zero_limits.eval()(batch).traj, out_no_rss.traj)


def test_mean_velocity_anchor() -> None:
    from safecast.models.baselines import constant_velocity, mean_velocity

    batch = make_batch()
    last, mean = model(), model(anchor_velocity="mean")
    torch.testing.assert_close(last._anchor(batch), constant_velocity(batch, 25, 0.2).float())
    torch.testing.assert_close(mean._anchor(batch), mean_velocity(batch, 25, 0.2).float())
    with pytest.raises(ValueError, match="anchor_velocity"):
        SafeCastConfig(anchor_velocity="median")


def test_per_type_anchor_smooths_only_the_chosen_types() -> None:
    from safecast.models.baselines import constant_velocity, mean_velocity

    batch = make_batch(b=4)
    batch["agent_type"][:, 0] = torch.tensor([1, 3, 4, 3])
    per_type = model(anchor_velocity="per_type")
    last, mean = constant_velocity(batch, 25, 0.2).float(), mean_velocity(batch, 25, 0.2).float()
    pedestrian = batch["agent_type"][:, 0] == 3
    anchor = per_type._anchor(batch)
    torch.testing.assert_close(anchor[pedestrian], mean[pedestrian])
    torch.testing.assert_close(anchor[~pedestrian], last[~pedestrian])
    bikes_too = model(anchor_velocity="per_type", anchor_mean_types=(3, 4))._anchor(batch)
    torch.testing.assert_close(bikes_too[2], mean[2])
    with pytest.raises(ValueError, match="anchor_mean_types"):
        SafeCastConfig(anchor_velocity="per_type", anchor_mean_types=(0,))


@pytest.mark.parametrize("network", ["safecast", "small", "cslstm"])
def test_decoding_the_ground_truth_maneuvers_only_gives_their_mode_of_the_full_pass(network):
    """Training decodes the ground-truth mode only (``maneuvers=``): the same trajectory as that
    mode of the 9-mode (CS-LSTM: 6-mode) pass, and the same maneuver logits."""
    from safecast.models.cslstm import CSLSTM, CSLSTMConfig

    torch.manual_seed(0)
    if network == "cslstm":
        net = CSLSTM(CSLSTMConfig(t_f=5))
    else:
        net = SafeCast(SafeCastConfig(t_f=5, variant="full" if network == "safecast" else network))
    net.eval()
    batch = make_batch(b=6, t_h=8, n=4, t_f=5)
    lat = torch.tensor([0, 1, 2, 0, 1, 2])
    lon = torch.tensor([0, 0, 1, 2, 2, 1])
    full = net(batch)
    one = net(batch, (lat, lon))
    assert one.traj.shape == (6, 1, 5, 5)
    torch.testing.assert_close(one.traj[:, 0], full.maneuver_mode(lat, lon))
    torch.testing.assert_close(one.maneuver_mode(lat, lon), full.maneuver_mode(lat, lon))
    torch.testing.assert_close(one.lat_logits, full.lat_logits)
