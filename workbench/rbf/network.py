"""The Gaussian RBF network on standardised NARX regressors, and the regressor rows it reads."""
from __future__ import annotations

import numpy as np
import torch

DTYPE = torch.float64


def lagged_regressors(y: np.ndarray, U: np.ndarray, ylag: int, xlag: int) -> np.ndarray:
    """Regressor rows for k = L..N-1: [y(k-1..k-ylag), u_j(k-1..k-xlag) for each j], (N-L, D)."""
    N, L = y.shape[0], max(ylag, xlag)
    cols = [y[L - i:N - i] for i in range(1, ylag + 1)]
    for j in range(U.shape[1]):
        cols += [U[L - i:N - i, j] for i in range(1, xlag + 1)]
    return np.column_stack(cols) if cols else np.empty((N - L, 0))




class RBFNet(torch.nn.Module):
    """Gaussian RBF layer + linear output on standardised regressors z (…, D) -> standardised ŷ (…,)."""

    def __init__(self, centers: torch.Tensor, log_width: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor,
                 linear: torch.Tensor | None = None):
        super().__init__()
        self.centers = torch.nn.Parameter(centers)       # (C, D)
        self.log_width = torch.nn.Parameter(log_width)   # (C, D)
        self.weight = torch.nn.Parameter(weight)         # (C,)
        self.bias = torch.nn.Parameter(bias)             # ()
        # optional direct linear connection z -> output (D,): extrapolates like an ARX model
        self.linear = None if linear is None else torch.nn.Parameter(linear)

    def sqdist(self, z: torch.Tensor, dims: slice | None = None) -> torch.Tensor:
        """Σ_d ((z_d - c_id)/w_id)² over the columns ``dims`` of the centres; z (…, D') -> (…, C)."""
        c, lw = (self.centers, self.log_width) if dims is None else (self.centers[:, dims], self.log_width[:, dims])
        return (((z.unsqueeze(-2) - c) * torch.exp(-lw)) ** 2).sum(-1)

    def head(self, d2: torch.Tensor) -> torch.Tensor:
        return torch.exp(-d2) @ self.weight + self.bias

    def lin(self, z: torch.Tensor, dims: slice | None = None) -> torch.Tensor | float:
        """Linear part z (…, D') @ linear[dims] -> (…,), or 0.0 without a linear connection."""
        if self.linear is None:
            return 0.0
        return z @ (self.linear if dims is None else self.linear[dims])

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.head(self.sqdist(z)) + self.lin(z)


