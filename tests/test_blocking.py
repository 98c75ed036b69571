"""Cache blocking: the sliced evaluation of the pairwise blocks is the same function."""

from __future__ import annotations

import pytest
import torch

from safecast.core import blocking
from safecast.core.blocking import in_batch_blocks, samples_per_block
from safecast.models import safecast as model_module
from safecast.models.safecast import SafeCast, SafeCastConfig
from safecast.nn import UncertaintyGAT, dig_adjacency
from safecast.nn.graphs import target_neighbourhood_first
from safecast.safety.params import RSSParams
from safecast.safety.rss import rss_node_features

pytestmark = pytest.mark.usefixtures("one_thread")


def _scene(b: int = 6, t: int = 4, n: int = 7, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    hist = torch.randn(b, t, n, 6, generator=g) * torch.tensor([3.0, 20.0, 1.0, 5.0, 1.0, 1.0])
    mask = torch.rand(b, t, n, generator=g) > 0.2
    mask[:, -1, 0] = True
    mask[0, :, 3:] = False
    lane = torch.randint(-1, 3, (b, t, n), generator=g)
    agent_type = torch.randint(1, 4, (b, n), generator=g)
    return {
        "hist": hist * mask[..., None],
        "hist_mask": mask,
        "lane": lane,
        "agent_type": agent_type,
    }


def _forecast_and_grads(model: SafeCast, batch: dict) -> tuple[torch.Tensor, ...]:
    """The model's forecast means and the gradients of their squared sum, per parameter."""
    model.zero_grad()
    out = model(batch).traj
    out.square().sum().backward()
    return out.detach(), *(p.grad.clone() for p in model.parameters() if p.grad is not None)


def test_blocks_are_the_batch_in_order() -> None:
    calls = []

    def double(x: torch.Tensor) -> torch.Tensor:
        calls.append(x.shape[0])
        return 2 * x

    x = torch.arange(10.0)[:, None]
    assert samples_per_block(pairs_per_sample=100, budget=300) == 3
    assert samples_per_block(pairs_per_sample=1000, budget=300) == 1
    torch.testing.assert_close(in_batch_blocks(double, x, pairs_per_sample=100, budget=300), 2 * x)
    assert calls == [3, 3, 3, 1]
    calls.clear()
    in_batch_blocks(double, x, pairs_per_sample=1, budget=300)
    assert calls == [10]


def test_rss_features_and_gat_streams_do_not_depend_on_the_blocks(monkeypatch) -> None:
    """RSS features, and the model's GAT streams with their gradients, sliced one sample each
    (float64: a slice's first-layer rows depend on its samples, and float32 matrix products of
    other shapes may round differently)."""
    s = _scene()
    s["hist"] = s["hist"].double()
    params = RSSParams.highway()
    whole = rss_node_features(s["hist"], s["hist_mask"], s["lane"], params)
    torch.manual_seed(0)
    model = SafeCast(SafeCastConfig(t_f=5, dropout=0.0, guf_noise=False)).double()

    reference = _forecast_and_grads(model, s)
    monkeypatch.setattr(blocking, "PAIR_BLOCK", 1)
    torch.testing.assert_close(
        rss_node_features(s["hist"], s["hist_mask"], s["lane"], params), whole
    )
    for blocked, expected in zip(_forecast_and_grads(model, s), reference, strict=True):
        torch.testing.assert_close(blocked, expected)


def test_target_rows_equal_the_dense_layers_in_training(monkeypatch) -> None:
    """The first layer runs on the target's neighbourhood only; gradients are the dense ones."""
    s = _scene(seed=2)
    x = torch.randn(6, 4, 7, 5, generator=torch.Generator().manual_seed(3), requires_grad=True)
    adj = dig_adjacency(s["hist"][..., :2], s["hist_mask"])
    gat = UncertaintyGAT(5, 8, hidden=16, dropout=0.0, noise=False).train()
    target = gat(x, adj, s["hist_mask"], target_only=True)
    (target_grad,) = torch.autograd.grad(target.sum(), x)
    dense = gat(x, adj, s["hist_mask"])[:, :, 0]
    (dense_grad,) = torch.autograd.grad(dense.sum(), x)
    torch.testing.assert_close(target, dense)
    torch.testing.assert_close(target_grad, dense_grad)


def test_model_forecast_does_not_depend_on_the_blocks(monkeypatch) -> None:
    torch.manual_seed(0)
    model = SafeCast(SafeCastConfig(t_f=5)).eval()
    batch = _scene(b=5, t=8, n=9, seed=4)
    with torch.no_grad():
        whole = model(batch).traj
        monkeypatch.setattr(blocking, "PAIR_BLOCK", 8 * 9 * 9 * 2)
        torch.testing.assert_close(model(batch).traj, whole)


def test_target_neighbourhood_first_slices_are_the_same_function(monkeypatch) -> None:
    """Reordered agents and samples, with first-layer rows cut to each slice's largest target
    neighbourhood: forecasts and gradients (float64) equal those of the graphs in data order."""
    s = _scene(b=8, t=4, n=9, seed=5)
    s["hist"] = s["hist"].double()
    s["hist"][..., 1] *= 3.0  # spread the scene out: neighbourhoods of different sizes
    s["hist_mask"][[0, 4], :, 0] = False  # targets never observed: a slice without neighbours
    s["hist"] *= s["hist_mask"][..., None]
    torch.manual_seed(0)
    model = SafeCast(SafeCastConfig(t_f=5, dropout=0.0, guf_noise=False)).double()

    monkeypatch.setattr(blocking, "PAIR_BLOCK", 2 * 4 * 9 * 9 * 2)
    reorders = []
    reorder = model_module._reorder
    monkeypatch.setattr(model_module, "_reorder", lambda *a: reorders.append(1) or reorder(*a))
    sizes = target_neighbourhood_first(s["hist"][..., :2], s["hist_mask"], 25.0)[1]
    assert int(sizes.min()) == 0 and int(sizes.max()) > 4
    reordered = _forecast_and_grads(model, s)
    assert reorders
    monkeypatch.setattr(
        model_module,
        "target_neighbourhood_first",
        lambda pos, mask, radius: (torch.arange(9).expand(8, 9), torch.full((8,), 9)),
    )
    reorders.clear()
    for got, expected in zip(reordered, _forecast_and_grads(model, s), strict=True):
        torch.testing.assert_close(got, expected)
    assert not reorders
