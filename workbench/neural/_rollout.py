"""The numba-compiled rollout of the neural state-space network and its adjoint (docs/design.md, "Neural
state-space baseline", *Rollout*; the autograd wrapper: :mod:`workbench.neural.recursion`).

Imported on first use only (numba's import costs ~0.5 s). Each kernel has one explicit signature, so it is
compiled once and cached on disk (``cache=True``). For every batch row b and step k = 0..T-1, from
x = ``x0[b]`` (n_x,)::

    a_c      = σ(pre_h[b, k, c] + Σ_i x_i w1x[i, c])                      c < H (f's and h's units stacked)
    out_j    = pre[b, k, j] + Σ_i x_i lin_x[i, j] + Σ_c a_c w2[c, j]       j < n_x + 1
    y[b, k]  = out_{n_x};   x ← out_{0..n_x-1}

with σ of unit c the activation of code ``acts[c]`` (0: tanh, 1: relu; :mod:`workbench.neural.activations`),
and ``xT[b]`` the state after the last step. The backward kernel is the adjoint of that recursion
(back-propagation through time), run in reverse from the states ``X`` (B, T, n_x) and activations
``Act`` (B, T, H) the forward kernel saved.
"""

from __future__ import annotations

import math

import numpy as np
from numba import float64, types

from workbench.core.jit import cached_njit

_R2 = types.Array(float64, 2, "C", readonly=True)
_R3 = types.Array(float64, 3, "C", readonly=True)
_W2, _W3 = float64[:, ::1], float64[:, :, ::1]
_SCALAR = types.float64(types.float64)
_CODES = types.Array(types.int64, 1, "C", readonly=True)
_INTS = types.Array(types.int64, 1, "C")
_RUNS = types.Tuple((_INTS, _INTS))(_CODES)
#: (acts, pre, pre_h, x0, lin_x, w1x, w2, y, xT, X, Act); X and Act of shape (0, 0, 0): nothing saved
_FORWARD = types.void(_CODES, _R3, _R3, _R2, _R2, _R2, _R2, _W2, _W2, _W3, _W3)
#: (acts, gy, gxT, X, Act, lin_x, w1x, w2, g_pre, g_pre_h, g_x0, g_lin_x, g_w1x, g_w2)
_BACKWARD = types.void(_CODES, _R2, _R2, _R3, _R3, _R2, _R2, _R2, _W3, _W3, _W2, _W2, _W2, _W2)


@cached_njit(_SCALAR, nogil=True, inline="always")
def _tanh(s):  # pragma: no cover - compiled
    """tanh(s) from one exp (an LLVM intrinsic; ``math.tanh`` is a libm call, 4x slower and most of the forward
    kernel's time): within 2e-16 of ``math.tanh`` in absolute terms."""
    e = math.exp(-2.0 * abs(s))
    r = (1.0 - e) / (1.0 + e)
    return r if s >= 0.0 else -r


@cached_njit(_RUNS, nogil=True)
def _runs(acts):  # pragma: no cover - compiled
    """The runs of equal codes in ``acts`` (H,): ``starts`` (R + 1,), run r covering units
    ``starts[r]:starts[r + 1]``, and ``codes`` (R,), each run's code. The kernels apply one activation per run in
    a loop without a branch, which the compiler vectorises (a branch per unit costs the forward kernel ~1/3 of
    its time)."""
    H = acts.shape[0]
    starts = np.empty(H + 1, np.int64)
    codes = np.empty(H, np.int64)
    nr = 0
    for c in range(H):
        if c == 0 or acts[c] != acts[c - 1]:
            starts[nr] = c
            codes[nr] = acts[c]
            nr += 1
    starts[nr] = H
    return starts[: nr + 1].copy(), codes[:nr].copy()


@cached_njit(nogil=True, inline="always")
def _activate(starts, codes, a):  # pragma: no cover - compiled
    """Replace the pre-activations ``a`` (H,) by their activations, run by run: tanh (code 0) or relu (1)."""
    for r in range(codes.shape[0]):
        if codes[r] == 0:
            for c in range(starts[r], starts[r + 1]):
                a[c] = _tanh(a[c])
        else:
            for c in range(starts[r], starts[r + 1]):
                a[c] = a[c] if a[c] > 0.0 else 0.0


