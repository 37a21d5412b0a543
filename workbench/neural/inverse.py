"""The neural state-space model's two-step map solved for one input (the command) by Newton steps.

Used by ``workbench.control.neural`` (the control layer imports no torch). The network's weights are read
once into NumPy arrays; a prediction of y(j) from the measured window before j − 1 is, in the model's
standardised units (``workbench.neural.network``)::

    x(j−1) = E(ỹ(j−1−n_a..j−2), ũ(j−1−n_b..j−2))                       the encoder
    x(j)   = A x(j−1) + B ũ(j−1) + b_x + W_f σ(V_f [x(j−1); ũ(j−1)] + c_f)
    ỹ(j)   = C x(j) + D ũ(j) + b_y + W_h σ(V_h [x(j); ũ(j)] + c_h)

(σ the networks' activation, tanh or relu; the encoder's residual network is tanh)

— the model's own two-step-ahead prediction (``NeuralSSFitted.predict(steps=2)``). The command enters
through ũ(j−1) (the state step) and ũ(j) (the output's direct feedthrough); solving y(j) = target for the
command c(j−1) holds it over both samples (c(j) = c(j−1), the command is chosen one sample ahead). The
derivative is written out (NumPy over a batch of candidate commands, as the RBF's ``CommandMap``); the tests
compare it with torch autograd of the network.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from workbench.neural import activations
from workbench.neural.fitted import NeuralSSFitted
from workbench.neural.network import Residual


@dataclass(frozen=True)
class Layer:
    """One residual network as arrays: out = W σ(V z + c); V (H, n_in), c (H,), W (n_out, H), σ the
    ``activation`` (H = 0: the zero function)."""

    V: np.ndarray
    c: np.ndarray
    W: np.ndarray
    activation: str = "tanh"

    @classmethod
    def of(cls, net: Residual, n_in: int) -> Layer:
        """The weights of ``net`` (a :class:`~workbench.neural.network.Residual` reading ``n_in`` values) as arrays."""
        if not net.hidden:
            return cls(np.zeros((0, n_in)), np.zeros(0), np.zeros((net.n_out, 0)), net.activation)
        with torch.no_grad():
            return cls(
                net.inner.weight.detach().cpu().numpy().astype(float),
                net.inner.bias.detach().cpu().numpy().astype(float),
                net.outer.weight.detach().cpu().numpy().astype(float),
                net.activation,
            )

    def hidden(self, z: np.ndarray) -> np.ndarray:
        """The hidden units' activations (B, H) at z (B, n_in)."""
        return activations.value(self.activation, z @ self.V.T + self.c)

    def slope(self, a: np.ndarray) -> np.ndarray:
        """σ' (B, H) at the pre-activations whose activations are ``a`` (:meth:`hidden`)."""
        return activations.slope(self.activation, a)

    def value(self, z: np.ndarray) -> np.ndarray:
        """(B, n_in) -> (B, n_out)."""
        return self.hidden(z) @ self.W.T


class StateSpaceMap:
    """The fitted model's encoder, state step and output map as NumPy functions of standardised values.

    Parameters
    ----------
    fitted : NeuralSSFitted
        The model (its network, encoder and standardisation are read once).
    """

    def __init__(self, fitted: NeuralSSFitted) -> None:
        net, enc = fitted.net, fitted.encoder
        with torch.no_grad():
            A, B, C, D, bx, by = (
                p.detach().cpu().numpy().astype(float) for p in (net.A, net.B, net.C, net.D, net.bx, net.by)
            )
            We = enc.linear.weight.detach().cpu().numpy().astype(float)
            be = enc.linear.bias.detach().cpu().numpy().astype(float)
        self.A, self.B, self.C, self.D, self.bx, self.by = A, B, C[0], D[0], bx, float(by[0])
        self.We, self.be = We, be
        nx, nu = B.shape
        self.nx, self.nu = nx, nu
        self.f, self.h = Layer.of(net.f, nx + nu), Layer.of(net.h, nx + nu)
        self.enc_res = Layer.of(enc.residual, We.shape[1])
        self.na, self.nb = enc.na, enc.nb
        self.scaler = fitted.scaler

    def encode(self, y_past: np.ndarray, u_past: np.ndarray) -> np.ndarray:
        """x (n_x,) from the standardised window ỹ (≥ n_a,) and ũ (≥ n_b, n_u) just before it (oldest first)."""
        z = np.concatenate([y_past[len(y_past) - self.na :], u_past[len(u_past) - self.nb :].reshape(-1)])
        return self.We @ z + self.be + self.enc_res.value(z[None])[0]

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x(k+1) (B, n_x) from x(k) (n_x,) and ũ(k) (B, n_u)."""
        z = np.concatenate([np.broadcast_to(x, (u.shape[0], self.nx)), u], axis=1)
        return x @ self.A.T + u @ self.B.T + self.bx + self.f.value(z)

    def output(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ỹ(k) (B,) from x(k) (B, n_x) and ũ(k) (B, n_u)."""
        z = np.concatenate([x, u], axis=1)
        return x @ self.C + u @ self.D + self.by + self.h.value(z)[:, 0]

    def output_derivative(
        self, x0: np.ndarray, u_prev: np.ndarray, u_now: np.ndarray, j: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """ỹ(k+1) (B,) = output(step(x0, ũ(k)), ũ(k+1)) from x0 (n_x,), ũ(k) = ``u_prev`` (B, n_u) and ũ(k+1) =
        ``u_now`` (B, n_u), and its derivative (B,) with respect to input column ``j`` moved in both samples
        together (the held command), written out with σ' (1 − tanh² for tanh; 1 or 0 for relu)."""
        nx = self.nx
        zf = np.concatenate([np.broadcast_to(x0, (u_prev.shape[0], nx)), u_prev], axis=1)
        tf = self.f.hidden(zf)  # (B, H_f)
        x1 = x0 @ self.A.T + u_prev @ self.B.T + self.bx + tf @ self.f.W.T
        dx1 = self.B[:, j][None, :] + (self.f.slope(tf) * self.f.V[:, nx + j]) @ self.f.W.T  # (B, n_x)
        zh = np.concatenate([x1, u_now], axis=1)
        th = self.h.hidden(zh)  # (B, H_h)
        y = x1 @ self.C + u_now @ self.D + self.by + (th @ self.h.W.T)[:, 0]
        dzh = dx1 @ self.h.V[:, :nx].T + self.h.V[:, nx + j]  # (B, H_h)
        dy = dx1 @ self.C + self.D[j] + ((self.h.slope(th) * dzh) @ self.h.W.T)[:, 0]
        return y, dy
