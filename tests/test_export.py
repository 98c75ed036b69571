"""ONNX export: onnxruntime equals PyTorch on real batches of several sizes (dynamic axes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch

from safecast.cli import main
from safecast.core.contract import collate
from safecast.evaluation.protocol import Evaluation
from safecast.safety import RSSParams
from safecast.training.module import SafeCastModule
from tests.module_factory import cslstm_module, safecast_module
from tests.tiny_config import APOLLO


@pytest.mark.slow
@pytest.mark.skipif(not APOLLO.is_dir(), reason=f"shared ApolloScape files not found at {APOLLO}")
def test_onnx_equals_pytorch_on_real_batches(tmp_path: Path) -> None:
    from safecast.data.apolloscape import ApolloScapeDataModule

    torch.manual_seed(0)
    module = safecast_module()
    module.rss.set(RSSParams(a_max=3.3, b_max=5.1, b_min=2.9))  # baked in as constants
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
    assert "Expected a typing.Literal['onnx']. Got value: tflite" in capsys.readouterr().out


def _checkpoint(path: Path, module: SafeCastModule) -> Path:
    """``module`` saved as a minimal Lightning checkpoint."""
    checkpoint = {
        "state_dict": module.state_dict(),
        "hyper_parameters": dict(module.hparams),
        "pytorch-lightning_version": "2.6.0",
    }
    torch.save(checkpoint, path)
    return path


def _one_line(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    text = " ".join(capsys.readouterr().out.split())
    assert "Traceback" not in text
    return text


@pytest.mark.slow
def test_export_refuses_evaluation_options_it_cannot_hold(tmp_path: Path, capsys) -> None:
    ckpt = _checkpoint(
        tmp_path / "mirror.ckpt", safecast_module(evaluation=Evaluation(test_time_mirror=True))
    )
    text = _one_line(["export", "--ckpt_path", str(ckpt)], capsys)
    assert "model.evaluation.test_time_mirror" in text and "--single_pass true" in text
    assert not (tmp_path / "mirror.onnx").exists()
    main(["export", "--ckpt_path", str(ckpt), "--single_pass", "true"])
    captured = capsys.readouterr()
    assert "left out: model.evaluation.test_time_mirror" in " ".join(captured.out.split())
    assert len(captured.out) + len(captured.err) < 5000  # no pages of exporter warnings
    assert (tmp_path / "mirror.onnx").stat().st_size > 10_000


@pytest.mark.slow
def test_cslstm_exports_and_equals_pytorch(tmp_path: Path) -> None:
    from tests.batch_factory import make_batch

    torch.manual_seed(0)
    module = cslstm_module().eval()
    ckpt = _checkpoint(tmp_path / "cslstm.ckpt", module)
    main(["export", "--ckpt_path", str(ckpt)])
    session = ort.InferenceSession(str(tmp_path / "cslstm.onnx"))
    batch = make_batch()
    feed = {k: batch[k].numpy() for k in ("hist", "hist_mask", "lane", "agent_type")}
    feed["hist"] = feed["hist"].astype(np.float32)
    with torch.no_grad():
        ref = module.net(batch).tensors()
    for name, value in zip(ref, session.run(None, feed), strict=True):
        np.testing.assert_allclose(value, ref[name].numpy(), rtol=1e-5, atol=1e-5)


def test_export_names_bad_paths(tmp_path: Path, capsys) -> None:
    (tmp_path / "not.ckpt").write_text("plain text")
    text = _one_line(["export", "--ckpt_path", str(tmp_path / "not.ckpt")], capsys)
    assert "is not a checkpoint file" in text
    (tmp_path / "file").write_text("")
    ckpt = _checkpoint(tmp_path / "m.ckpt", safecast_module())
    text = _one_line(["export", "--ckpt_path", str(ckpt), "--out", str(tmp_path / "file" / "m")],
                     capsys)  # fmt: skip
    assert "is a file, not a folder" in text
