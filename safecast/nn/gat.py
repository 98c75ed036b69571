"""Uncertainty-aware GAT (paper Fig. "gat"): BatchNorm → GUF → K-head GAT → Dropout → GAT →
residual → Linear, on dense masked per-step graphs ``[B, T, N, F]``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from safecast.nn.pointwise import Dropout, elu

NO_EDGE = -1e4
"""Attention score offset of a non-edge: ``exp`` of it underflows to exactly 0 in float32."""


def attention_bias(adj: Tensor, dtype: torch.dtype = torch.float32) -> Tensor:
    """Additive attention mask of a bool adjacency: 0 on edges, ``NO_EDGE`` elsewhere.

    ``softmax(scores + bias)`` is then the softmax over each row's neighbours (non-edges weigh
    exactly 0); a row without any edge gets meaningless weights, which the callers mask. The
    GAT adds it before its LeakyReLU, which leaves a non-edge at about ``0.2 * NO_EDGE``, still
    an exact 0 after ``exp``. Built once per graph and shared by both GAT layers and all heads:
    on CPU this plain softmax is 2-3x faster on the ``[B, T, heads, N, N]`` scores than a
    masked softmax written out.
    """
    return torch.where(adj, 0.0, NO_EDGE).to(dtype)


class MaskedBatchNorm(nn.Module):
    """BatchNorm over the valid entries of ``x [..., F]`` only.

    ``nn.BatchNorm1d`` takes no mask: its batch statistics would include padded agents (zeros),
    whose number changes with the padding of the batch, so padding would change the valid nodes'
    outputs in training mode. Here mean and (biased) variance are taken over ``mask`` entries;
    running statistics (unbiased variance, momentum as in BatchNorm) serve in eval mode. Masked
    entries are returned as 0.
    """

    def __init__(self, num_features: int, eps: float = 1e-5, momentum: float = 0.1) -> None:
        super().__init__()
        self.eps = eps
        self.momentum = momentum
        self.weight = nn.Parameter(torch.ones(num_features))
        self.bias = nn.Parameter(torch.zeros(num_features))
        self.register_buffer("running_mean", torch.zeros(num_features))
        self.register_buffer("running_var", torch.ones(num_features))

    def forward(self, x: Tensor, mask: Tensor) -> Tensor:
        m = mask[..., None].to(x.dtype)
        if self.training:
            flat_x, flat_m = x.reshape(-1, x.shape[-1]), m.reshape(-1, 1)
            count = flat_m.sum()
            mean = (flat_x * flat_m).sum(0) / count.clamp(min=1.0)
            var = ((flat_x - mean).square() * flat_m).sum(0) / count.clamp(min=1.0)
            with torch.no_grad():
                unbiased = var * count / (count - 1.0).clamp(min=1.0)
                self.running_mean.lerp_(mean, self.momentum)
                self.running_var.lerp_(unbiased, self.momentum)
        else:
            mean, var = self.running_mean, self.running_var
        return ((x - mean) * torch.rsqrt(var + self.eps) * self.weight + self.bias) * m


class GraphUncertaintyFeature(nn.Module):
    """GUF (paper Eq. GUF): ``v + P`` with ``P = (p_1..p_F)``, ``p_i ~ N(μ, σ_i²)``.

    ``μ`` is one learnable scalar (initialised to 0, as in the paper), ``σ_i = exp(log σ_i)`` one
    learnable value per input feature, shared over nodes and steps; the noise is reparameterised
    (``μ + σ ε``), so ``σ`` receives gradients. The paper's shared ``W`` is the first GAT layer's
    projection (``GATLayer``). In eval mode the noise is off: ``v + μ``, deterministic.
    """

    def __init__(self, num_features: int, sigma_init: float = 0.1) -> None:
        super().__init__()
        self.mu = nn.Parameter(torch.zeros(()))
        self.log_sigma = nn.Parameter(torch.full((num_features,), math.log(sigma_init)))

    @property
    def sigma(self) -> Tensor:
        return self.log_sigma.exp()

    def forward(self, v: Tensor) -> Tensor:
        if self.training:
            return v + self.mu + self.sigma * torch.randn_like(v)
        return v + self.mu


class GATLayer(nn.Module):
    """One multi-head GAT layer (paper Eqs. γ, α, Eq. gat), heads averaged, then ELU.

    ``γ_ij = LeakyReLU(aᵀ [W v_i ‖ W v_j])``, softmax over the masked neighbourhood,
    ``v̂_i = ELU(mean_k Σ_j α^k_ij W^k v_j)``. Computed as ``W^k (Σ_j α^k_ij v_j)`` with
    ``aᵀ[W v_i ‖ W v_j] = (W^kᵀ a_src)·v_i + (W^kᵀ a_dst)·v_j`` — the same function and
    parameters, but the projection is applied only to the rows asked for (``rows``), which is
    what makes target-only outputs cheap.
    """

    def __init__(self, in_dim: int, out_dim: int, heads: int, negative_slope: float = 0.2) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(heads, out_dim, in_dim))
        self.att_src = nn.Parameter(torch.empty(heads, out_dim))
        self.att_dst = nn.Parameter(torch.empty(heads, out_dim))
        self.negative_slope = negative_slope
        for w in (self.weight, self.att_src, self.att_dst):
            nn.init.xavier_uniform_(w)

    def forward(self, x: Tensor, bias: Tensor, rows: int | None = None) -> Tensor:
        """``x [B, T, N, F]``, ``bias [B, T, R, N]`` (``attention_bias`` of the neighbourhoods of
        the first ``R = rows`` nodes, self-loops included) → ``[B, T, R, out_dim]``; rows
        without neighbours give meaningless values (mask them)."""
        return self.project(self.aggregate(x, bias, rows))

    def _score_vectors(self) -> tuple[Tensor, Tensor]:
        """``W^kᵀ a_src`` and ``W^kᵀ a_dst`` as ``[F, heads]``: a row's score terms are its input
        times these (``aᵀ[W v_i ‖ W v_j] = (W^kᵀ a_src)·v_i + (W^kᵀ a_dst)·v_j``)."""
        u_src = torch.einsum("kh,khf->fk", self.att_src, self.weight)
        u_dst = torch.einsum("kh,khf->fk", self.att_dst, self.weight)
        return u_src, u_dst

    def aggregate(self, x: Tensor, bias: Tensor, rows: int | None = None) -> Tensor:
        """The attention-weighted inputs ``Σ_j α^k_ij v_j`` of every head, ``[B, T, R,
        heads · F]`` (arguments as ``forward``)."""
        b, t, n, f = x.shape
        rows = n if rows is None else rows
        heads = self.weight.shape[0]
        u_src, u_dst = self._score_vectors()
        s = (x[:, :, :rows] @ u_src).transpose(2, 3).contiguous()[..., None]
        d = (x @ u_dst).transpose(2, 3).contiguous()[..., None, :]
        gamma = (s + d).add_(bias[:, :, None])
        alpha = torch.softmax(F.leaky_relu(gamma, self.negative_slope, inplace=True), -1)
        agg = torch.bmm(alpha.view(b * t, heads * rows, n), x.reshape(b * t, n, f))
        return agg.view(b, t, heads, rows, f).transpose(2, 3).reshape(b, t, rows, heads * f)

    def aggregate_groups(self, x: Tensor, groups: Tensor, queries: Tensor) -> Tensor:
        """``aggregate`` of one query row per group over packed rows: ``x [R, F]`` are the rows of
        every group's neighbourhood (all of it, so no bias), ``groups [R]`` their group,
        ``queries [G, F]`` the row that attends in each group → ``[G, heads · F]`` (0 for a group
        without rows). The softmax runs over each group's rows (a segment softmax)."""
        heads, f = self.weight.shape[0], x.shape[-1]
        u_src, u_dst = self._score_vectors()
        scores = (queries @ u_src).index_select(0, groups) + x @ u_dst
        gamma = F.leaky_relu(scores, self.negative_slope)
        index = groups[:, None].expand_as(gamma)
        with torch.no_grad():
            top = gamma.new_full((queries.shape[0], heads), -torch.inf)
            top = top.scatter_reduce(0, index, gamma, "amax").index_select(0, groups)
        weight = (gamma - top).exp()
        total = weight.new_zeros(queries.shape[0], heads).index_add(0, groups, weight)
        alpha = weight / total.index_select(0, groups)
        agg = x.new_zeros(queries.shape[0], heads, f)
        return agg.index_add(0, groups, alpha[..., None] * x[:, None]).reshape(-1, heads * f)

    def project(self, agg: Tensor) -> Tensor:
        """``ELU(mean_k W^k agg^k)`` of ``aggregate``'s rows ``[..., heads · F]``."""
        heads, out_dim, f = self.weight.shape
        w = (self.weight / heads).permute(0, 2, 1).reshape(heads * f, out_dim)
        return elu(agg @ w)


