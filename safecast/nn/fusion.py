"""Feature fusion module (paper Eq. conv, Eq. attention, ``F = LN(GLU(H))``)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from safecast.nn.temporal import mlp


class SpatialMerge(nn.Module):
    """Eq. conv: ``F_IS = MLP(ReLU(Conv2D(F_I ‖ F_S)))``.

    The target rows ``F_I, F_S [B, T, C]`` are stacked as the input channels of a 2-D map over
    (time × feature) — the concatenation — and convolved (kernel 3, padding 1) into
    ``channels`` maps, which the MLP merges back to ``C`` per step. With one stream (ablation
    A or B) the map has a single input channel.
    """

    def __init__(
        self, streams: int, dim: int = 64, channels: int = 4, mlp_hidden: int = 64
    ) -> None:
        super().__init__()
        self.conv = nn.Conv2d(streams, channels, kernel_size=3, padding=1)
        self.mlp = mlp(channels * dim, mlp_hidden, dim)

    def forward(self, streams: list[Tensor]) -> Tensor:
        """The map is laid out channels-last (``[B, T, C, streams]`` in memory, a free stack):
        on CPU oneDNN's convolution with its backward takes a third less time on it than on the
        contiguous layout at these sizes (10.1 against 16.5 ms for ``[128, 2, 16, 64]``)."""
        maps = torch.stack(streams, -1).permute(0, 3, 1, 2)
        z = F.relu(self.conv(maps))
        return self.mlp(z.transpose(1, 2).flatten(2))


def time_encoding(steps: int, dim: int, like: Tensor) -> Tensor:
    """Sinusoidal encoding ``[steps, dim]`` of the step index counted back from the last
    observed step (so it does not depend on ``T_h``)."""
    age = torch.arange(steps - 1, -1, -1, device=like.device, dtype=like.dtype)[:, None]
    freq = torch.exp(
        torch.arange(0, dim, 2, device=like.device, dtype=like.dtype) * (-math.log(1e4) / dim)
    )
    enc = like.new_zeros(steps, dim)
    enc[:, 0::2] = torch.sin(age * freq)
    enc[:, 1::2] = torch.cos(age * freq)
    return enc


class AttentionMixer(nn.Module):
    """Eq. attention: multi-head scaled dot-product attention, query ``F_T``, key and value
    ``F_IS`` (``nn.MultiheadAttention``), keys of unobserved target steps masked.

    A parameter-free sinusoidal time encoding is added to queries and keys (not in the paper):
    without it the attention is blind to the order of the steps.
    """

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)

    def forward(self, query: Tensor, keyval: Tensor, valid: Tensor) -> Tensor:
        pe = time_encoding(keyval.shape[1], keyval.shape[2], keyval)
        out, _ = self.attn(
            query + pe, keyval + pe, keyval, key_padding_mask=~valid, need_weights=False
        )
        return out


class ConvMixer(nn.Module):
    """Ablation E: the attention replaced by a temporal convolution (kernel 3, padding 1) over
    the concatenated query and key/value sequences."""

    def __init__(self, dim: int, streams: int) -> None:
        super().__init__()
        self.streams = streams
        self.conv = nn.Conv1d(streams * dim, dim, kernel_size=3, padding=1)

    def forward(self, query: Tensor, keyval: Tensor, valid: Tensor) -> Tensor:
        x = torch.cat((query, keyval), -1) if self.streams == 2 else keyval
        return self.conv(x.transpose(1, 2)).transpose(1, 2)


class FeatureFusion(nn.Module):
    """``H`` = attention (or CNN) of query over key/value, ``F_seq = LN(query + GLU(H))``, then
    attention pooling over the observed steps to ``F [B, C]``.

    The residual ``query +`` (gate-add-norm, as in TFT) is not in the paper's ``LN(GLU(H))``:
    without it the query's own content could reach the decoder only through attention weights.
    The pooling is ``Σ_t softmax_t(wᵀ F_t) F_t`` over observed target steps (the last step is
    always kept). ``separate_query=False`` means self-attention over ``keyval`` (SafeCast-small,
    and ablation C where there is no ``F_T``).
    """

    def __init__(
        self, dim: int = 64, heads: int = 4, attention: bool = True, separate_query: bool = True
    ) -> None:
        super().__init__()
        self.mixer: nn.Module = (
            AttentionMixer(dim, heads) if attention else ConvMixer(dim, 2 if separate_query else 1)
        )
        self.glu = nn.Linear(dim, 2 * dim)
        self.norm = nn.LayerNorm(dim)
        self.pool = nn.Linear(dim, 1)

    def forward(self, keyval: Tensor, valid: Tensor, query: Tensor | None = None) -> Tensor:
        """``keyval``/``query`` ``[B, T, C]``, ``valid [B, T]`` bool → ``F [B, C]``."""
        query = keyval if query is None else query
        valid = torch.cat((valid[:, :-1], valid.new_ones(valid.shape[0], 1)), 1)
        h = self.mixer(query, keyval, valid)
        seq = self.norm(query + F.glu(self.glu(h), -1))
        score = self.pool(seq).squeeze(-1)
        score = score.masked_fill(~valid, torch.finfo(score.dtype).min)  # bf16 under autocast
        return (torch.softmax(score, -1)[..., None] * seq).sum(1)
