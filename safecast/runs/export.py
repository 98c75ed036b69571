"""Deployment: a trained network as an ONNX graph with dynamic batch and agent axes.

The graph takes the batch contract's inputs (``hist [B, T_h, N, 6]`` float32, ``hist_mask
[B, T_h, N]`` bool, ``lane [B, T_h, N]`` int64, ``agent_type [B, N]`` int64; ``B``, ``T_h`` and
``N`` dynamic; ``T_h`` fixed for CS-LSTM, whose recurrence is unrolled) and returns the
network's outputs by name (``traj`` and, for the multimodal models, ``lat_logits`` and
``lon_logits``). The RSS parameters estimated at training time are constants of the graph; the
network runs in eval mode (no GUF noise, no dropout). The graph is the network's single pass:
evaluation options that post-process it (test-time mirroring, ensemble members) are not in it,
so ``safecast export`` refuses a checkpoint that sets them unless told to drop them; the point
forecast (``model.evaluation.point_forecast``) is computed from the outputs by the caller. The
exporter's progress lines and warnings are silenced (errors still surface).
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import torch
from torch import Tensor, nn

INPUTS = ("hist", "hist_mask", "lane", "agent_type")


class ContractInputs(nn.Module):
    """The network with the batch dict flattened into the contract's input tensors."""

    def __init__(self, net: nn.Module, outputs: tuple[str, ...]) -> None:
        super().__init__()
        self.net = net
        self.outputs = outputs

    def forward(
        self, hist: Tensor, hist_mask: Tensor, lane: Tensor, agent_type: Tensor
    ) -> tuple[Tensor, ...]:
        out = self.net(
            {"hist": hist, "hist_mask": hist_mask, "lane": lane, "agent_type": agent_type}
        )
        tensors = out.tensors()
        return tuple(tensors[name] for name in self.outputs)


def example_batch(batch: int = 3, steps: int = 6, agents: int = 4) -> dict[str, Tensor]:
    """A small batch of the contract's shapes to trace on (values do not shape the graph)."""
    g = torch.Generator().manual_seed(0)
    return {
        "hist": torch.randn(batch, steps, agents, 6, generator=g),
        "hist_mask": torch.ones(batch, steps, agents, dtype=torch.bool),
        "lane": torch.zeros(batch, steps, agents, dtype=torch.int64),
        "agent_type": torch.ones(batch, agents, dtype=torch.int64),
    }


def unrolled_history(net: nn.Module) -> bool:
    """Whether ``net`` loops over the history steps in Python (CS-LSTM's masked recurrence), so
    that its graph holds a fixed number of them."""
    from safecast.models.cslstm import CSLSTM

    return isinstance(net, CSLSTM)


def export_onnx(net: nn.Module, path: Path, history_steps: int = 16) -> tuple[str, ...]:
    """Write ``net`` (eval mode) to ``path`` as ONNX; returns the output names. The history
    axis is dynamic, except for a network that unrolls it (:func:`unrolled_history`), whose
    graph takes exactly ``history_steps`` steps."""
    net = net.eval()
    fixed = unrolled_history(net)
    example = example_batch(steps=history_steps if fixed else 6)
    inputs = tuple(example[name] for name in INPUTS)
    with torch.no_grad():
        outputs = tuple(net(example).tensors())
    batch = torch.export.Dim("batch", min=1, max=65536)
    steps = torch.export.Dim("steps", min=2, max=1024)
    agents = torch.export.Dim("agents", min=1, max=1024)
    per_step = {0: batch, 2: agents} if fixed else {0: batch, 1: steps, 2: agents}
    shapes = {
        "hist": per_step,
        "hist_mask": per_step,
        "lane": per_step,
        "agent_type": {0: batch, 1: agents},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    quiet = [logging.getLogger(name) for name in ("torch.onnx", "torch.export", "torch._dynamo")]
    levels = [logger.level for logger in quiet]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for logger in quiet:
            logger.setLevel(logging.ERROR)
        try:
            program = torch.onnx.export(
                ContractInputs(net, outputs).eval(),
                inputs,
                dynamo=True,
                dynamic_shapes=shapes,
                input_names=list(INPUTS),
                output_names=list(outputs),
                verbose=False,
            )
        finally:
            for logger, level in zip(quiet, levels, strict=True):
                logger.setLevel(level)
    program.save(str(path))
    return outputs
