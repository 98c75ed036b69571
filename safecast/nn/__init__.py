"""The paper's blocks: graphs (DIG/DSG), uncertainty-aware GAT + GUF, temporal encoder, fusion,
maneuver decoder."""

from safecast.nn.decoder import N_MODES, ManeuverDecoder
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
    "SpatialMerge",
    "TemporalEncoder",
    "UncertaintyGAT",
    "dig_adjacency",
    "dsg_adjacency",
    "mlp",
    "proximity_adjacency",
]
