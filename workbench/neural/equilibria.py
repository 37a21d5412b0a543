"""Equilibria of a neural state-space model under constant inputs: the fixed points x̄ = A x̄ + B ũ + b_x + f(x̄, ũ),
their output ȳ = C x̄ + D ũ + b_y + h(x̄, ũ) and their stability from the eigenvalues of the state Jacobian A + ∂f/∂x
(locally stable when all lie inside the unit disc; Khalil 2002, sec. 4.3 for the discrete-time statement).

Newton's method on g(x) = A x + B ũ + f(x, ũ) − x, batched over every constant input and every start point: the
linear part's fixed point (I − A)⁻¹ B ũ and a grid of ``GRID`` points per state around it. Converged points
(|g| ≤ ``TOL``) closer than ``MERGE`` are one equilibrium.
"""

from __future__ import annotations

import numpy as np
import torch

from workbench.neural.network import DTYPE, StateSpaceNet

#: Newton iterations at most
MAX_ITER = 60
#: convergence: max |g(x)| in standardised state units
TOL = 1e-10
#: two converged points closer than this (max-norm, state units) are the same equilibrium
MERGE = 1e-6
#: grid points per state dimension around the linear fixed point (3 states: 27 starts)
GRID = (-2.0, 0.0, 2.0)


def _map(net: StateSpaceNet, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return net.step(x, u)


def _jacobian(net: StateSpaceNet, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(x(k+1) (M, n_x), ∂x(k+1)/∂x (M, n_x, n_x)) at the rows of x (M, n_x), ũ (M, n_u): one backward pass per state."""
    x = x.detach().requires_grad_(True)
    xn, _ = _map(net, x, u)
    rows = [torch.autograd.grad(xn[:, i].sum(), x, retain_graph=True)[0] for i in range(xn.shape[1])]
    return xn.detach(), torch.stack(rows, dim=1)


def _starts(net: StateSpaceNet, u: torch.Tensor) -> torch.Tensor:
    """Start points (G, S, n_x) for ũ (G, n_u): the linear fixed point, then the grid around it."""
    nx = net.n_states
    eye = torch.eye(nx, dtype=DTYPE)
    x_lin = torch.linalg.solve(eye - net.A.detach(), (u @ net.B.detach().T + net.bx.detach()).T).T  # (G, n_x)
    offs = torch.cartesian_prod(*[torch.as_tensor(GRID, dtype=DTYPE)] * nx).reshape(-1, nx)
    return x_lin[:, None, :] + torch.cat([torch.zeros(1, nx, dtype=DTYPE), offs])[None]


def newton(net: StateSpaceNet, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Newton on g(x) = F(x, ũ) − x from x (M, n_x) with ũ (M, n_u); returns (x (M, n_x), converged (M,))."""
    eye = torch.eye(x.shape[1], dtype=DTYPE)
    ok = torch.zeros(x.shape[0], dtype=torch.bool)
    for _ in range(MAX_ITER):
        xn, J = _jacobian(net, x, u)
        g = xn - x
        ok = torch.isfinite(g).all(dim=1) & (g.abs().amax(dim=1) <= TOL)
        if bool(ok.all()):
            break
        try:
            dx = torch.linalg.solve(J - eye, -g[..., None])[..., 0]
        except RuntimeError:  # a singular row: a pseudo-inverse step for all
            dx = (torch.linalg.pinv(J - eye) @ -g[..., None])[..., 0]
        x = torch.where(ok[:, None], x, x + torch.nan_to_num(dx, nan=0.0, posinf=0.0, neginf=0.0))
    return x.detach(), ok


def state_fixed_points(net: StateSpaceNet, U: np.ndarray) -> list[list[tuple[float, bool, np.ndarray]]]:
    """For each standardised constant input row of U (G, n_u): the equilibria as (ỹ, stable, eigenvalues (n_x,)),
    sorted by ỹ."""
    G, nx = U.shape[0], net.n_states
    u = torch.as_tensor(np.asarray(U, dtype=float), dtype=DTYPE)
    X0 = _starts(net, u)
    S = X0.shape[1]
    uu = u[:, None, :].expand(G, S, -1).reshape(G * S, -1)
    x, ok = newton(net, X0.reshape(G * S, nx), uu)
    _, J = _jacobian(net, x, uu)
    with torch.no_grad():
        _, y = _map(net, x, uu)
    eig = np.linalg.eigvals(J.numpy())
    x, ok, y = x.numpy().reshape(G, S, nx), ok.numpy().reshape(G, S), y.numpy().reshape(G, S)
    eig = eig.reshape(G, S, nx)
    out = []
    for g in range(G):
        kept: list[int] = []
        for s in np.flatnonzero(ok[g]):
            if all(np.max(np.abs(x[g, s] - x[g, t])) > MERGE for t in kept):
                kept.append(int(s))
        rows = [(float(y[g, s]), bool(np.max(np.abs(eig[g, s])) < 1.0), eig[g, s].astype(complex)) for s in kept]
        out.append(sorted(rows, key=lambda r: r[0]))
    return out