class UncertaintyGAT(nn.Module):
    """Uncertainty-aware GAT: MaskedBatchNorm → GUF → GAT(K heads) → Dropout → GAT(K heads) →
    residual (``h1 + h2``) → Linear.

    Self-loops are added to every valid node's neighbourhood (standard GAT: a node attends to
    itself), so an isolated node still gets the finite output ``ELU(W v_i)``. Padded/masked nodes
    have no edges and output 0. ``target_only=True`` returns the target's rows (node 0)
    ``[B, T, out_dim]``, computing the second layer for node 0 only and the first layer's
    projection for node 0's neighbourhood only; otherwise ``[B, T, N, out]``. ``prepare`` (norm
    and noise, batch statistics) and ``attend`` (the layers, sample by sample) are separate so
    that ``attend`` may run in cache-sized slices of the batch (``safecast.core.blocking``).
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        hidden: int = 128,
        heads: int = 2,
        dropout: float = 0.1,
        noise: bool = True,
        sigma_init: float = 0.1,
    ) -> None:
        super().__init__()
        self.norm = MaskedBatchNorm(in_dim)
        self.guf = GraphUncertaintyFeature(in_dim, sigma_init) if noise else None
        self.gat1 = GATLayer(in_dim, hidden, heads)
        self.dropout = Dropout(dropout)
        self.gat2 = GATLayer(hidden, hidden, heads)
        self.out = nn.Linear(hidden, out_dim)

    def forward(self, x: Tensor, adj: Tensor, mask: Tensor, target_only: bool = False) -> Tensor:
        """``x [B, T, N, in_dim]``, ``adj [B, T, N, N]`` bool without self-loops, ``mask [B, T,
        N]`` → the output rows (see the class): ``prepare`` then ``attend``, on the whole batch
        (``SafeCast`` runs ``attend`` in slices of it, sharing one bias between its GATs)."""
        eye = torch.eye(x.shape[2], dtype=torch.bool, device=x.device)
        bias = attention_bias(adj | (eye & mask[..., :, None]), x.dtype)
        return self.attend(self.prepare(x, mask), bias, mask, target_only)

    def prepare(self, x: Tensor, mask: Tensor) -> Tensor:
        """MaskedBatchNorm and GUF noise of the nodes: the whole batch's statistics, so this part
        runs on the whole batch and ``attend`` may run in slices of it."""
        v = self.norm(x, mask)
        if self.guf is not None:
            v = self.guf(v) * mask[..., None].to(x.dtype)
        return v

    def attend(self, v: Tensor, bias: Tensor, mask: Tensor, target_only: bool = False) -> Tensor:
        """The two GAT layers, residual and output on ``prepare``'s nodes ``v``; ``bias``
        ``[B, T, N, N]`` is the ``attention_bias`` of the adjacency with every valid node's
        self-loop (``target_only`` outside an export also takes its first rows ``[B, T, R, N]``,
        as ``_target_rows`` says)."""
        m = mask[..., None].to(v.dtype)
        if not target_only:
            h1 = self.dropout(self.gat1(v, bias))
            return self.out(h1 + self.gat2(h1, bias)) * m
        if torch.compiler.is_exporting():
            h1 = self.dropout(self.gat1(v, bias))
            h2 = self.gat2(h1, bias[:, :, :1], 1)
            return (self.out(h1[:, :, :1] + h2) * m[:, :, :1])[:, :, 0]
        return self._target_rows(v, bias) * m[:, :, 0]

    def _target_rows(self, v: Tensor, bias: Tensor) -> Tensor:
        """The target rows ``[B, T, out_dim]`` of ``attend`` from packed rows: the first layer is
        projected (and dropped out) on the target's neighbourhood only (itself included; about
        half the rows of a padded highway batch), and the second layer's target row attends over
        those packed rows with a segment softmax per step — the rows it would weigh by exactly 0
        are never formed. ``bias`` may hold the first ``R <= N`` rows only, ``[B, T, R, N]``, when
        every step's target neighbourhood lies among the first ``R`` agents
        (``nn.graphs.target_neighbourhood_first``): the first layer then attends from those rows
        only. The same function as the dense layers; a graph being exported takes the dense
        path (its shapes may not depend on the data)."""
        b, t, _, _ = v.shape
        r = bias.shape[2]
        rows = (bias[:, :, 0, :r] == 0).reshape(-1).nonzero().squeeze(1)
        groups = torch.div(rows, r, rounding_mode="floor")
        agg = self.gat1.aggregate(v, bias, r)
        h1 = self.dropout(self.gat1.project(agg.reshape(b * t * r, -1).index_select(0, rows)))
        target = rows % r == 0
        h1_target = h1.new_zeros(b * t, h1.shape[-1]).index_copy(0, groups[target], h1[target])
        h2 = self.gat2.project(self.gat2.aggregate_groups(h1, groups, h1_target))
        return self.out(h1_target + h2).view(b, t, -1)
