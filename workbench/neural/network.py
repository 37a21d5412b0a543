"""The neural state-space network and its encoder (Beintema, Schoukens & Tóth 2021; Schoukens 2021).

Model, in standardised units (ũ = (u − μ_u)/σ_u, ỹ = (y − μ_y)/σ_y)::

    x(k+1) = A x(k) + B ũ(k) + b_x + f_θ(x(k), ũ(k))        f, h: one hidden layer of ``hidden`` units each
    ỹ(k)   = C x(k) + D ũ(k) + b_y + h_θ(x(k), ũ(k))         (tanh or relu), output layer zero (no bias) at
                                                              initialisation

(the offsets b_x, b_y carry the constant of the linear fit on standardised data; 3 states, 16 units, one input:
244 parameters).

and the encoder x(k) = E_η(ỹ(k−n_a..k−1), ũ(k−n_b..k−1)): a linear map plus a tanh residual network.
Everything runs in float64 (:data:`DTYPE`). Tensors: x (B, n_x), ũ (B, T, n_u), ỹ (B, T).
"""

from __future__ import annotations

import torch
from torch import nn

from workbench.neural.activations import check, unit_codes
from workbench.neural.recursion import rollout as compiled_rollout

DTYPE = torch.float64
#: the torch form of each activation (:data:`workbench.neural.activations.ACTIVATIONS`)
TORCH_ACTIVATIONS = {"tanh": torch.tanh, "relu": torch.relu}


class Residual(nn.Module):
    """One hidden layer of ``activation`` units, ``n_in`` -> ``hidden`` -> ``n_out``; the output layer (no bias: the
    linear part has the offsets) starts at zero, so a fresh residual network adds nothing (``hidden = 0``: the
    zero function)."""

    def __init__(self, n_in: int, hidden: int, n_out: int, activation: str = "tanh") -> None:
        super().__init__()
        self.hidden = int(hidden)
        self.n_out = int(n_out)
        self.activation = check(activation)
        if self.hidden:
            self.inner = nn.Linear(n_in, self.hidden, dtype=DTYPE)
            self.outer = nn.Linear(self.hidden, n_out, bias=False, dtype=DTYPE)
            nn.init.zeros_(self.outer.weight)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """(..., n_in) -> (..., n_out)."""
        if not self.hidden:
            return z.new_zeros(*z.shape[:-1], self.n_out)
        return self.outer(TORCH_ACTIVATIONS[self.activation](self.inner(z)))


