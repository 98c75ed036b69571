"""bf16 autocast (the GPU configs' ``trainer.precision: bf16-mixed``) keeps the forecast and the
loss close to fp32 on fixed batches — checked on the CPU, where autocast runs the same ops."""

from __future__ import annotations

import pytest
import torch
from lightning.pytorch import Trainer

from safecast.models.safecast import SafeCast, SafeCastConfig
from safecast.training.losses import forecast_loss
from tests.batch_factory import make_batch
from tests.module_factory import safecast_module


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


@pytest.mark.parametrize(("precision", "fused"), [("32-true", True), ("bf16-mixed", False)])
def test_adam_is_fused_unless_mixed_precision_clips_it(precision: str, fused: bool) -> None:
    """Lightning refuses to clip the gradients of a fused optimizer under mixed precision (the
    GPU check's bf16 fit with the configs' clipping at 1.0), so there the optimizer, whose
    ``fused`` the configs leave unset, is not fused."""
    module = safecast_module()
    module.trainer = Trainer(
        accelerator="cpu", precision=precision, logger=False, enable_progress_bar=False,
        enable_checkpointing=False, enable_model_summary=False,
    )  # fmt: skip
    optimizer = module.configure_optimizers()["optimizer"]
    assert bool(optimizer.defaults["fused"]) is fused