@cached_njit(nogil=True, inline="always")
def _times_slope(starts, codes, Act, b, k, g):  # pragma: no cover - compiled
    """Multiply ``g`` (H,) by σ' at the pre-activations whose activations are ``Act[b, k]`` (H,), run by run:
    1 − a² (tanh) or 1 where a > 0, else 0 (relu)."""
    for r in range(codes.shape[0]):
        if codes[r] == 0:
            for c in range(starts[r], starts[r + 1]):
                a = Act[b, k, c]
                g[c] *= 1.0 - a * a
        else:
            for c in range(starts[r], starts[r + 1]):
                g[c] *= 1.0 if Act[b, k, c] > 0.0 else 0.0


@cached_njit(_FORWARD, nogil=True)
def forward(acts, pre, pre_h, x0, lin_x, w1x, w2, y, xT, X, Act):  # pragma: no cover - compiled
    """Write ``y`` (B, T) and ``xT`` (B, n_x) by the recursion; with ``X`` (B, T, n_x) and ``Act`` (B, T, H) of
    full size also the state entering and the activations of every step (for :func:`backward`)."""
    nb, T, m = pre.shape
    nx, H = w1x.shape
    save = X.shape[0] > 0
    starts, codes = _runs(acts)
    x = np.empty(nx)
    out = np.empty(m)
    a = np.empty(H)
    for b in range(nb):
        for i in range(nx):
            x[i] = x0[b, i]
        for k in range(T):
            for j in range(m):
                out[j] = pre[b, k, j]
            for c in range(H):
                a[c] = pre_h[b, k, c]
            for i in range(nx):
                xi = x[i]
                if save:
                    X[b, k, i] = xi
                for j in range(m):
                    out[j] += xi * lin_x[i, j]
                for c in range(H):
                    a[c] += xi * w1x[i, c]
            _activate(starts, codes, a)
            for c in range(H):
                ac = a[c]
                if save:
                    Act[b, k, c] = ac
                for j in range(m):
                    out[j] += ac * w2[c, j]
            for i in range(nx):
                x[i] = out[i]
            y[b, k] = out[nx]
        for i in range(nx):
            xT[b, i] = x[i]


@cached_njit(_BACKWARD, nogil=True)
def backward(acts, gy, gxT, X, Act, lin_x, w1x, w2, g_pre, g_pre_h, g_x0, g_lin_x, g_w1x, g_w2):  # pragma: no cover
    """The adjoint of :func:`forward`: from the output gradients ``gy`` (B, T) and ``gxT`` (B, n_x) write
    ``g_pre`` (B, T, n_x + 1), ``g_pre_h`` (B, T, H), ``g_x0`` (B, n_x) and add the weight gradients into
    ``g_lin_x``, ``g_w1x``, ``g_w2`` (zeroed by the caller)."""
    nb, T, nx = X.shape
    H = w1x.shape[1]
    m = nx + 1
    starts, codes = _runs(acts)
    gx = np.empty(nx)
    gxn = np.empty(nx)
    gout = np.empty(m)
    gs = np.empty(H)
    for b in range(nb):
        for i in range(nx):
            gx[i] = gxT[b, i]
        for k in range(T - 1, -1, -1):
            for i in range(nx):
                gout[i] = gx[i]
            gout[nx] = gy[b, k]
            for j in range(m):
                g_pre[b, k, j] = gout[j]
            for i in range(nx):
                xi = X[b, k, i]
                acc = 0.0
                for j in range(m):
                    g_lin_x[i, j] += xi * gout[j]
                    acc += lin_x[i, j] * gout[j]
                gxn[i] = acc
            for c in range(H):
                a = Act[b, k, c]
                ga = 0.0
                for j in range(m):
                    ga += w2[c, j] * gout[j]
                    g_w2[c, j] += a * gout[j]
                gs[c] = ga
            _times_slope(starts, codes, Act, b, k, gs)
            for c in range(H):
                g_pre_h[b, k, c] = gs[c]
            for c in range(H):
                g = gs[c]
                for i in range(nx):
                    g_w1x[i, c] += X[b, k, i] * g
                    gxn[i] += w1x[i, c] * g
            for i in range(nx):
                gx[i] = gxn[i]
        for i in range(nx):
            g_x0[b, i] = gx[i]
