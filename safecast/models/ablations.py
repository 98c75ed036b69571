"""The paper's ablation methods A–G: each letter and the ``SafeCastConfig`` switch it turns off
(G, the full model, none), in a module that loads no torch (the matrices' method table and
``--help`` read it)."""

from __future__ import annotations

ABLATIONS = {
    "A": "use_intention",
    "B": "use_safety_spatial",
    "C": "use_safety_temporal",
    "D": "multimodal",
    "E": "fusion_attention",
    "F": "guf_noise",
    "G": None,
}
