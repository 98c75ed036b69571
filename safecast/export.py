"""Deployment: a trained network as an ONNX graph with dynamic batch and agent axes.

The graph takes the batch contract's inputs (``hist [B, T_h, N, 6]`` float32, ``hist_mask
[B, T_h, N]`` bool, ``lane [B, T_h, N]`` int64, ``agent_type [B, N]`` int64; ``B``, ``T_h`` and
``N`` dynamic) and returns the
network's outputs by name (``traj`` and, for the multimodal models, ``lat_logits`` and
``lon_logits``). The RSS parameters estimated at training time are constants of the graph; the
network runs in eval mode (no GUF noise, no dropout).
"""

from __future__ import annotations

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


def export_onnx(net: nn.Module, path: Path) -> tuple[str, ...]:
    """Write ``net`` (eval mode) to ``path`` as ONNX; returns the output names."""
    net = net.eval()
    example = example_batch()
    inputs = tuple(example[name] for name in INPUTS)
    with torch.no_grad():
        outputs = tuple(net(example).tensors())
    batch = torch.export.Dim("batch", min=1, max=65536)
    steps = torch.export.Dim("steps", min=2, max=1024)
    agents = torch.export.Dim("agents", min=1, max=1024)
    per_step = {0: batch, 1: steps, 2: agents}
    shapes = {
        "hist": per_step,
        "hist_mask": per_step,
        "lane": per_step,
        "agent_type": {0: batch, 1: agents},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    program = torch.onnx.export(
        ContractInputs(net, outputs).eval(),
        inputs,
        dynamo=True,
        dynamic_shapes=shapes,
        input_names=list(INPUTS),
        output_names=list(outputs),
    )
    program.save(str(path))
    return outputs
