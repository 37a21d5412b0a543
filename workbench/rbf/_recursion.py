"""The numba-compiled free run of the RBF-NARX network and its adjoint (docs/design.md, "The compiled RBF
recursion"; the autograd wrapper: :mod:`workbench.rbf.recursion`).

Imported on first use only (numba's import costs ~0.5 s). Each kernel has one explicit signature, so it is
compiled once and cached on disk (``cache=True``). For every batch row b and step j = 0..n-1, from the
history h = ``hist0[b]`` (ny,) (most recent first)::

    zy_d  = h_d a_d + b_d                                          d < ny
    s_c   = base[b, j, c] + Σ_d A[d, c] zy_d² + Σ_d Bq[d, c] zy_d     c < C
    e_c   = exp(-s_c)
    v     = Σ_c e_c w_c + off[b, j] (+ Σ_d ly_d zy_d when ly has ny entries, none when it is empty)
    out[b, j] = v;  h ← (v, h_0, .., h_{ny-2})

The backward kernel is the adjoint of that recursion (back-propagation through time), run in reverse from
the exponentials ``E`` (B, n, C) and regressors ``ZY`` (B, n, ny) the forward kernel saved.
"""

from __future__ import annotations

import math

import numpy as np
from numba import float64, types

from workbench.core.jit import cached_njit

_R1 = types.Array(float64, 1, "C", readonly=True)
_R2 = types.Array(float64, 2, "C", readonly=True)
_R3 = types.Array(float64, 3, "C", readonly=True)
_W1, _W2, _W3 = float64[::1], float64[:, ::1], float64[:, :, ::1]
#: (base, A, Bq, w, off, ly, hist0, a, b, out, E, ZY); E and ZY of shape (0, 0, 0): nothing saved
_FORWARD = types.void(_R3, _R2, _R2, _R1, _R2, _R1, _R2, _R1, _R1, _W2, _W3, _W3)
#: (gout, E, ZY, A, Bq, w, ly, a, g_base, g_A, g_Bq, g_w, g_off, g_ly, g_hist0)
_BACKWARD = types.void(_R2, _R3, _R3, _R2, _R2, _R1, _R1, _R1, _W3, _W2, _W2, _W1, _W2, _W1, _W2)


@cached_njit(_FORWARD, nogil=True)
def forward(base, A, Bq, w, off, ly, hist0, a, b, out, E, ZY):  # pragma: no cover - compiled
    """Write ``out`` (B, n) by the recursion; with ``E`` (B, n, C) and ``ZY`` (B, n, ny) of full size also
    the exponentials and the output-lag regressors of every step (for :func:`backward`)."""
    nb, n, C = base.shape
    ny = hist0.shape[1]
    linear = ly.shape[0] > 0
    save = E.shape[0] > 0
    h = np.empty(ny)
    zy = np.empty(ny)
    for r in range(nb):
        for d in range(ny):
            h[d] = hist0[r, d]
        for j in range(n):
            for d in range(ny):
                zy[d] = h[d] * a[d] + b[d]
            v = 0.0
            for c in range(C):
                q = 0.0
                p = 0.0
                for d in range(ny):
                    q += zy[d] * zy[d] * A[d, c]
                    p += zy[d] * Bq[d, c]
                e = math.exp(-(base[r, j, c] + q + p))
                v += e * w[c]
                if save:
                    E[r, j, c] = e
            v += off[r, j]
            if linear:
                t = 0.0
                for d in range(ny):
                    t += zy[d] * ly[d]
                v += t
            out[r, j] = v
            if save:
                for d in range(ny):
                    ZY[r, j, d] = zy[d]
            for d in range(ny - 1, 0, -1):
                h[d] = h[d - 1]
            h[0] = v


@cached_njit(_BACKWARD, nogil=True)
def backward(gout, E, ZY, A, Bq, w, ly, a, g_base, g_A, g_Bq, g_w, g_off, g_ly, g_hist0):  # pragma: no cover - compiled
    """Gradients of Σ gout·out with respect to base, A, Bq, w, off, ly and hist0, written into the zeroed
    ``g_*`` arrays (``g_ly`` empty without the linear part).

    The adjoint of output j is gout[r, j] plus what the later steps that read it as a lag sent back:
    ``gseq`` holds, per sequence position (the ny initial values oldest first, then the n outputs), the
    adjoint collected so far.
    """
    nb, n, C = E.shape
    ny = ZY.shape[2]
    linear = ly.shape[0] > 0
    gseq = np.empty(ny + n)
    gzy = np.empty(ny)
    for r in range(nb):
        for t in range(ny + n):
            gseq[t] = 0.0
        for j in range(n - 1, -1, -1):
            gv = gout[r, j] + gseq[ny + j]
            g_off[r, j] = gv
            for d in range(ny):
                zd = ZY[r, j, d]
                gzy[d] = gv * ly[d] if linear else 0.0
                if linear:
                    g_ly[d] += gv * zd
            for c in range(C):
                e = E[r, j, c]
                g_w[c] += gv * e
                gs = -gv * w[c] * e  # adjoint of s_c
                g_base[r, j, c] = gs
                for d in range(ny):
                    zd = ZY[r, j, d]
                    g_A[d, c] += gs * zd * zd
                    g_Bq[d, c] += gs * zd
                    gzy[d] += gs * (2.0 * A[d, c] * zd + Bq[d, c])
            for d in range(ny):  # zy_d = h_d a_d + b_d, h_d = the sequence value at ny + j - 1 - d
                gseq[ny + j - 1 - d] += gzy[d] * a[d]
        for k in range(ny):  # hist0[r, k] is the sequence value at ny - 1 - k
            g_hist0[r, k] = gseq[ny - 1 - k]
