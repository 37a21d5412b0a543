"""Torch references for the RBF benchmarks: the RBF-NARX computations written by hand on plain tensors.

The network of ``workbench.pipelines.rbf`` (Gaussian units on standardised
regressors plus a linear connection, float64) at its default size: C = 40
centres, D = 4 regressors (ylag = xlag = 1, three inputs), minibatches of 64
rows of the 1199 training rows, free-run windows of 150 samples with TBPTT 50,
a 300-sample held-out tail. Each reference does the same kind of work as the
code it normalises (small-tensor torch dispatch, autograd, Adam) without the
workbench's code, so a change in the workbench moves the ratio and a busy
machine moves both.
"""

from __future__ import annotations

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


def torch_free_run_epochs(n_epochs: int) -> Ref:
    """Hand-written free-run epochs: TBPTT over the windows tiling the training part, then a held-out free run."""
    g = torch.Generator().manual_seed(2)
    n_win = (N_TRAIN - WINDOW) // WINDOW + 1
    U = torch.randn(n_win, WINDOW + 1, D - 1, generator=g, dtype=torch.float64)
    Y = torch.randn(n_win, WINDOW + 1, generator=g, dtype=torch.float64)
    Uho = torch.randn(1, 301, D - 1, generator=g, dtype=torch.float64)
    p = _params(True)
    opt = torch.optim.Adam(p, lr=1e-3)

    def run() -> None:
        for _ in range(n_epochs):
            h = Y[:, 0]
            for s in range(1, WINDOW + 1, TBPTT):
                e = min(s + TBPTT, WINDOW + 1)
                opt.zero_grad(set_to_none=True)
                out = _recursion(p, U, h, s, e)
                loss = torch.mean((out - Y[:, s:e]) ** 2)
                float(loss.detach())
                loss.backward()
                opt.step()
                h = out[:, -1].detach()
            with torch.no_grad():
                float(torch.mean(_recursion(p, Uho, Uho.new_zeros(1), 1, 301) ** 2))

    return Ref(f"{n_epochs} hand-written torch free-run epochs ({n_win} windows of {WINDOW}, TBPTT {TBPTT})", run)


def torch_simulation(n: int) -> Ref:
    U = torch.randn(1, n, D - 1, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    p = _params(False)

    def run() -> None:
        with torch.no_grad():
            _recursion(p, U, U.new_zeros(1), 1, n).numpy()

    return Ref(f"hand-written torch RBF recursion, {n} steps (no grad)", run)
