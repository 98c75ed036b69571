"""The paper's blocks: graphs (DIG/DSG), uncertainty-aware GAT + GUF, temporal encoder, fusion,
maneuver decoder."""

from safecast.nn.decoder import (
    N_MODES,
    ManeuverDecoder,
    PointForecast,
    mixture_mean,
    mode_log_probs,
    most_probable_mode,
    point_forecast,
    select_mode,
)
from safecast.nn.fusion import FeatureFusion, SpatialMerge
from safecast.nn.gat import GATLayer, GraphUncertaintyFeature, MaskedBatchNorm, UncertaintyGAT
from safecast.nn.graphs import dig_adjacency, dsg_adjacency, proximity_adjacency
from safecast.nn.temporal import TemporalEncoder, mlp

__all__ = [
    "N_MODES",
    "FeatureFusion",
    "GATLayer",
    "GraphUncertaintyFeature",
    "ManeuverDecoder",
    "MaskedBatchNorm",
    "PointForecast",
    "SpatialMerge",
    "TemporalEncoder",
    "UncertaintyGAT",
    "dig_adjacency",
    "dsg_adjacency",
    "mixture_mean",
    "mlp",
    "mode_log_probs",
    "most_probable_mode",
    "point_forecast",
    "proximity_adjacency",
    "select_mode",
]
