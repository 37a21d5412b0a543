"""The Gaussian RBF network on standardised NARX regressors, and the regressor rows it reads."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

DTYPE = torch.float64


def input_lags(xlag: int | Sequence[int], n_inputs: int) -> tuple[int, ...]:
    """Per-input lags: an int (the same for every input) or one int >= 1 per input; ValueError otherwise."""
    if isinstance(xlag, (bool, np.bool_)):
        raise ValueError(f"xlag must be an int >= 1 or a list of one such int per input, got {xlag!r}")
    if isinstance(xlag, (int, np.integer)):
        lags = (int(xlag),) * n_inputs
    else:
        try:
            lags = tuple(xlag)
        except TypeError:
            raise ValueError(f"xlag must be an int >= 1 or a list of one such int per input, got {xlag!r}") from None
        if len(lags) != n_inputs:
            raise ValueError(f"xlag={list(lags)} gives {len(lags)} lags for {n_inputs} input(s)")
    for v in lags:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"xlag entries must be ints >= 1, got {xlag!r}")
    return tuple(int(v) for v in lags)


def lagged_regressors(y: np.ndarray, U: np.ndarray, ylag: int, xlag: int | Sequence[int]) -> np.ndarray:
    """Regressor rows for k = L..N-1: [y(k-1..k-ylag), u_j(k-1..k-xlag_j) for each j], (N-L, D).

    ``xlag``: one lag for every input or one per input column of ``U`` (N, m); L = max(ylag, max xlag).
    """
    lags = input_lags(xlag, U.shape[1])
    N, L = y.shape[0], max((ylag, *lags))
    cols = [y[L - i : N - i] for i in range(1, ylag + 1)]
    for j, xl in enumerate(lags):
        cols += [U[L - i : N - i, j] for i in range(1, xl + 1)]
    return np.column_stack(cols) if cols else np.empty((N - L, 0))


class RBFNet(torch.nn.Module):
    """Gaussian RBF layer + linear output on standardised regressors z (…, D) -> standardised ŷ (…,)."""

    def __init__(
        self,
        centers: torch.Tensor,
        log_width: torch.Tensor,
        weight: torch.Tensor,
        bias: torch.Tensor,
        linear: torch.Tensor | None = None,
    ):
        super().__init__()
        self.centers = torch.nn.Parameter(centers)  # (C, D)
        self.log_width = torch.nn.Parameter(log_width)  # (C, D)
        self.weight = torch.nn.Parameter(weight)  # (C,)
        self.bias = torch.nn.Parameter(bias)  # ()
        # optional direct linear connection z -> output (D,): extrapolates like an ARX model
        self.linear = None if linear is None else torch.nn.Parameter(linear)

    def quadratic_form(self, dims: slice | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(A, B, c0) with Σ_d ((z_d − c_id)/w_id)² = (z²) @ A + z @ B + c0 over the columns ``dims``:
        A = (w⁻²)ᵀ (D', C), B = −2 (c w⁻²)ᵀ (D', C), c0 = Σ_d c² w⁻² (C,)."""
        c, lw = (self.centers, self.log_width) if dims is None else (self.centers[:, dims], self.log_width[:, dims])
        iw2 = torch.exp(-2.0 * lw)
        ciw2 = c * iw2
        return iw2.T, -2.0 * ciw2.T, (c * ciw2).sum(-1)

    def sqdist(self, z: torch.Tensor, dims: slice | None = None) -> torch.Tensor:
        """Σ_d ((z_d - c_id)/w_id)² over the columns ``dims`` of the centres; z (…, D') -> (…, C).

        GEMM form (two (…, D') @ (D', C) products, O(n C) memory instead of the (n, C, D) broadcast);
        rounding of order 1e-16 · ‖z/w‖², so it can be a few ulp below 0 where z = c.
        """
        A, B, c0 = self.quadratic_form(dims)
        return (z * z) @ A + z @ B + c0

    def head(self, d2: torch.Tensor) -> torch.Tensor:
        """The network's output Σ_i a_i exp(−d2_i) + b from the squared scaled distances ``d2`` (…, C) -> (…,)."""
        return torch.exp(-d2) @ self.weight + self.bias

    def lin(self, z: torch.Tensor, dims: slice | None = None) -> torch.Tensor | float:
        """Linear part z (…, D') @ linear[dims] -> (…,), or 0.0 without a linear connection."""
        if self.linear is None:
            return 0.0
        return z @ (self.linear if dims is None else self.linear[dims])

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """The network's one-step output on standardised regressor rows ``z`` (…, D) -> (…,): the Gaussian
        units' :meth:`head` plus the optional linear part.
        """
        return self.head(self.sqdist(z)) + self.lin(z)
