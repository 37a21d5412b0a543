"""The state recursion of the neural state-space network as one differentiable torch operation (docs/design.md,
"Neural state-space baseline", *Rollout*).

:func:`rollout` is what :meth:`workbench.neural.network.StateSpaceNet.rollout` runs on the CPU in float64: per
step the state part of the linear map and of both hidden layers, the activation (tanh or relu), the stacked
output layers and the shift of the state. Written as a loop of torch operations it costs ~6 small torch calls per step and as many
autograd nodes during training (~37 ms of the 38 ms Adam step at T = 100, batch 128); here the forward
recursion and its adjoint are numba kernels (:mod:`workbench.neural._rollout`, imported on first use) behind a
:class:`torch.autograd.Function`, so autograd sees one node per call. The torch loop stays the reference
(``StateSpaceNet.rollout_torch``; the tests compare both, forward and gradients).
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
import torch

from workbench.core.lazy import import_module

_KERNELS: ModuleType | None = None


def _kernels() -> ModuleType:
    """:mod:`workbench.neural._rollout`, imported (and its kernels loaded from numba's cache) once."""
    global _KERNELS
    if _KERNELS is None:
        _KERNELS = import_module("workbench.neural._rollout")
    return _KERNELS


def _np(t: torch.Tensor) -> np.ndarray:
    """A C-contiguous float64 NumPy view (or copy) of ``t``, outside autograd."""
    return np.ascontiguousarray(t.detach().numpy(), dtype=np.float64)


def _run(acts: np.ndarray, args: tuple[torch.Tensor, ...], save: bool) -> tuple[np.ndarray, ...]:
    """The forward kernel with the units' activation codes ``acts`` (H,) on (pre, pre_h, x0, lin_x, w1x, w2):
    (y (B, T), xT (B, n_x), X, Act); X (B, T, n_x) and Act (B, T, H) with ``save``, else empty (0, 0, 0) arrays."""
    pre, pre_h, x0, lin_x, w1x, w2 = (_np(t) for t in args)
    nb, T, _ = pre.shape
    nx, H = w1x.shape
    y, xT = np.empty((nb, T)), np.empty((nb, nx))
    X = np.empty((nb, T, nx) if save else (0, 0, 0))
    Act = np.empty((nb, T, H) if save else (0, 0, 0))
    _kernels().forward(acts, pre, pre_h, x0, lin_x, w1x, w2, y, xT, X, Act)
    return y, xT, X, Act


class _Rollout(torch.autograd.Function):
    """The recursion of :func:`rollout` with the adjoint kernel as its backward."""

    @staticmethod
    def forward(ctx: Any, acts: np.ndarray, *args: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        y, xT, X, Act = _run(acts, args, save=True)
        ctx.acts, ctx.arrays = acts, (X, Act, *(_np(t) for t in args[3:]))
        return torch.from_numpy(y), torch.from_numpy(xT)

    @staticmethod
    def backward(ctx: Any, gy: torch.Tensor | None, gxT: torch.Tensor | None) -> tuple[torch.Tensor | None, ...]:
        X, Act, lin_x, w1x, w2 = ctx.arrays
        (nb, T, nx), H = X.shape, w1x.shape[1]
        gy_ = np.zeros((nb, T)) if gy is None else _np(gy)
        gxT_ = np.zeros((nb, nx)) if gxT is None else _np(gxT)
        g = [np.empty((nb, T, nx + 1)), np.empty((nb, T, H)), np.empty((nb, nx))]
        g += [np.zeros_like(lin_x), np.zeros_like(w1x), np.zeros_like(w2)]
        _kernels().backward(ctx.acts, gy_, gxT_, X, Act, lin_x, w1x, w2, *g)
        need = ctx.needs_input_grad[1:]  # none for the activation codes
        return (None, *(torch.from_numpy(v) if need[i] else None for i, v in enumerate(g)))


def rollout(
    pre: torch.Tensor,
    pre_h: torch.Tensor,
    x0: torch.Tensor,
    lin_x: torch.Tensor,
    w1x: torch.Tensor,
    w2: torch.Tensor,
    acts: np.ndarray,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The free run of the state recursion over T steps of a batch of B runs (CPU, float64).

    Parameters
    ----------
    pre : torch.Tensor
        (B, T, n_x + 1): the input part of the linear map and the offsets, [B ũ + b_x, D ũ + b_y], per step.
    pre_h : torch.Tensor
        (B, T, H): the input part of the stacked hidden layers of f and h plus their biases, per step.
    x0 : torch.Tensor
        (B, n_x): the initial states.
    lin_x : torch.Tensor
        (n_x, n_x + 1): [A; C]ᵀ, the state part of the linear map.
    w1x : torch.Tensor
        (n_x, H): the state part of the stacked hidden layers.
    w2 : torch.Tensor
        (H, n_x + 1): the output layers of f and h, block-diagonal.
    acts : numpy.ndarray
        (H,) int64: each stacked unit's activation code (:func:`workbench.neural.activations.unit_codes`).

    Returns
    -------
    tuple of torch.Tensor
        (ỹ (B, T), the final state x(T) (B, n_x)), differentiable with respect to every argument.
    """
    args = (pre, pre_h, x0, lin_x, w1x, w2)
    if torch.is_grad_enabled() and any(t.requires_grad for t in args):
        return _Rollout.apply(acts, *args)
    y, xT, _, _ = _run(acts, args, save=False)
    return torch.from_numpy(y), torch.from_numpy(xT)
