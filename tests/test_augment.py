"""Mirroring augmentation: an involution that flips the lateral axis and the lane-change labels
and leaves the RSS safety features unchanged."""

from __future__ import annotations

import torch

from safecast.augment import mirror, random_mirror
from safecast.data.contract import LatManeuver
from safecast.safety import RSSParams
from safecast.safety.rss import rss_node_features
from tests.test_model import make_batch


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


def test_random_mirror_probability_bounds() -> None:
    batch = make_batch(b=6)
    assert random_mirror(batch, 0.0) is batch
    torch.testing.assert_close(random_mirror(batch, 1.0)["fut"][..., 0], -batch["fut"][..., 0])
