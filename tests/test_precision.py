"""bf16 autocast (the GPU configs' ``trainer.precision: bf16-mixed``) keeps the forecast and the
loss close to fp32 on fixed batches — checked on the CPU, where autocast runs the same ops."""

from __future__ import annotations

import pytest
import torch

from safecast.models.safecast import SafeCast, SafeCastConfig
from safecast.training.losses import forecast_loss
from tests.test_model import make_batch


@pytest.mark.parametrize("variant", ["full", "small"])
def test_bf16_autocast_forecast_and_loss_are_close_to_fp32(variant: str, one_thread) -> None:
    torch.manual_seed(0)
    net = SafeCast(SafeCastConfig(variant=variant)).eval()
    batch = make_batch(b=8, n=6)
    with torch.no_grad():
        ref = net(batch)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            low = net(batch)
    error = (low.traj[..., :2].float() - ref.traj[..., :2]).abs()
    assert error.max() < 0.5 and error.mean() < 0.05  # metres, over positions of ~100 m
    ref_loss, low_loss = (float(forecast_loss(f, batch)["loss"]) for f in (ref, low))
    assert low_loss == pytest.approx(ref_loss, rel=0.02)
    assert torch.equal(low.lat_logits.float().argmax(-1), ref.lat_logits.argmax(-1))