class StateSpaceNet(nn.Module):
    """x(k+1) = A x + B ũ + b_x + f(x, ũ), ỹ = C x + D ũ + b_y + h(x, ũ) (module docstring); ``n_x`` states,
    ``n_u`` inputs, one output. The linear part starts at the given matrices (A (n_x, n_x), B (n_x, n_u),
    C (1, n_x), D (1, n_u)) and offsets (b_x (n_x,), b_y (1,); zero when not given); f has ``hidden`` units of
    ``activation_f``, h ``hidden`` units of ``activation_h`` (:data:`workbench.neural.activations.ACTIVATIONS`).
    A bounded f (tanh) keeps every free run bounded when A is stable and the inputs are: x(k+1) = A x + (a
    bounded term), whatever h is (h does not feed back)."""

    def __init__(
        self,
        A: torch.Tensor,
        B: torch.Tensor,
        C: torch.Tensor,
        D: torch.Tensor,
        hidden: int,
        bx: torch.Tensor | None = None,
        by: torch.Tensor | None = None,
        activation_f: str = "tanh",
        activation_h: str = "tanh",
    ) -> None:
        super().__init__()
        self.A = nn.Parameter(torch.as_tensor(A, dtype=DTYPE).clone())
        self.B = nn.Parameter(torch.as_tensor(B, dtype=DTYPE).clone())
        self.C = nn.Parameter(torch.as_tensor(C, dtype=DTYPE).clone())
        self.D = nn.Parameter(torch.as_tensor(D, dtype=DTYPE).clone())
        nx, nu = self.B.shape
        self.bx = nn.Parameter(torch.zeros(nx, dtype=DTYPE) if bx is None else torch.as_tensor(bx, dtype=DTYPE).clone())
        self.by = nn.Parameter(torch.zeros(1, dtype=DTYPE) if by is None else torch.as_tensor(by, dtype=DTYPE).clone())
        self.f = Residual(nx + nu, hidden, nx, activation_f)
        self.h = Residual(nx + nu, hidden, 1, activation_h)
        #: the compiled rollout's activation code of each stacked hidden unit (H,), fixed with the activations
        self.unit_codes = unit_codes(activation_f, self.f.hidden, activation_h, self.h.hidden)
        self.unit_codes.setflags(write=False)

    @property
    def n_states(self) -> int:
        """The state dimension n_x."""
        return int(self.A.shape[0])

    @property
    def activations(self) -> tuple[str, str]:
        """The activations of f's and of h's hidden units."""
        return self.f.activation, self.h.activation

    @property
    def n_inputs(self) -> int:
        """The number of inputs n_u."""
        return int(self.B.shape[1])

    def step(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One step: x (B, n_x), ũ (B, n_u) -> (x(k+1) (B, n_x), ỹ(k) (B,)). The reference form of the map."""
        z = torch.cat([x, u], dim=-1)
        xn = x @ self.A.T + u @ self.B.T + self.bx + self.f(z)
        y = x @ self.C.T + u @ self.D.T + self.by + self.h(z)
        return xn, y[..., 0]

    def rollout(self, x0: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Free run from x0 (B, n_x) over ũ (B, T, n_u) -> (ỹ (B, T), final state x(T) (B, n_x)). Differentiable.

        Equal to T calls of :meth:`step` (up to rounding): everything that depends on the inputs alone, the
        input parts of the linear map and of both hidden layers, is computed for all T steps at once, and f and
        h share one matrix product per step (their hidden layers stacked, their output layers block-diagonal).
        On the CPU in float64 the recursion over the state is the compiled kernel
        (:func:`workbench.neural.recursion.rollout`), elsewhere the torch loop (:meth:`rollout_torch`)."""
        parts = self._rollout_parts(u)
        if x0.device.type == "cpu" and x0.dtype == torch.float64:
            return compiled_rollout(parts[0], parts[1], x0, *parts[2:], self.unit_codes)
        return self._loop(x0, *parts, activations=self.activations)

    def rollout_torch(self, x0: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`rollout` as a loop of torch operations on any device (the compiled kernel's reference)."""
        return self._loop(x0, *self._rollout_parts(u), activations=self.activations)

    def _rollout_parts(self, u: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(pre (B, T, n_x + 1), pre_h (B, T, H), lin_x (n_x, n_x + 1), w1x (n_x, H), w2 (H, n_x + 1)): the input
        parts of the linear map and of the stacked hidden layers for all T steps, and the state parts' weights."""
        nx = self.n_states
        lin_x = torch.cat([self.A, self.C], dim=0).T
        pre = u @ torch.cat([self.B, self.D], dim=0).T + torch.cat([self.bx, self.by])
        if not self.f.hidden:  # f and h have the same size (``hidden``)
            empty = lin_x.new_zeros(nx, 0)
            return pre, pre.new_zeros(*pre.shape[:2], 0), lin_x, empty, empty.new_zeros(0, nx + 1)
        w1 = torch.cat([self.f.inner.weight, self.h.inner.weight], dim=0)  # (H, n_x + n_u)
        b1 = torch.cat([self.f.inner.bias, self.h.inner.bias])
        pre_h = u @ w1[:, nx:].T + b1
        w2 = torch.block_diag(self.f.outer.weight.T, self.h.outer.weight.T)  # (H, n_x + 1)
        return pre, pre_h, lin_x, w1[:, :nx].T, w2

    @staticmethod
    def _loop(
        x0: torch.Tensor,
        pre: torch.Tensor,
        pre_h: torch.Tensor,
        lin_x: torch.Tensor,
        w1x: torch.Tensor,
        w2: torch.Tensor,
        activations: tuple[str, str] = ("tanh", "tanh"),
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The recursion of :func:`workbench.neural.recursion.rollout` as T steps of torch operations (the
        ``activations`` of f's units, the first half of the H stacked ones, and of h's)."""
        nx, hid = x0.shape[1], w1x.shape[1]
        sig_f, sig_h = (TORCH_ACTIVATIONS[a] for a in activations)
        half = hid // 2  # f and h have the same size (``hidden``)

        def sigma(s: torch.Tensor) -> torch.Tensor:
            return sig_f(s) if sig_f is sig_h else torch.cat([sig_f(s[:, :half]), sig_h(s[:, half:])], dim=1)

        x, ys = x0, []
        for k in range(pre.shape[1]):
            out = torch.addmm(pre[:, k], x, lin_x)
            if hid:
                out = out + sigma(torch.addmm(pre_h[:, k], x, w1x)) @ w2
            x = out[:, :nx]
            ys.append(out[:, nx])
        y = torch.stack(ys, dim=1) if ys else x0.new_zeros(x0.shape[0], 0)
        return y, x


class Encoder(nn.Module):
    """x(k) from the past ``na`` outputs and ``nb`` inputs (standardised): a linear map plus a tanh residual
    network of ``hidden`` units. Input rows: [ỹ(k−na..k−1), ũ(k−nb), …, ũ(k−1)] oldest first, each ũ(j) all inputs."""

    def __init__(self, na: int, nb: int, n_u: int, n_x: int, hidden: int) -> None:
        super().__init__()
        self.na, self.nb, self.n_u = int(na), int(nb), int(n_u)
        n_in = self.na + self.nb * self.n_u
        self.linear = nn.Linear(n_in, n_x, dtype=DTYPE)
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)
        self.residual = Residual(n_in, hidden, n_x)

    @property
    def window(self) -> int:
        """Samples of history it reads: max(na, nb)."""
        return max(self.na, self.nb)

    def rows(self, y_past: torch.Tensor, u_past: torch.Tensor) -> torch.Tensor:
        """The regressor rows (B, na + nb·n_u) from the last ``window`` samples, ỹ (B, L) and ũ (B, L, n_u)."""
        yp = y_past[:, y_past.shape[1] - self.na :]
        up = u_past[:, u_past.shape[1] - self.nb :].reshape(u_past.shape[0], -1)
        return torch.cat([yp, up], dim=1)

    def forward(self, y_past: torch.Tensor, u_past: torch.Tensor) -> torch.Tensor:
        """x (B, n_x) from ỹ (B, L ≥ na) and ũ (B, L ≥ nb, n_u), the samples just before k."""
        z = self.rows(y_past, u_past)
        return self.linear(z) + self.residual(z)
