"""ONNX export: onnxruntime equals PyTorch on real batches of several sizes (dynamic axes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch

from safecast.cli import main
from safecast.data.contract import collate
from safecast.lit import SafeCastModule
from safecast.safety import RSSParams
from tests.tiny_config import APOLLO


@pytest.mark.skipif(not APOLLO.is_dir(), reason=f"shared ApolloScape files not found at {APOLLO}")
def test_onnx_equals_pytorch_on_real_batches(tmp_path: Path) -> None:
    from safecast.data.apolloscape import ApolloScapeDataModule

    torch.manual_seed(0)
    module = SafeCastModule()
    module.net.set_rss(RSSParams(a_max=3.3, b_max=5.1, b_min=2.9))  # baked in as constants
    module.eval()
    ckpt = tmp_path / "model.ckpt"
    checkpoint = {
        "state_dict": module.state_dict(),
        "hyper_parameters": dict(module.hparams),
        "pytorch-lightning_version": "2.6.0",
    }
    torch.save(checkpoint, ckpt)
    main(["export", "--ckpt_path", str(ckpt), "--out", str(tmp_path / "model.onnx")])
    session = ort.InferenceSession(str(tmp_path / "model.onnx"))
    dm = ApolloScapeDataModule(paths=[str(APOLLO)], cache_dir=str(tmp_path / "cache"))
    dm.setup("test")
    data = dm.datasets["test"]
    sizes = set()
    for start, size in ((0, 1), (5, 7), (100, 64)):
        batch = collate([data[i] for i in range(start, start + size)])
        sizes.add(tuple(batch["hist"].shape[:3:2]))
        feed = {k: batch[k].numpy() for k in ("hist", "hist_mask", "lane", "agent_type")}
        feed["hist"] = feed["hist"].astype(np.float32)
        got = dict(zip(("traj", "lat_logits", "lon_logits"), session.run(None, feed), strict=True))
        with torch.no_grad():
            ref = module.net(batch).tensors()
        for name, value in got.items():
            np.testing.assert_allclose(value, ref[name].numpy(), rtol=1e-5, atol=1e-5)
    assert len(sizes) == 3  # different batch and agent counts through one graph


def test_export_rejects_unknown_format(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit):
        main(["export", "--ckpt_path", str(tmp_path / "x.ckpt"), "--format", "tflite"])
    assert "only 'onnx'" in capsys.readouterr().out
