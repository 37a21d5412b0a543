"""The RBF-NARX free-run recursion as one differentiable torch operation (docs/design.md, "The compiled RBF
recursion").

:func:`free_run` is what :meth:`workbench.rbf.fitted.RBFFitted._run` loops over: per step the output-lag
part of the squared distances (a quadratic form in the fed-back outputs), the Gaussian units, the output
layer and the shift of the output history. Written as a loop of torch operations it costs ~8 small torch
calls per step (and as many autograd nodes during truncated BPTT); here the forward recursion and its
adjoint are numba kernels (:mod:`workbench.rbf._recursion`, imported on first use: numba's import costs
~0.5 s) behind a :class:`torch.autograd.Function`, so autograd sees one node per call. The tests keep the
torch loop as the reference (forward to 1e-13, gradients against autograd through it, gradcheck).
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
import torch

from workbench.core.lazy import import_module

_KERNELS: ModuleType | None = None


def _kernels() -> ModuleType:
    """:mod:`workbench.rbf._recursion`, imported (and its kernels loaded from numba's cache) once."""
    global _KERNELS
    if _KERNELS is None:
        _KERNELS = import_module("workbench.rbf._recursion")
    return _KERNELS


def _np(t: torch.Tensor) -> np.ndarray:
    """A C-contiguous float64 NumPy view (or CPU copy) of ``t``, outside autograd."""
    return np.ascontiguousarray(t.detach().cpu().numpy(), dtype=np.float64)


def _no_linear(like: torch.Tensor) -> torch.Tensor:
    return like.new_zeros(0)


def _run_kernel(
    base: torch.Tensor,
    A: torch.Tensor,
    Bq: torch.Tensor,
    w: torch.Tensor,
    off: torch.Tensor,
    ly: torch.Tensor,
    hist0: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
    save: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The forward kernel: outputs (B, n) and, with ``save``, the exponentials (B, n, C) and the output-lag
    regressors (B, n, ny) of every step (else empty (0, 0, 0) arrays)."""
    nb, n, C = base.shape
    ny = hist0.shape[1]
    out = np.empty((nb, n))
    E = np.empty((nb, n, C) if save else (0, 0, 0))
    ZY = np.empty((nb, n, ny) if save else (0, 0, 0))
    args = (base, A, Bq, w, off, ly, hist0, a, b)
    _kernels().forward(*(_np(t) for t in args), out, E, ZY)
    return out, E, ZY


class _FreeRun(torch.autograd.Function):
    """The recursion of :func:`free_run` with the adjoint kernel as its backward (``a``, ``b`` constants)."""

    @staticmethod
    def forward(
        ctx: Any,
        base: torch.Tensor,
        A: torch.Tensor,
        Bq: torch.Tensor,
        w: torch.Tensor,
        off: torch.Tensor,
        ly: torch.Tensor,
        hist0: torch.Tensor,
        a: torch.Tensor,
        b: torch.Tensor,
    ) -> torch.Tensor:
        out, E, ZY = _run_kernel(base, A, Bq, w, off, ly, hist0, a, b, save=True)
        ctx.arrays = (E, ZY, _np(A), _np(Bq), _np(w), _np(ly), _np(a))
        ctx.shapes = (tuple(base.shape), tuple(hist0.shape), ly.shape[0])
        return torch.from_numpy(out).to(base.device)

    @staticmethod
    def backward(ctx: Any, gout: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        E, ZY, A, Bq, w, ly, a = ctx.arrays
        (nb, n, C), (_, ny), nl = ctx.shapes
        g = {
            "base": np.zeros((nb, n, C)),
            "A": np.zeros((ny, C)),
            "Bq": np.zeros((ny, C)),
            "w": np.zeros(C),
            "off": np.zeros((nb, n)),
            "ly": np.zeros(nl),
            "hist0": np.zeros((nb, ny)),
        }
        _kernels().backward(_np(gout), E, ZY, A, Bq, w, ly, a, *g.values())
        dev = gout.device
        grads = [torch.from_numpy(v).to(dev) for v in g.values()]
        need = ctx.needs_input_grad
        return (*(gr if need[i] else None for i, gr in enumerate(grads)), None, None)


def free_run(
    base: torch.Tensor,
    A: torch.Tensor,
    Bq: torch.Tensor,
    w: torch.Tensor,
    off: torch.Tensor,
    ly: torch.Tensor | None,
    hist0: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
) -> torch.Tensor:
    """The free run of the network in standardised output units over n steps of a batch of B records.

    Parameters
    ----------
    base : torch.Tensor
        (B, n, C): the input part of the squared distances plus the constant of the output-lag quadratic
        form, per step.
    A, Bq : torch.Tensor
        (ny, C): the output-lag quadratic form, Σ_d ((z_d − c_d)/w_d)² = z² @ A + z @ Bq + const.
    w : torch.Tensor
        (C,): output weights.
    off : torch.Tensor
        (B, n): the input part of the linear connection plus the bias, per step.
    ly : torch.Tensor or None
        (ny,): the output-lag part of the linear connection (None: no linear connection).
    hist0 : torch.Tensor
        (B, ny): the standardised outputs before the first step, most recent first.
    a, b : torch.Tensor
        (ny,): standardised output -> standardised regressor, zy = y a + b (constants: no gradient).

    Returns
    -------
    torch.Tensor
        (B, n) standardised outputs, differentiable with respect to every argument but ``a`` and ``b``.
    """
    if a.requires_grad or b.requires_grad:
        raise ValueError("free_run: the regressor standardisation a, b must be constants (no gradient)")
    ly = _no_linear(w) if ly is None else ly
    args = (base, A, Bq, w, off, ly, hist0)
    if torch.is_grad_enabled() and any(t.requires_grad for t in args):
        return _FreeRun.apply(*args, a, b)
    out, _, _ = _run_kernel(*args, a, b, save=False)
    return torch.from_numpy(out).to(base.device)
