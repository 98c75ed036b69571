"""SafeCast and SafeCast-small assembled from a ``SafeCastConfig`` (paper Fig. "structure").

Full model, per batch (``nn`` blocks; ``T = T_h``, ``C = hidden``):

1. RSS node features ``[d_lon_max, d_lat_max]`` per agent and step (``safety.rss``).
2. Intention-aware module: DIG (radius ``d_close``) over nodes ``X`` = ``x, y, vx, vy, ax, ay``
   and one-hot type → uncertainty-aware GAT → target rows ``F_I [B, T, C]``.
3. Safety-aware spatial encoder: DSG (radius ``dsg_radius``) over nodes
   ``[x, y, d_lon_max, d_lat_max]`` → uncertainty-aware GAT → target rows ``F_S [B, T, C]``.
4. Safety-aware temporal encoder over the target's ``X`` and RSS features → ``F_T [B, T, C]``.
5. Fusion: ``F_IS = MLP(ReLU(Conv2D(F_I ‖ F_S)))``; ``H = MHA(Q = F_T, K = V = F_IS)``;
   ``LN(F_T + GLU(H))``; attention pooling over time → ``F [B, C]``.
6. Decoder: maneuver heads and ``f_dec`` → ``traj [B, 9, T_f, 5]``.

SafeCast-small (paper, "SafeCast (small)"): no temporal encoder; one merged uncertainty-aware
GAT on the DIG over nodes ``X ‖ d_lon_max ‖ d_lat_max``; its target rows are ``F_T [B, T, C]``,
which takes the place of the fused ``F_IS`` *and* of the query: ``H = MHA(F_T, F_T, F_T)``,
``LN(F_T + GLU(H))``, pooling, decoder — i.e. the fusion block without ``SpatialMerge``.

Ablations (paper Table "ablation"; ``ablation="A".."G"`` or the booleans):
A ``use_intention`` off: no DIG/GAT stream, ``SpatialMerge`` gets ``F_S`` only.
B ``use_safety_spatial`` off: no DSG/GAT stream, ``SpatialMerge`` gets ``F_I`` only.
C ``use_safety_temporal`` off: no ``F_T``; the fusion is self-attention over ``F_IS``.
D ``multimodal`` off: no maneuver heads, one mode decoded from ``F``.
E ``fusion_attention`` off: the MHA replaced by a temporal Conv1d (kernel 3).
F ``guf_noise`` off: no GUF in either GAT.
A–C apply to the full model only (SafeCast-small merges the encoders and has no ``F_T``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from safecast.core.blocking import in_batch_blocks, samples_per_block
from safecast.core.contract import NUM_AGENT_TYPES, AgentType
from safecast.core.errors import ConfigError
from safecast.core.forecast import Forecast
from safecast.models.ablations import ABLATIONS
from safecast.models.baselines import constant_velocity, mean_velocity
from safecast.nn.decoder import N_LON, ManeuverDecoder
from safecast.nn.fusion import FeatureFusion, SpatialMerge
from safecast.nn.gat import GraphUncertaintyFeature, UncertaintyGAT, attention_bias
from safecast.nn.graphs import (
    D_CLOSE,
    DSG_RADIUS,
    proximity_adjacency,
    target_neighbourhood_first,
)
from safecast.nn.temporal import TemporalEncoder
from safecast.safety.limits import RSSLimits
from safecast.safety.params import RSSParams
from safecast.safety.rss import LANE_WIDTH, rss_node_features

KINEMATIC_DIM = 6
TYPE_DIM = NUM_AGENT_TYPES - 1
"""One-hot over the real agent types (``AgentType.PAD`` has no column)."""
NODE_DIM = KINEMATIC_DIM + TYPE_DIM
RSS_DIM = 2
CONFIG = "model.net.init_args.config."
"""Where the command line takes these settings (``model.net``'s ``config``)."""


@dataclass
class SafeCastConfig:
    """Hyper-parameters of SafeCast.

    Paper values: ``hidden = 64`` (``C``: every LSTM, ``F_T``, ``F_I``, ``F_S``, ``F``),
    ``gat_heads = 2``, ``attn_heads = 4``, ``d_close = 25``, conv kernel 3 / padding 1 (μ and ρ
    of the RSS limits are the run's: ``SafeCastModule``'s ``rss``). Ours (the paper leaves them
    open; chosen to land near its parameter counts): ``gat_hidden`` (per-head GAT width),
    ``conv_channels`` (Conv2D output maps),
    ``mlp_hidden`` (temporal-encoder and fusion MLPs), ``dec_mlp_hidden`` (the decoder's input
    MLP), ``dropout``, ``guf_sigma_init`` (initial σ of the GUF noise on BatchNorm-scaled inputs),
    ``disp_scale`` (see ``ManeuverDecoder``), ``dsg_radius`` (see ``dsg_adjacency``),
    ``lane_width`` (see ``lane_relations``). ``t_f`` is the number of future steps, ``dt`` the
    model step in seconds (0.2 at 5 Hz, 0.5 for ApolloScape at 2 Hz): the data's time base,
    which the command line links from the DataModule (``training.cli``).

    ``cv_anchor`` (not in the paper, on by default): the decoded means are offsets from the
    constant-velocity extrapolation of the target's last observed velocity
    (``safecast.models.baselines.constant_velocity``), so the network learns the departure from
    kinematics instead of re-learning kinematics itself; set it False for the paper's plain
    ``f_dec`` output. The anchor uses only the observed history. ``anchor_velocity``:
    ``"last"`` (default) extrapolates the velocity of the last two history points, ``"mean"``
    the mean observed velocity (``safecast.models.baselines.mean_velocity``), which smooths the
    frame-timing jitter of low-rate data; ``"per_type"`` uses the mean for targets whose agent
    type is in ``anchor_mean_types`` (pedestrians by default, whose 2 Hz positions jitter
    most) and the last two points for the others.

    ``ablation`` switches the named component off (``"G"``: none): the components' booleans
    left unset (None) are resolved from it in ``__post_init__``; a boolean may also be set
    directly, but setting true the one the ablation switches off is an error.

    ``use_rss`` off is the paper's SafeCast(−RSS) of its visualisation figure: the RSS node
    features ``d_lon_max, d_lat_max`` are replaced by zeros wherever they enter (the safety
    spatial GAT's nodes, the temporal encoder's input, SafeCast-small's merged GAT), so every
    block keeps its shape and parameter count and only the safety information is removed.
    The RSS limits themselves are the run's, not the configuration's (``SafeCast.rss``).
    """

    variant: Literal["full", "small"] = "full"
    t_f: int = 25
    ablation: Literal["A", "B", "C", "D", "E", "F", "G"] = "G"
    use_intention: bool | None = None
    use_safety_spatial: bool | None = None
    use_safety_temporal: bool | None = None
    multimodal: bool | None = None
    fusion_attention: bool | None = None
    guf_noise: bool | None = None
    use_rss: bool = True
    hidden: int = 64
    gat_hidden: int = 128
    gat_heads: int = 2
    attn_heads: int = 4
    conv_channels: int = 4
    mlp_hidden: int = 64
    dec_mlp_hidden: int = 192
    disp_scale: float = 4.0
    dt: float = 0.2
    cv_anchor: bool = True
    anchor_velocity: Literal["last", "mean", "per_type"] = "last"
    anchor_mean_types: tuple[int, ...] = (int(AgentType.PEDESTRIAN),)
    dropout: float = 0.1
    guf_sigma_init: float = 0.1
    d_close: float = D_CLOSE
    dsg_radius: float = DSG_RADIUS
    lane_width: float = LANE_WIDTH

    def __post_init__(self) -> None:
        if self.ablation not in ABLATIONS:
            raise ConfigError(
                f"{CONFIG}ablation must be one of {sorted(ABLATIONS)}, got {self.ablation!r}"
            )
        off = ABLATIONS[self.ablation]
        if off is not None and getattr(self, off) is True:
            raise ConfigError(
                f"{CONFIG}ablation {self.ablation} switches {off} off, but {CONFIG}{off} "
                "is set true: drop one of the two"
            )
        for name in filter(None, ABLATIONS.values()):
            if getattr(self, name) is None:
                setattr(self, name, name != off)
        if self.anchor_velocity not in ("last", "mean", "per_type"):
            raise ConfigError(
                "anchor_velocity must be 'last', 'mean' or 'per_type', "
                f"got {self.anchor_velocity!r}"
            )
        self.anchor_mean_types = tuple(int(t) for t in self.anchor_mean_types)
        if not all(0 < t < NUM_AGENT_TYPES for t in self.anchor_mean_types):
            raise ConfigError(
                f"anchor_mean_types must be AgentType codes 1-{NUM_AGENT_TYPES - 1}, "
                f"got {self.anchor_mean_types}"
            )
        if self.variant not in ("full", "small"):
            raise ConfigError(f"variant must be 'full' or 'small', got {self.variant!r}")
        if self.variant == "small" and not (
            self.use_intention and self.use_safety_spatial and self.use_safety_temporal
        ):
            raise ConfigError("ablations A-C are defined for the full model only")
        if not (self.use_intention or self.use_safety_spatial):
            raise ConfigError("at least one of the intention and safety spatial encoders is needed")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SafeCastConfig:
        return cls(**data)


def agent_type_one_hot(agent_type: Tensor, mask: Tensor, dtype: torch.dtype) -> Tensor:
    """``[B, N]`` codes → ``[B, T, N, TYPE_DIM]`` one-hot, zero where ``mask [B, T, N]`` is off."""
    one_hot = F.one_hot(agent_type.long(), NUM_AGENT_TYPES)[..., 1:]
    return one_hot[:, None].to(dtype) * mask[..., None]


class SafeCast(nn.Module):
    """SafeCast (``variant="full"``) or SafeCast-small; ``forward(batch) -> dict`` (see
    ``nn.decoder`` for the output layout). Ground-truth maneuvers are never read from the batch;
    training passes them as ``maneuvers = (lat, lon)`` (``[B]`` labels) to decode only their
    mode, the one its loss reads (``traj [B, 1, T_f, 5]``).

    The RSS limits the features read are ``rss`` (:class:`~safecast.safety.limits.RSSLimits`,
    the highway defaults until a LightningModule puts its run's there); the forward pass reads
    their plain floats (constants in an exported graph)."""

    def __init__(self, config: SafeCastConfig) -> None:
        super().__init__()
        c = self.config = config
        self.rss = RSSLimits(RSSParams.highway())
        gat = {
            "hidden": c.gat_hidden,
            "heads": c.gat_heads,
            "dropout": c.dropout,
            "noise": c.guf_noise,
            "sigma_init": c.guf_sigma_init,
        }
        if c.variant == "small":
            self.merged_gat = UncertaintyGAT(NODE_DIM + RSS_DIM, c.hidden, **gat)
        else:
            if c.use_intention:
                self.intention_gat = UncertaintyGAT(NODE_DIM, c.hidden, **gat)
            if c.use_safety_spatial:
                self.safety_gat = UncertaintyGAT(2 + RSS_DIM, c.hidden, **gat)
            streams = int(c.use_intention) + int(c.use_safety_spatial)
            self.spatial_merge = SpatialMerge(streams, c.hidden, c.conv_channels, c.mlp_hidden)
            if c.use_safety_temporal:
                self.temporal_encoder = TemporalEncoder(NODE_DIM + RSS_DIM, c.hidden, c.mlp_hidden)
        separate_query = c.variant == "full" and c.use_safety_temporal
        self.fusion = FeatureFusion(c.hidden, c.attn_heads, c.fusion_attention, separate_query)
        self.decoder = ManeuverDecoder(
            c.hidden,
            c.t_f,
            c.hidden,
            c.dec_mlp_hidden,
            c.multimodal,
            c.disp_scale,
        )

    def forward(
        self, batch: dict[str, Tensor], maneuvers: tuple[Tensor, Tensor] | None = None
    ) -> Forecast:
        c = self.config
        modes = None if maneuvers is None else maneuvers[0].long() * N_LON + maneuvers[1].long()
        dtype = self.decoder.head.weight.dtype
        mask = batch["hist_mask"].bool()
        hist = batch["hist"].to(dtype) * mask[..., None]
        lane = batch["lane"].masked_fill(~mask, -1)
        nodes = torch.cat((hist, agent_type_one_hot(batch["agent_type"], mask, dtype)), -1)
        if c.use_rss:
            rss = rss_node_features(hist, mask, lane, self.rss.params, c.lane_width)
        else:
            rss = hist.new_zeros(*hist.shape[:3], RSS_DIM)
        pos = hist[..., :2]
        target_valid = mask[:, :, 0]
        if c.variant == "small":
            (f_t,) = self._graph_streams(
                [(self.merged_gat, torch.cat((nodes, rss), -1), c.d_close)], pos, mask
            )
            return self.decoder(self.fusion(f_t, target_valid), self._anchor(batch), modes)
        encoders = []
        if c.use_intention:
            encoders.append((self.intention_gat, nodes, c.d_close))
        if c.use_safety_spatial:
            encoders.append((self.safety_gat, torch.cat((pos, rss), -1), c.dsg_radius))
        f_is = self.spatial_merge(self._graph_streams(encoders, pos, mask))
        f_t = None
        if c.use_safety_temporal:
            target = torch.cat((nodes[:, :, 0], rss[:, :, 0]), -1)
            f_t = self.temporal_encoder(target, target_valid)
        fused = self.fusion(f_is, target_valid, f_t)
        return self.decoder(fused, self._anchor(batch), modes)

    def _graph_streams(
        self, encoders: list[tuple[UncertaintyGAT, Tensor, float]], pos: Tensor, mask: Tensor
    ) -> list[Tensor]:
        """The target rows ``[B, T, C]`` of each ``(GAT, nodes, graph radius)``: the DIG's
        ``d_close`` or the DSG's ``dsg_radius``, both proximity graphs (``nn.graphs``).

        Norm and noise see the whole batch; the graphs and attention run in cache-sized slices
        of it (``safecast.core.blocking``), and encoders of the same radius share one graph and its
        attention bias (the DIG and the DSG by default: same 25 m radius). Each sample's agents
        are first reordered to put the target's neighbourhood (at the largest radius) first, and
        the samples sorted by its size (``nn.graphs.target_neighbourhood_first``; the GATs are
        equivariant to the order of the other agents): a slice's graphs and first-layer
        attention then need only the rows of its largest neighbourhood, not all ``N`` (no
        reorder when even the first slice's largest neighbourhood is all ``N``)."""
        prepared = [gat.prepare(x, mask) for gat, x, _ in encoders]
        radius = max(r for _, _, r in encoders)
        t, n = mask.shape[1], mask.shape[2]
        pairs = t * n * n * self.config.gat_heads
        samples, sizes = None, []
        if mask.shape[0] and not torch.compiler.is_exporting():
            agents, near = target_neighbourhood_first(pos, mask, radius)
            near, order = near.sort(stable=True)
            if int(near[: samples_per_block(pairs)].max()) < n:
                samples, sizes, agents = order, [near], agents.index_select(0, order)
                pos, mask = _reorder(pos, samples, agents), _reorder(mask, samples, agents)
                prepared = [_reorder(v, samples, agents) for v in prepared]

        def streams(pos: Tensor, mask: Tensor, *tensors: Tensor) -> Tensor:
            nodes, near = tensors[: len(encoders)], tensors[len(encoders) :]
            k = max(1, int(near[0].max())) if near else None
            biases: dict[float, Tensor] = {}
            rows = []
            for (gat, _, radius), v in zip(encoders, nodes, strict=True):
                if radius not in biases:
                    graph = proximity_adjacency(pos, mask, radius, self_loops=True, rows=k)
                    biases[radius] = attention_bias(graph, v.dtype)
                rows.append(gat.attend(v, biases[radius], mask, target_only=True))
            return torch.stack(rows, -1)

        rows = in_batch_blocks(streams, pos, mask, *prepared, *sizes, pairs_per_sample=pairs)
        if samples is not None:
            rows = rows.index_select(0, samples.argsort())
        return list(rows.unbind(-1))

    def _anchor(self, batch: dict[str, Tensor]) -> Tensor | None:
        """Constant-velocity means ``[B, T_f, 2]`` the decoder offsets (``cv_anchor``)."""
        c = self.config
        if not c.cv_anchor:
            return None
        if c.anchor_velocity == "last":
            return constant_velocity(batch, c.t_f, c.dt).to(torch.float32)
        smooth = mean_velocity(batch, c.t_f, c.dt).to(torch.float32)
        if c.anchor_velocity == "mean":
            return smooth
        last = constant_velocity(batch, c.t_f, c.dt).to(torch.float32)
        types = torch.tensor(c.anchor_mean_types, device=last.device, dtype=torch.long)
        smoothed = torch.isin(batch["agent_type"][:, 0].long(), types)
        return torch.where(smoothed[:, None, None], smooth, last)


def _reorder(x: Tensor, samples: Tensor, agents: Tensor) -> Tensor:
    """``x [B, T, N, ...]`` with its samples in the order ``samples [B]`` and each sample's
    agents in the order ``agents [B, N]`` (``agents[i]`` belongs to sample ``samples[i]``).

    One gather along the flattened agent-and-feature axis: on the 48-agent benchmark batch
    0.8 ms against 8.5 ms for ``take_along_dim`` on the agent axis (benchmarks/history.md)."""
    b, t, n = x.shape[:3]
    f = math.prod(x.shape[3:])
    within = torch.arange(f, device=x.device)
    index = (agents[:, :, None] * f + within).view(b, 1, n * f).expand(b, t, n * f)
    flat = x.index_select(0, samples).reshape(b, t, n * f)
    return flat.gather(2, index).view(x.shape)


def parameter_table(model: nn.Module) -> list[tuple[str, int]]:
    """Trainable parameters per top-level block (not the RSS limits, which are state), then
    ``("total", n)``."""
    rows = [
        (name, sum(p.numel() for p in child.parameters() if p.requires_grad))
        for name, child in model.named_children()
        if not isinstance(child, RSSLimits)
    ]
    return [*rows, ("total", sum(p.numel() for p in model.parameters() if p.requires_grad))]


INTENTION_FEATURES = ("x", "y", "vx", "vy", "ax", "ay", "small veh", "big veh", "ped", "bike",
                      "other")  # fmt: skip
"""The intention GAT's node features, in order (``NODE_DIM``)."""
SAFETY_FEATURES = ("x", "y", "d_lon_max", "d_lat_max")
"""The safety GAT's node features, in order (position and the RSS distances)."""


GUF_FEATURES = {
    "intention": INTENTION_FEATURES,
    "safety": SAFETY_FEATURES,
    "merged": (*INTENTION_FEATURES, *SAFETY_FEATURES[2:]),
}
"""The input features of each GAT with GUF noise, in order, by the first word of its name."""


def guf_blocks(net: nn.Module) -> list[tuple[str, GraphUncertaintyFeature, tuple[str, ...]]]:
    """(name, GUF module, input feature names) of every GAT of ``net`` with GUF noise (paper Eq.
    GUF): the intention and safety GATs, or SafeCast-small's merged one; none for ablation F
    or CS-LSTM."""
    return [
        (name, getattr(net, attr).guf, GUF_FEATURES[name.split()[0]])
        for name, attr in (
            ("intention GAT", "intention_gat"),
            ("safety GAT", "safety_gat"),
            ("merged GAT (small)", "merged_gat"),
        )
        if getattr(net, attr, None) is not None and getattr(net, attr).guf is not None
    ]
