"""Blocks: graphs, masked BatchNorm, GUF, GAT, temporal encoder, fusion, decoder."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from safecast.core.forecast import Forecast
from safecast.nn import (
    N_MODES,
    FeatureFusion,
    GATLayer,
    GraphUncertaintyFeature,
    ManeuverDecoder,
    MaskedBatchNorm,
    SpatialMerge,
    TemporalEncoder,
    UncertaintyGAT,
    dig_adjacency,
    dsg_adjacency,
)
from safecast.nn.decoder import repeated_input_lstm
from safecast.nn.gat import attention_bias
from safecast.nn.graphs import proximity_adjacency, target_neighbourhood_first
from safecast.nn.pointwise import elu

pytestmark = pytest.mark.usefixtures("one_thread")


def _nodes(b: int = 3, t: int = 4, n: int = 5, f: int = 7, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(b, t, n, f, generator=g)
    pos = torch.randn(b, t, n, 2, generator=g) * 15
    mask = torch.rand(b, t, n, generator=g) > 0.25
    mask[:, :, 0] = True
    return x * mask[..., None], pos, mask


def test_adjacency_radius_mask_no_self_loops() -> None:
    _, pos, mask = _nodes()
    adj = dig_adjacency(pos, mask, 25.0)
    dist = (pos[..., :, None, :] - pos[..., None, :, :]).norm(dim=-1)
    expected = (dist <= 25.0) & mask[..., :, None] & mask[..., None, :]
    expected &= ~torch.eye(pos.shape[2], dtype=torch.bool)
    assert torch.equal(adj, expected)
    assert torch.equal(adj, adj.transpose(-1, -2))
    assert not dsg_adjacency(pos, mask, 1e-3).any()
    looped = proximity_adjacency(pos, mask, 25.0, self_loops=True)
    assert torch.equal(looped, adj | (torch.eye(pos.shape[2], dtype=torch.bool) & mask[..., None]))


def test_looped_adjacency_edge_cases_and_its_bias() -> None:
    _, pos, mask = _nodes(b=4, t=5, n=9, seed=3)
    pos[0, 0, 1] = pos[0, 0, 2]  # two agents at one point
    pos[0, 0, 3] = pos[0, 0, 4] + torch.tensor([25.0, 0.0])  # exactly on the radius
    mask[0, 0, 1:5] = True
    mask[1, 2, :] = False  # a step without any valid agent
    for dtype in (torch.float32, torch.float64):
        p = pos.to(dtype)
        dist2 = (p[..., :, None, :] - p[..., None, :, :]).square().sum(-1)
        expected = (dist2 <= 625.0) & mask[..., :, None] & mask[..., None, :]
        looped = proximity_adjacency(p, mask, 25.0, self_loops=True)
        assert torch.equal(looped, expected)
        assert looped[0, 0, 1, 2] and looped[0, 0, 3, 4] and not looped[1, 2].any()
        bias = attention_bias(looped, dtype)
        assert bias.dtype == dtype
        assert torch.equal(bias == 0, expected)


def test_adjacency_rows_and_the_target_neighbourhood_first_order() -> None:
    _, pos, mask = _nodes(b=5, t=4, n=9, seed=5)
    mask[1, :, 0] = False  # a target never observed: no neighbourhood, the order unchanged
    mask[2, :, 1:] = False  # a target alone
    looped = proximity_adjacency(pos, mask, 25.0, self_loops=True)
    assert torch.equal(proximity_adjacency(pos, mask, 25.0, True, rows=3), looped[:, :, :3])
    unlooped = dig_adjacency(pos, mask, 25.0)
    assert torch.equal(proximity_adjacency(pos, mask, 25.0, rows=3), unlooped[:, :, :3])
    order, size = target_neighbourhood_first(pos, mask, 25.0)
    for b in range(5):
        ever = looped[b, :, 0].any(0)
        assert size[b] == ever.sum()
        expected = torch.cat((ever.nonzero().squeeze(1), (~ever).nonzero().squeeze(1)))
        assert torch.equal(order[b], expected)
        steps = looped[b, :, 0][:, order[b]]
        assert not steps[:, size[b] :].any()
    assert size[1] == 0 and torch.equal(order[1], torch.arange(9))
    assert size[2] == 1 and order[2, 0] == 0
    assert 1 < size[0] < 9 and order[0, 0] == 0


def test_attention_bias_softmax_is_the_softmax_over_the_neighbours() -> None:
    g = torch.Generator().manual_seed(1)
    scores = torch.randn(4, 6, 6, generator=g) * 5
    mask = torch.rand(4, 6, 6, generator=g) > 0.5
    mask[..., 0] = True
    mask[0, 0] = False
    mask[0, 0, 3] = True
    ref = torch.softmax(scores.masked_fill(~mask, float("-inf")), -1)
    alpha = torch.softmax(scores + attention_bias(mask), -1)
    torch.testing.assert_close(alpha, ref)
    assert (alpha[~mask] == 0).all()


def test_masked_batchnorm_ignores_padding() -> None:
    x, _, mask = _nodes()
    bn, ref = MaskedBatchNorm(7), torch.nn.BatchNorm1d(7)
    out = bn(x, mask)
    torch.testing.assert_close(out[mask], ref(x[mask]))
    torch.testing.assert_close(bn.running_var, ref.running_var)
    padded = torch.cat((x, torch.full((3, 4, 2, 7), 99.0)), 2)
    pad_mask = torch.cat((mask, torch.zeros(3, 4, 2, dtype=torch.bool)), 2)
    out_padded = MaskedBatchNorm(7)(padded, pad_mask)
    torch.testing.assert_close(out_padded[:, :, :5], out)
    assert (out_padded[:, :, 5:] == 0).all()
    bn.eval()
    torch.testing.assert_close(bn(x, mask)[mask], ref.eval()(x[mask]))


def test_guf_sigma_learnable_and_eval_deterministic() -> None:
    guf = GraphUncertaintyFeature(4, sigma_init=0.5)
    v = torch.randn(10, 4)
    noisy = guf(v)
    assert not torch.allclose(noisy, guf(v)), "training mode samples noise"
    noisy.square().sum().backward()
    assert guf.log_sigma.grad is not None and (guf.log_sigma.grad != 0).all()
    assert guf.mu.grad is not None
    guf.eval()
    with torch.no_grad():
        guf.mu.fill_(0.3)
    torch.testing.assert_close(guf(v), v + 0.3)
    torch.testing.assert_close(guf(v), guf(v))


def _reference_gat(layer: GATLayer, x: torch.Tensor, adj: torch.Tensor) -> torch.Tensor:
    """Textbook GAT: project, score, masked softmax, aggregate, average heads, ELU."""
    h = torch.einsum("btnf,khf->btknh", x, layer.weight)
    s = (h * layer.att_src[:, None]).sum(-1)
    d = (h * layer.att_dst[:, None]).sum(-1)
    gamma = F.leaky_relu(s[..., :, None] + d[..., None, :], 0.2)
    alpha = torch.softmax(gamma.masked_fill(~adj[:, :, None], float("-inf")), -1)
    alpha = alpha.nan_to_num(0.0)
    return F.elu(torch.einsum("btkij,btkjh->btih", alpha, h) / layer.weight.shape[0])


def test_gat_layer_matches_textbook_formulation() -> None:
    x, pos, mask = _nodes()
    adj = dig_adjacency(pos, mask) | torch.eye(5, dtype=torch.bool)
    layer = GATLayer(7, 16, heads=2)
    ref = _reference_gat(layer, x, adj)
    bias = attention_bias(adj)
    torch.testing.assert_close(layer(x, bias), ref)
    torch.testing.assert_close(layer(x, bias[:, :, :1], rows=1), ref[:, :, :1])


def test_uncertainty_gat_target_rows_isolated_nodes_and_padding() -> None:
    x, pos, mask = _nodes()
    gat = UncertaintyGAT(7, 8, hidden=16, dropout=0.0).eval()
    adj = dig_adjacency(pos, mask)
    full = gat(x, adj, mask)
    torch.testing.assert_close(gat(x, adj, mask, target_only=True), full[:, :, 0])
    assert (full[~mask] == 0).all()
    isolated = gat(x, torch.zeros_like(adj), mask)
    assert torch.isfinite(isolated).all() and (isolated[mask].abs().sum(-1) > 0).all()
    padded_x = torch.cat((x, torch.zeros(3, 4, 3, 7)), 2)
    padded_mask = torch.cat((mask, torch.zeros(3, 4, 3, dtype=torch.bool)), 2)
    padded_pos = torch.cat((pos, torch.zeros(3, 4, 3, 2)), 2)
    out = gat(padded_x, dig_adjacency(padded_pos, padded_mask), padded_mask)
    torch.testing.assert_close(out[:, :, :5], full)


def test_uncertainty_gat_permutation_equivariant() -> None:
    x, pos, mask = _nodes()
    gat = UncertaintyGAT(7, 8, hidden=16).eval()
    out = gat(x, dig_adjacency(pos, mask), mask)
    perm = torch.tensor([0, 3, 1, 4, 2])
    out_p = gat(x[:, :, perm], dig_adjacency(pos[:, :, perm], mask[:, :, perm]), mask[:, :, perm])
    torch.testing.assert_close(out_p, out[:, :, perm])


def test_uncertainty_gat_noise_switch() -> None:
    x, pos, mask = _nodes()
    adj = dig_adjacency(pos, mask)
    noisy = UncertaintyGAT(7, 8, hidden=16, dropout=0.0, sigma_init=1.0)
    assert not torch.allclose(noisy(x, adj, mask), noisy(x, adj, mask))
    plain = UncertaintyGAT(7, 8, hidden=16, dropout=0.0, noise=False)
    assert plain.guf is None
    torch.testing.assert_close(plain(x, adj, mask), plain(x, adj, mask))


def test_temporal_encoder_and_fusion_shapes() -> None:
    x = torch.randn(3, 6, 13)
    valid = torch.ones(3, 6, dtype=torch.bool)
    valid[0, :3] = False
    f_t = TemporalEncoder(13, hidden=64)(x, valid)
    assert f_t.shape == (3, 6, 64)
    f_is = SpatialMerge(2, 64)([torch.randn(3, 6, 64), torch.randn(3, 6, 64)])
    assert f_is.shape == (3, 6, 64)
    for attention in (True, False):
        for separate in (True, False):
            fusion = FeatureFusion(64, 4, attention, separate)
            assert fusion(f_is, valid, f_t if separate else None).shape == (3, 64)


def test_fusion_ignores_unobserved_key_steps() -> None:
    fusion = FeatureFusion(64, 4).eval()
    q, kv = torch.randn(2, 5, 64), torch.randn(2, 5, 64)
    valid = torch.tensor([[False, False, True, True, True]] * 2)
    out = fusion(kv, valid, q)
    kv2 = kv.clone()
    kv2[:, :2] = 100.0
    q2 = q.clone()
    q2[:, :2] = -100.0
    torch.testing.assert_close(fusion(kv2, valid, q2), out)


def test_decoder_layout_and_constraints() -> None:
    dec = ManeuverDecoder(64, t_f=7)
    out = dec(torch.randn(4, 64))
    assert out.traj.shape == (4, N_MODES, 7, 5)
    assert out.lat_logits.shape == (4, 3) and out.lon_logits.shape == (4, 3)
    assert (out.traj[..., 2:4] > 0).all() and (out.traj[..., 4].abs() < 1).all()
    single = ManeuverDecoder(64, t_f=7, multimodal=False)(torch.randn(4, 64))
    assert single.traj.shape == (4, 1, 7, 5) and single.lat_logits is None


def test_repeated_input_lstm_is_the_lstm_on_the_repeated_input() -> None:
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(12, 16, batch_first=True)
    x = torch.randn(5, 12, requires_grad=True)
    want = lstm(x[:, None].expand(-1, 7, -1))[0]
    got = repeated_input_lstm(lstm, x, 7)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
    grads = torch.autograd.grad(want.sum(), (x, *lstm.parameters()))
    for g_got, g_want in zip(
        torch.autograd.grad(got.sum(), (x, *lstm.parameters())), grads, strict=True
    ):
        torch.testing.assert_close(g_got, g_want, rtol=1e-4, atol=1e-5)


def test_elu_is_aten_elu_forward_and_backward() -> None:
    x = torch.cat((torch.linspace(-30, 30, 4001), torch.tensor([0.0, -1e-8, 1e-8, -1e-3])))
    x = x.requires_grad_()
    ref = x.detach().clone().requires_grad_()
    grad = torch.linspace(-1, 1, x.numel())
    elu(x).backward(grad)
    F.elu(ref).backward(grad)
    torch.testing.assert_close(elu(x), F.elu(ref), rtol=0, atol=1.5e-7)
    torch.testing.assert_close(x.grad, ref.grad, rtol=0, atol=3e-7)
    special = torch.tensor([torch.inf, -torch.inf, torch.nan])
    torch.testing.assert_close(elu(special), F.elu(special), equal_nan=True)


def test_decoder_modes_follow_their_maneuver_condition() -> None:
    dec = ManeuverDecoder(16, t_f=3)
    f = torch.randn(2, 16)
    traj = dec(f).traj
    assert not torch.allclose(traj[:, 0], traj[:, 1]), "modes are conditioned differently"
    lat_oh, lon_oh = dec.modes[:, :3], dec.modes[:, 3:]
    assert torch.equal(lat_oh.argmax(1) * 3 + lon_oh.argmax(1), torch.arange(9))


def test_most_probable_mode() -> None:
    traj = torch.arange(2 * 9, dtype=torch.float32).view(2, 9, 1, 1).expand(2, 9, 4, 5)
    out = Forecast(
        traj=traj,
        lat_logits=torch.tensor([[0.0, 5.0, 0.0], [9.0, 0.0, 0.0]]),
        lon_logits=torch.tensor([[0.0, 0.0, 3.0], [0.0, 2.0, 0.0]]),
    )
    best = out.most_probable()
    assert best.shape == (2, 4, 5)
    assert best[0, 0, 0].item() == 1 * 3 + 2 and best[1, 0, 0].item() == 9 + 0 * 3 + 1
    assert torch.equal(Forecast(traj[:, :1]).most_probable(), traj[:, 0])


def test_mixture_mean_weighs_every_mode_by_its_probability() -> None:
    torch.manual_seed(0)
    out = Forecast(torch.randn(2, 9, 4, 5), torch.randn(2, 3), torch.randn(2, 3))
    weights = out.mode_log_probs().exp()
    expected = torch.einsum("bm,bmtc->btc", weights, out.traj[..., :2])
    torch.testing.assert_close(out.mixture_mean(), expected)
    torch.testing.assert_close(out.point("mixture_mean"), expected)
    torch.testing.assert_close(out.point("mode"), out.most_probable()[..., :2])
    one = Forecast(out.traj[:, :1])
    torch.testing.assert_close(one.mixture_mean(), one.traj[:, 0, :, :2])
