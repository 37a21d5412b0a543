"""Torch references for the RBF benchmarks: the RBF-NARX computations written by hand on plain tensors.

The network of ``workbench.pipelines.rbf`` (Gaussian units on standardised
regressors plus a linear connection, float64) at its default size: C = 40
centres, D = 4 regressors (ylag = xlag = 1, three inputs), minibatches of 64
rows of the 1199 training rows, free-run windows of 150 samples with TBPTT 50,
a 300-sample held-out tail. Each reference does the same kind of work as the
code it normalises (small-tensor torch dispatch, autograd, Adam) without the
workbench's code, so a change in the workbench moves the ratio and a busy
machine moves both.

The free run (``compiled_free_run_epochs``, ``compiled_simulation``): since the
workbench runs its recursion as one autograd node over numba kernels (forward and
adjoint, ``workbench.rbf.recursion``), the references do the same: the recursion
``y(k) = rbf([y(k-1), u(k-1)])`` hand-written here as numba forward and adjoint
kernels (direct-form distances, not the workbench's quadratic form) behind a
``torch.autograd.Function``, with torch's loss, autograd and Adam around it
(checked against the torch loop ``_recursion`` and autograd through it by
``check_compiled_recursion``). A torch loop of the recursion would no longer
catch a regression of the compiled one (it is ~30x slower).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from benchtools import Ref

C, D, BATCH = 40, 4, 64
WINDOW, TBPTT = 150, 50
N_TRAIN = 1199  # rows of the training part: 1500 samples - 1 lag row - 300 held out


def _params(requires_grad: bool, seed: int = 0) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    shapes = [(C, D), (C, D), (C,), (), (D,)]
    return [(0.1 * torch.randn(s, generator=g, dtype=torch.float64)).requires_grad_(requires_grad) for s in shapes]


def _rbf(z: torch.Tensor, p: list[torch.Tensor]) -> torch.Tensor:
    c, lw, w, b, lin = p
    return torch.exp(-(((z.unsqueeze(-2) - c) * torch.exp(-lw)) ** 2).sum(-1)) @ w + b + z @ lin


def torch_one_step_epochs(n_epochs: int) -> Ref:
    """Hand-written teacher-forced epochs: minibatch forward/backward/Adam, then full-batch train and held-out MSE."""
    g = torch.Generator().manual_seed(1)
    Z = torch.randn(N_TRAIN, D, generator=g, dtype=torch.float64)
    T = torch.randn(N_TRAIN, generator=g, dtype=torch.float64)
    Zho = torch.randn(300, D, generator=g, dtype=torch.float64)
    p = _params(True)
    opt = torch.optim.Adam(p, lr=1e-3)

    def run() -> None:
        for _ in range(n_epochs):
            perm = torch.randperm(N_TRAIN, generator=g)
            for s in range(0, N_TRAIN, BATCH):
                idx = perm[s : s + BATCH]
                opt.zero_grad(set_to_none=True)
                loss = torch.mean((_rbf(Z[idx], p) - T[idx]) ** 2)
                float(loss.detach())
                loss.backward()
                opt.step()
            with torch.no_grad():
                float(torch.mean((_rbf(Z, p) - T) ** 2))
                float(torch.mean(_rbf(Zho, p) ** 2))

    return Ref(f"{n_epochs} hand-written torch one-step epochs ({N_TRAIN} rows, batch {BATCH}, C={C}, D={D})", run)


def _recursion(p: list[torch.Tensor], U: torch.Tensor, h: torch.Tensor, start: int, stop: int) -> torch.Tensor:
    """y(k) = rbf([y(k-1), u(k-1)]) for k = start..stop-1 over a batch; U (B, N, D-1), h (B,) -> (B, stop-start)."""
    outs = []
    for k in range(start, stop):
        v = _rbf(torch.cat([h.unsqueeze(-1), U[:, k - 1]], dim=-1), p)
        outs.append(v)
        h = v
    return torch.stack(outs, dim=1)


def _compiled_kernels() -> tuple[Any, Any]:
    """(forward, backward) numba kernels of :func:`_recursion` over (c, lw, w, b, lin) as arrays, compiled
    (one warm-up call each) before they are returned, so that no timed round compiles."""
    import math

    from numba import njit

    @njit
    def forward(c, lw, w, b, lin, U, h0, start, stop, out, E, X):
        Cn, Dn = c.shape
        x = np.empty(Dn)
        for r in range(U.shape[0]):
            h = h0[r]
            for k in range(start, stop):
                j = k - start
                x[0] = h
                for d in range(1, Dn):
                    x[d] = U[r, k - 1, d - 1]
                v = b
                for i in range(Cn):
                    s = 0.0
                    for d in range(Dn):
                        t = (x[d] - c[i, d]) * math.exp(-lw[i, d])
                        s += t * t
                    e = math.exp(-s)
                    E[r, j, i] = e
                    v += e * w[i]
                for d in range(Dn):
                    v += x[d] * lin[d]
                    X[r, j, d] = x[d]
                out[r, j] = v
                h = v

    @njit
    def backward(gout, c, lw, w, lin, E, X, gc, glw, gw, gb, glin):
        Cn, Dn = c.shape
        nb, n = gout.shape
        for r in range(nb):
            gh = 0.0
            for j in range(n - 1, -1, -1):
                gv = gout[r, j] + gh
                gb[0] += gv
                gx0 = gv * lin[0]
                for d in range(Dn):
                    glin[d] += gv * X[r, j, d]
                for i in range(Cn):
                    e = E[r, j, i]
                    gw[i] += gv * e
                    gs = -gv * w[i] * e
                    for d in range(Dn):
                        iw = math.exp(-lw[i, d])
                        t = (X[r, j, d] - c[i, d]) * iw
                        gc[i, d] -= 2.0 * gs * t * iw
                        glw[i, d] -= 2.0 * gs * t * t
                    t0 = (X[r, j, 0] - c[i, 0]) * math.exp(-lw[i, 0])
                    gx0 += 2.0 * gs * t0 * math.exp(-lw[i, 0])
                gh = gx0

    z2, z3 = np.zeros((C, D)), np.zeros((1, 2, C))
    forward(z2, z2, np.zeros(C), 0.0, np.zeros(D), np.zeros((1, 2, D - 1)), np.zeros(1), 1, 2, np.zeros((1, 1)), z3, z3)
    backward(np.zeros((1, 1)), z2, z2, np.zeros(C), np.zeros(D), z3, np.zeros((1, 1, D)), z2.copy(), z2.copy(),
             np.zeros(C), np.zeros(1), np.zeros(D))  # fmt: skip
    return forward, backward


_KERNELS: list[Any] = []


def _kernels() -> tuple[Any, Any]:
    if not _KERNELS:
        _KERNELS.extend(_compiled_kernels())
    return _KERNELS[0], _KERNELS[1]


class _CompiledRecursion(torch.autograd.Function):
    """:func:`_recursion` as one autograd node: numba forward, numba adjoint (gradients of the parameters)."""

    @staticmethod
    def forward(ctx, c, lw, w, b, lin, U, h, start: int, stop: int):
        fwd, _ = _kernels()
        arrays = [t.detach().numpy() for t in (c, lw, w, lin)]
        nb, n = U.shape[0], stop - start
        out, E, X = np.empty((nb, n)), np.empty((nb, n, C)), np.empty((nb, n, D))
        fwd(
            arrays[0],
            arrays[1],
            arrays[2],
            float(b),
            arrays[3],
            U.numpy(),
            np.ascontiguousarray(h.detach().numpy()),
            start,
            stop,
            out,
            E,
            X,
        )
        ctx.saved = (*arrays, E, X)
        return torch.from_numpy(out)

    @staticmethod
    def backward(ctx, gout):
        _, bwd = _kernels()
        c, lw, w, lin, E, X = ctx.saved
        g = [np.zeros_like(c), np.zeros_like(lw), np.zeros_like(w), np.zeros(1), np.zeros_like(lin)]
        bwd(np.ascontiguousarray(gout.numpy()), c, lw, w, lin, E, X, *g)
        gc, glw, gw, gb, glin = (torch.from_numpy(a) for a in g)
        return gc, glw, gw, gb.reshape(()), glin, None, None, None, None


def _compiled_recursion(p: list[torch.Tensor], U: torch.Tensor, h: torch.Tensor, start: int, stop: int) -> torch.Tensor:
    """:func:`_recursion` through the compiled kernels (differentiable with respect to ``p``)."""
    return _CompiledRecursion.apply(*p, U, h, start, stop)


def check_compiled_recursion() -> None:
    """The compiled reference equals the torch loop :func:`_recursion`, outputs and gradients (AssertionError)."""
    g = torch.Generator().manual_seed(4)
    U = torch.randn(3, 41, D - 1, generator=g, dtype=torch.float64)
    h = torch.randn(3, generator=g, dtype=torch.float64)
    weight = torch.randn(3, 40, generator=g, dtype=torch.float64)
    outs, grads = [], []
    for fn in (_recursion, _compiled_recursion):
        p = _params(True, seed=5)
        out = fn(p, U, h, 1, 41)
        (out * weight).sum().backward()
        outs.append(out.detach())
        grads.append([q.grad for q in p])
    torch.testing.assert_close(outs[1], outs[0], rtol=1e-12, atol=1e-12)
    for a, b in zip(grads[1], grads[0]):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)


def compiled_free_run_epochs(n_epochs: int) -> Ref:
    """Hand-written free-run epochs: TBPTT over the windows tiling the training part, then a held-out free run,
    the recursion compiled (:class:`_CompiledRecursion`), loss, autograd and Adam in torch."""
    g = torch.Generator().manual_seed(2)
    n_win = (N_TRAIN - WINDOW) // WINDOW + 1
    U = torch.randn(n_win, WINDOW + 1, D - 1, generator=g, dtype=torch.float64)
    Y = torch.randn(n_win, WINDOW + 1, generator=g, dtype=torch.float64)
    Uho = torch.randn(1, 301, D - 1, generator=g, dtype=torch.float64)
    p = _params(True)
    opt = torch.optim.Adam(p, lr=1e-3)
    _kernels()

    def run() -> None:
        for _ in range(n_epochs):
            h = Y[:, 0]
            for s in range(1, WINDOW + 1, TBPTT):
                e = min(s + TBPTT, WINDOW + 1)
                opt.zero_grad(set_to_none=True)
                out = _compiled_recursion(p, U, h, s, e)
                loss = torch.mean((out - Y[:, s:e]) ** 2)
                float(loss.detach())
                loss.backward()
                opt.step()
                h = out[:, -1].detach()
            with torch.no_grad():
                float(torch.mean(_compiled_recursion(p, Uho, Uho.new_zeros(1), 1, 301) ** 2))

    return Ref(
        f"{n_epochs} hand-written free-run epochs ({n_win} windows of {WINDOW}, TBPTT {TBPTT}; numba recursion)", run
    )


def compiled_simulation(n: int) -> Ref:
    U = torch.randn(1, n, D - 1, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    p = _params(False)
    _kernels()

    def run() -> None:
        with torch.no_grad():
            _compiled_recursion(p, U, U.new_zeros(1), 1, n).numpy()

    return Ref(f"hand-written RBF recursion, {n} steps (numba, no grad)", run)
