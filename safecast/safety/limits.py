"""The RSS limits a run uses, as one object: the network's RSS node features and the safety
metrics both read it, and checkpoints carry it."""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from safecast.safety.params import RSSParams


def _refresh(limits: RSSLimits, incompatible: Any) -> None:
    """``load_state_dict`` post-hook: ``params`` follows the loaded ``values``."""
    limits.params = RSSParams.from_tuple(limits.values.tolist())


class RSSLimits(nn.Module):
    """The parameters of Eq. rss1 and Eq. rss2 as model state: the float64 buffer ``values``
    (:class:`RSSParams` field order) travels in ``state_dict`` and checkpoints; ``params`` is
    its view as plain floats (constants in an exported graph, and computed alike whether
    estimated or restored), refreshed whenever a state dict is loaded."""

    def __init__(self, params: RSSParams) -> None:
        super().__init__()
        self.params = params
        self.register_buffer("values", torch.tensor(params.to_tuple(), dtype=torch.float64))
        self.register_load_state_dict_post_hook(_refresh)

    def set(self, params: RSSParams) -> None:
        """Use ``params`` from now on (estimated from a training split, or restored)."""
        self.values.copy_(torch.tensor(params.to_tuple(), dtype=torch.float64))
        self.params = params
