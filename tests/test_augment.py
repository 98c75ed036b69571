"""Mirroring augmentation: an involution that flips the lateral axis and the lane-change labels
and leaves the RSS safety features unchanged."""

from __future__ import annotations

import torch

from safecast.core.augment import mirror
from safecast.core.contract import LatManeuver
from safecast.safety import RSSParams
from safecast.safety.rss import rss_node_features
from tests.batch_factory import make_batch


def test_mirror_flips_lateral_axis_and_labels_of_chosen_samples() -> None:
    batch = make_batch(b=4)
    batch["lat_maneuver"] = torch.tensor([0, 1, 2, 1])
    flip = torch.tensor([True, True, False, True])
    out = mirror(batch, flip)
    torch.testing.assert_close(
        out["hist"][flip][..., [0, 2, 4]], -batch["hist"][flip][..., [0, 2, 4]]
    )
    torch.testing.assert_close(
        out["hist"][flip][..., [1, 3, 5]], batch["hist"][flip][..., [1, 3, 5]]
    )
    torch.testing.assert_close(out["hist"][~flip], batch["hist"][~flip])
    torch.testing.assert_close(out["fut"][flip][..., 0], -batch["fut"][flip][..., 0])
    assert out["lat_maneuver"].tolist() == [0, int(LatManeuver.RIGHT), 2, int(LatManeuver.RIGHT)]
    twice = mirror(out, flip)
    for key in ("hist", "fut", "lat_maneuver"):
        assert torch.equal(twice[key], batch[key])


def test_mirror_keeps_the_rss_features() -> None:
    batch = make_batch(b=3, n=7)
    params = RSSParams()
    flipped = mirror(batch, torch.ones(3, dtype=torch.bool))
    mask = batch["hist_mask"]
    torch.testing.assert_close(
        rss_node_features(flipped["hist"], mask, batch["lane"], params),
        rss_node_features(batch["hist"], mask, batch["lane"], params),
    )
    no_lanes = torch.full_like(batch["lane"], -1)
    torch.testing.assert_close(
        rss_node_features(flipped["hist"], mask, no_lanes, params),
        rss_node_features(batch["hist"], mask, no_lanes, params),
    )


def test_mirrored_forecast_scores_the_mirrored_future_alike_and_is_an_involution() -> None:
    """Mirroring a forecast and the future together keeps the mixture NLL: μx and ρ flip sign
    with the left/right modes and logits swapped consistently."""
    from safecast.core.forecast import Forecast

    g = torch.Generator().manual_seed(0)
    traj = torch.randn(3, 9, 4, 5, generator=g)
    traj[..., 2:4] = traj[..., 2:4].abs() + 0.5
    traj[..., 4] = traj[..., 4].tanh() * 0.9
    out = Forecast(traj, torch.randn(3, 3, generator=g), torch.randn(3, 3, generator=g))
    target = torch.randn(3, 4, 2, generator=g)
    flipped = target * torch.tensor([-1.0, 1.0])
    torch.testing.assert_close(out.mirrored().nll(flipped), out.nll(target))
    twice = out.mirrored().mirrored()
    assert torch.equal(twice.traj, out.traj) and torch.equal(twice.lat_logits, out.lat_logits)
    left, right = int(LatManeuver.LEFT), int(LatManeuver.RIGHT)
    assert torch.equal(out.mirrored().lat_logits[:, left], out.lat_logits[:, right])
    same = Forecast.average([out, out, out])
    torch.testing.assert_close(same.mixture_mean(), out.mixture_mean())
    torch.testing.assert_close(same.mode_log_probs(), out.mode_log_probs())


def test_test_time_mirror_forecast_is_mirror_equivariant() -> None:
    """``model.evaluation.test_time_mirror``: the forecast of the mirrored scene is the mirror
    image of the scene's forecast (a single pass of an untrained network is not)."""
    from safecast.evaluation.protocol import Evaluation
    from tests.module_factory import safecast_module

    batch = make_batch(b=5)
    flip = torch.ones(5, dtype=torch.bool)
    for tta in (True, False):
        torch.manual_seed(0)
        module = safecast_module(evaluation=Evaluation(test_time_mirror=tta)).eval()
        with torch.no_grad():
            out, mirrored = module(batch), module(mirror(batch, flip)).mirrored()
        close = torch.allclose(mirrored.traj, out.traj, atol=1e-5)
        close &= torch.allclose(mirrored.lat_logits, out.lat_logits, atol=1e-5)
        assert close == tta
