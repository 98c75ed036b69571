"""Safety-aware temporal encoder (paper Eq. F_T) and the small MLP used across blocks."""

from __future__ import annotations

from torch import Tensor, nn

from safecast.nn.gat import MaskedBatchNorm
from safecast.nn.pointwise import ELU, elu


def mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    """The paper's ``φ_MLP``: Linear → ELU → Linear."""
    return nn.Sequential(nn.Linear(in_dim, hidden), ELU(), nn.Linear(hidden, out_dim))


class TemporalEncoder(nn.Module):
    """``F_T = LSTM(ELU(MLP(T_0)))`` over the target's per-step features ``T_0``.

    ``T_0`` = the target's ``x, y, vx, vy, ax, ay``, one-hot type and ``d_lon_max, d_lat_max``
    (``[B, T_h, in_dim]``). The raw SI features span three orders of magnitude (RSS distances of
    tens of metres, accelerations below 1 m/s²), so they first pass the masked BatchNorm of the
    GAT (not in the paper's equation); unobserved steps enter as zeros.
    """

    def __init__(self, in_dim: int, hidden: int = 64, mlp_hidden: int = 64) -> None:
        super().__init__()
        self.norm = MaskedBatchNorm(in_dim)
        self.mlp = mlp(in_dim, mlp_hidden, hidden)
        self.lstm = nn.LSTM(hidden, hidden, batch_first=True)

    def forward(self, x: Tensor, mask: Tensor) -> Tensor:
        """``x [B, T, in_dim]``, ``mask [B, T]`` → ``F_T [B, T, hidden]``."""
        return self.lstm(elu(self.mlp(self.norm(x, mask))))[0]
