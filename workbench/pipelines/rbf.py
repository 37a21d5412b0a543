"""RBF neural NARX baseline (torch): the third pipeline next to the polynomial ones.

One-step map (Du, Lam & Zhang 2006 used RBF networks for this MR damper)::

    x(k)  = [y(k-1..k-ylag), u_1(k-1..k-xlag), ..., u_m(k-1..k-xlag)]      (D,)
    z     = (x - x_mean) / x_std                                          standardised
    φ_i   = exp(-Σ_d ((z_d - c_id) / w_id)²),  i = 1..C                   Gaussian units
    ŷ(k)  = y_mean + y_std · (Σ_i a_i φ_i + b)                            linear layer + bias

Centres ``c`` (C, D) are initialised by k-means++ / Lloyd on the standardised
training regressors, widths ``w = exp(log_width)`` (C, D) by ``width_init``, the
output layer by ridge least squares; all are then trained with Adam on the
teacher-forced one-step MSE and optionally fine-tuned on the free-run
(simulation) error over windows of the training record with truncated BPTT.
Early stopping uses a held-out tail of the identification record.

torch is imported only here (DESIGN.md section 3). Everything runs in float64.
"""
from __future__ import annotations

import contextlib
import copy
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import torch

from workbench.data import Dataset
from workbench.narx.equilibria import Equilibrium, constant_inputs, fixed_points
from workbench.narx.model import SimulationResult, as_input_matrix, check_document
from workbench.params import constructor_params
from workbench.pipelines.base import ModelDescription

logger = logging.getLogger("workbench.rbf")

MODEL_KIND = "RBFNARX"
MODEL_VERSION = 1
DTYPE = torch.float64
#: standardised MSE above which a training loss counts as diverged
DIVERGENCE_LOSS = 1e6
#: default widening of the training output range for the equilibrium bracket (fraction of the span, each side)
BRACKET_MARGIN = 0.5

__all__ = ["RBFPipeline", "RBFFitted", "TrainingReport", "kmeans", "resolve_device", "MODEL_KIND", "MODEL_VERSION"]


# --------------------------------------------------------------------------- helpers
def resolve_device(device: str) -> torch.device:
    """``"cpu"``, ``"cuda"`` (ValueError without a GPU), ``"cuda:N"`` or ``"auto"`` (cuda if present)."""
    if not isinstance(device, str):
        raise ValueError(f"device must be 'cpu', 'cuda' or 'auto', got {device!r}")
    d = device.strip().lower()
    if d == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if d == "cpu":
        return torch.device("cpu")
    if d == "cuda" or d.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise ValueError(f"device={device!r} requested but no CUDA GPU is available; use 'cpu' or 'auto'")
        return torch.device(d)
    raise ValueError(f"device must be 'cpu', 'cuda' or 'auto', got {device!r}")


def kmeans(X: np.ndarray, k: int, *, seed: int = 0, n_iter: int = 100) -> np.ndarray:
    """Deterministic k-means++ seeding then Lloyd iterations; ``X`` (n, D) -> centres (k, D).

    An empty cluster is re-seeded at the point farthest from its centre.
    Same ``seed`` and data give bit-identical centres.
    """
    X = np.asarray(X, dtype=float)
    n = X.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"n_centers={k} must be between 1 and the number of training regressors ({n})")
    rng = np.random.default_rng(seed)
    C = np.empty((k, X.shape[1]))
    C[0] = X[rng.integers(n)]
    d2 = np.sum((X - C[0]) ** 2, axis=1)
    for i in range(1, k):
        tot = d2.sum()
        j = int(rng.choice(n, p=d2 / tot)) if tot > 0 else int(rng.integers(n))
        C[i] = X[j]
        d2 = np.minimum(d2, np.sum((X - C[i]) ** 2, axis=1))
    for _ in range(n_iter):
        D2 = np.sum((X[:, None, :] - C[None, :, :]) ** 2, axis=2)
        lab = np.argmin(D2, axis=1)
        newC = C.copy()
        for i in range(k):
            m = lab == i
            if m.any():
                newC[i] = X[m].mean(axis=0)
            else:
                newC[i] = X[int(np.argmax(D2[np.arange(n), lab]))]
        if np.array_equal(newC, C):
            break
        C = newC
    return C


@contextlib.contextmanager
def _deterministic(seed: int) -> Iterator[None]:
    """Scoped determinism: global torch RNG forked and seeded, deterministic algorithms on; restored after."""
    prev = torch.are_deterministic_algorithms_enabled()
    prev_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        torch.use_deterministic_algorithms(True, warn_only=True)
        try:
            yield
        finally:
            torch.use_deterministic_algorithms(prev, warn_only=prev_warn)


def _mse(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error (module-level so tests can inject a failing loss)."""
    return torch.mean((pred - target) ** 2)


def _int_param(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _float_param(value: Any, name: str, *, positive: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (positive and v <= 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _lagged(y: np.ndarray, U: np.ndarray, ylag: int, xlag: int) -> np.ndarray:
    """Regressor rows for k = L..N-1: [y(k-1..k-ylag), u_j(k-1..k-xlag) for each j], (N-L, D)."""
    N, L = y.shape[0], max(ylag, xlag)
    cols = [y[L - i:N - i] for i in range(1, ylag + 1)]
    for j in range(U.shape[1]):
        cols += [U[L - i:N - i, j] for i in range(1, xlag + 1)]
    return np.column_stack(cols) if cols else np.empty((N - L, 0))


def _check_finite_dataset(ds: Dataset, what: str) -> None:
    for name, arr in list(ds.inputs.items()) + [(ds.output_name, ds.output)]:
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ValueError(f"{what} dataset {ds.name!r}: column {name!r} has a non-finite value "
                             f"({arr[bad[0]]!r}) at row {int(bad[0])}")


# --------------------------------------------------------------------------- network
class _RBFNet(torch.nn.Module):
    """Gaussian RBF layer + linear output on standardised regressors z (…, D) -> standardised ŷ (…,)."""

    def __init__(self, centers: torch.Tensor, log_width: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor,
                 linear: torch.Tensor | None = None):
        super().__init__()
        self.centers = torch.nn.Parameter(centers)       # (C, D)
        self.log_width = torch.nn.Parameter(log_width)   # (C, D)
        self.weight = torch.nn.Parameter(weight)         # (C,)
        self.bias = torch.nn.Parameter(bias)             # ()
        # optional direct linear connection z -> output (D,): extrapolates like an ARX model
        self.linear = None if linear is None else torch.nn.Parameter(linear)

    def sqdist(self, z: torch.Tensor, dims: slice | None = None) -> torch.Tensor:
        """Σ_d ((z_d - c_id)/w_id)² over the columns ``dims`` of the centres; z (…, D') -> (…, C)."""
        c, lw = (self.centers, self.log_width) if dims is None else (self.centers[:, dims], self.log_width[:, dims])
        return (((z.unsqueeze(-2) - c) * torch.exp(-lw)) ** 2).sum(-1)

    def head(self, d2: torch.Tensor) -> torch.Tensor:
        return torch.exp(-d2) @ self.weight + self.bias

    def lin(self, z: torch.Tensor, dims: slice | None = None) -> torch.Tensor | float:
        """Linear part z (…, D') @ linear[dims] -> (…,), or 0.0 without a linear connection."""
        if self.linear is None:
            return 0.0
        return z @ (self.linear if dims is None else self.linear[dims])

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.head(self.sqdist(z)) + self.lin(z)


@dataclass(frozen=True)
class TrainingReport:
    """Outcome of ``RBFPipeline.fit``: ``success`` false when the loss diverged (best parameters kept)."""

    success: bool
    message: str
    epochs_one_step: int
    epochs_free_run: int
    best_epoch: int
    best_heldout: float
    stopped_early: bool
    fit_time_s: float
    threads: int
    device: str


# --------------------------------------------------------------------------- fitted model
class RBFFitted:
    """A fitted RBF-NARX model honouring the ``workbench.pipelines.base.Fitted`` protocol.

    Regressor layout (D = ylag + n_inputs·xlag): y(k-1..k-ylag) then each input
    channel at lags 1..xlag, in ``input_names`` order. ``max_lag = max(ylag, xlag)``.
    """

    def __init__(self, *, input_names: Sequence[str], output_name: str, ylag: int, xlag: int,
                 net: _RBFNet, x_mean: np.ndarray, x_std: np.ndarray, y_mean: float, y_std: float,
                 y_range: tuple[float, float], hyper: Mapping[str, Any] | None = None,
                 device: str | torch.device = "cpu", name: str = "rbf",
                 loss_history: Mapping[str, np.ndarray] | None = None,
                 training: TrainingReport | None = None) -> None:
        self.name = str(name)
        self.input_names: tuple[str, ...] = tuple(input_names)
        self.output_name = str(output_name)
        self.ylag, self.xlag = int(ylag), int(xlag)
        self.max_lag: int = max(self.ylag, self.xlag)
        self.device = torch.device(device) if not isinstance(device, torch.device) else device
        self.net = net.to(self.device)
        self.x_mean = np.asarray(x_mean, dtype=float).copy()
        self.x_std = np.asarray(x_std, dtype=float).copy()
        self.y_mean, self.y_std = float(y_mean), float(y_std)
        self.y_range = (float(y_range[0]), float(y_range[1]))
        self.hyper = dict(hyper or {})
        self.loss_history_: dict[str, np.ndarray] = {k: np.asarray(v) for k, v in (loss_history or {}).items()}
        self.training_ = training
        self._xm = torch.as_tensor(self.x_mean, dtype=DTYPE, device=self.device)
        self._xs = torch.as_tensor(self.x_std, dtype=DTYPE, device=self.device)

    # -- sizes ---------------------------------------------------------------
    @property
    def n_centers(self) -> int:
        return int(self.net.centers.shape[0])

    @property
    def n_regressors(self) -> int:
        return int(self.net.centers.shape[1])

    @property
    def n_parameters(self) -> int:
        return int(sum(p.numel() for p in self.net.parameters()))

    @property
    def fit_time_s_(self) -> float | None:
        return None if self.training_ is None else self.training_.fit_time_s

    def regressor_names(self) -> list[str]:
        names = [f"{self.output_name}(k-{i})" for i in range(1, self.ylag + 1)]
        for u in self.input_names:
            names += [f"{u}(k-{i})" for i in range(1, self.xlag + 1)]
        return names

    # -- evaluation ----------------------------------------------------------
    def _inputs_of(self, ds: Dataset) -> np.ndarray:
        missing = [c for c in self.input_names if c not in ds.inputs]
        if missing:
            raise ValueError(f"dataset {ds.name!r} lacks input channel(s) {missing}; the model uses {list(self.input_names)}")
        if len(ds) <= self.max_lag:
            raise ValueError(f"dataset {ds.name!r} has {len(ds)} samples; the model needs more than {self.max_lag}")
        try:
            return as_input_matrix(ds.inputs, self.input_names) if self.input_names else np.empty((len(ds), 0))
        except ValueError as exc:
            raise ValueError(f"dataset {ds.name!r}: {exc}") from None

    def _t(self, a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.array(a, dtype=float, copy=True), dtype=DTYPE, device=self.device)

    def one_step(self, X: np.ndarray) -> np.ndarray:
        """The one-step map on raw regressor rows ``X`` (n, D) -> ŷ (n,)."""
        with torch.no_grad():
            z = (self._t(np.atleast_2d(X)) - self._xm) / self._xs
            return (self.y_mean + self.y_std * self.net(z)).cpu().numpy()

    def predict_one_step(self, ds: Dataset) -> np.ndarray:
        """One-step-ahead prediction (N,); the first ``max_lag`` samples are the measured output."""
        U = self._inputs_of(ds)
        y = np.asarray(ds.output, dtype=float)
        out = y.copy()
        out[self.max_lag:] = self.one_step(_lagged(y, U, self.ylag, self.xlag))
        return out

    def _input_part(self, U: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Input part of the map for every k, U (B, N, n_in) -> squared distances (B, N, C)
        and linear part (B, N) (rows k < L zero)."""
        B, N, m = U.shape
        L, C = self.max_lag, self.n_centers
        d2 = torch.zeros(B, N, C, dtype=DTYPE, device=U.device)
        li = torch.zeros(B, N, dtype=DTYPE, device=U.device)
        if m == 0:
            return d2, li
        cols = [U[:, L - i:N - i, j] for j in range(m) for i in range(1, self.xlag + 1)]
        Xu = torch.stack(cols, dim=-1)  # (B, N-L, m*xlag)
        zu = (Xu - self._xm[self.ylag:]) / self._xs[self.ylag:]
        d2[:, L:] = self.net.sqdist(zu, slice(self.ylag, None))
        li[:, L:] = self.net.lin(zu, slice(self.ylag, None))
        return d2, li

    def _run(self, part: tuple[torch.Tensor, torch.Tensor], ystd0: torch.Tensor, start: int, stop: int) -> torch.Tensor:
        """Free run in standardised output units from k = start to stop-1.

        ``part`` = (squared input distances (B, N, C), linear input part (B, N)) from
        ``_input_part``; ``ystd0`` (B, ylag) standardised y(start-1..start-ylag)
        (most recent first). Returns standardised ŷ (B, stop-start). Differentiable.
        """
        d2u, liu = part
        ny = self.ylag
        # standardisation of the y regressor columns, in standardised-output units
        a = (self.y_std / self._xs[:ny])
        b = (self.y_mean - self._xm[:ny]) / self._xs[:ny]
        c = self.net.centers[:, :ny]
        iw = torch.exp(-self.net.log_width[:, :ny])
        hist = ystd0
        outs = []
        for k in range(start, stop):
            zy = hist * a + b  # (B, ny)
            dy = (((zy.unsqueeze(-2) - c) * iw) ** 2).sum(-1)  # (B, C)
            v = self.net.head(d2u[:, k] + dy) + liu[:, k] + self.net.lin(zy, slice(0, ny))
            outs.append(v)
            hist = torch.cat([v.unsqueeze(-1), hist[:, :-1]], dim=1) if ny > 1 else v.unsqueeze(-1)
        return torch.stack(outs, dim=1) if outs else ystd0.new_zeros(ystd0.shape[0], 0)

    def _bound(self, y0: np.ndarray, bound: float | None) -> float:
        return float(bound) if bound is not None else 1e6 * max(1.0, float(np.max(np.abs(y0), initial=0.0)))

    def simulate_batch(self, u: np.ndarray, y0: np.ndarray, *, bound: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Free run of B trajectories in torch: ``u`` (B, N, n_in), ``y0`` (B, max_lag) = y(0..L-1).

        Returns ``y`` (B, N) (NaN from the first sample that is non-finite or beyond
        ``bound``, default 1e6·max(1, |y0|)) and ``diverged_at`` (B,) (-1 if bounded).
        """
        u = np.asarray(u, dtype=float)
        y0 = np.asarray(y0, dtype=float)
        m, L = len(self.input_names), self.max_lag
        if u.ndim != 3 or u.shape[2] != m:
            raise ValueError(f"u must have shape (B, N, {m}), got {u.shape}")
        B, N, _ = u.shape
        if y0.shape != (B, L):
            raise ValueError(f"y0 must have shape ({B}, {L}), got {y0.shape}")
        if N <= L:
            raise ValueError(f"too few samples: {N} for a model with lags up to {L}")
        if not np.all(np.isfinite(y0)) or not np.all(np.isfinite(u)):
            raise ValueError("inputs and initial conditions must be finite")
        bnd = self._bound(y0, bound)
        with torch.no_grad():
            d2u = self._input_part(self._t(u))
            ys0 = (self._t(y0[:, ::-1][:, :self.ylag]) - self.y_mean) / self.y_std
            ys = self._run(d2u, ys0, L, N)
            yk = (self.y_mean + self.y_std * ys).cpu().numpy()
        y = np.empty((B, N))
        y[:, :L] = y0
        y[:, L:] = yk
        bad = ~(np.abs(y[:, L:]) <= bnd)
        div = np.where(bad.any(axis=1), L + np.argmax(bad, axis=1), -1)
        for i in np.flatnonzero(div >= 0):
            y[i, div[i]:] = np.nan
        return y, div

    def simulate(self, ds: Dataset, *, bound: float | None = None) -> SimulationResult:
        """Free run on ``ds`` from y(0..max_lag-1) = ``ds.output[:max_lag]``; never raises on divergence."""
        U = self._inputs_of(ds)
        y0 = np.asarray(ds.output[: self.max_lag], dtype=float)
        if not np.all(np.isfinite(y0)):
            raise ValueError(f"dataset {ds.name!r}: initial conditions {ds.output_name}[:{self.max_lag}] must be finite")
        y, div = self.simulate_batch(U[None], y0[None], bound=bound)
        bnd = self._bound(y0, bound)
        if div[0] >= 0:
            at = int(div[0])
            return SimulationResult(y[0], True, at, bnd, f"free run diverged at sample {at} (|y| > {bnd:.3g} or non-finite)")
        return SimulationResult(y[0], False, None, bnd)

    # -- equilibria ----------------------------------------------------------
    def _u_vector(self, u_bar: Mapping[str, float] | Sequence[float]) -> np.ndarray:
        return constant_inputs(self.input_names, u_bar)

    def static_map(self, y_bar: np.ndarray, u_bar: Mapping[str, float] | Sequence[float]) -> np.ndarray:
        """F(ȳ, ū): the one-step map with every output lag ȳ (G,) and inputs held at ū -> (G,)."""
        u = self._u_vector(u_bar)
        return self._static(np.asarray(y_bar, dtype=float).reshape(-1), u)

    def _static(self, yb: np.ndarray, u: np.ndarray) -> np.ndarray:
        X = np.column_stack([np.repeat(yb[:, None], self.ylag, axis=1), np.tile(np.repeat(u, self.xlag), (yb.shape[0], 1))])
        return self.one_step(X)

    def lag_gradient(self, y_bar: float, u_bar: Mapping[str, float] | Sequence[float]) -> np.ndarray:
        """∂y(k)/∂y(k-i), i = 1..ylag, at the steady state (ȳ, ū) by torch autograd, (ylag,)."""
        return self._grad(float(y_bar), self._u_vector(u_bar))

    def _grad(self, yb: float, u: np.ndarray) -> np.ndarray:
        x = np.concatenate([np.full(self.ylag, yb), np.repeat(u, self.xlag)])
        xt = self._t(x).requires_grad_(True)
        out = self.y_mean + self.y_std * self.net((xt - self._xm) / self._xs)
        (g,) = torch.autograd.grad(out, xt)
        return g[: self.ylag].detach().cpu().numpy()

    def equilibria(self, u_bar: Mapping[str, float] | Sequence[float], *, bracket: tuple[float, float] | None = None,
                   margin: float = BRACKET_MARGIN, n_grid: int = 401, xtol: float = 1e-13) -> list[Equilibrium]:
        """Equilibria ȳ = F(ȳ, ū) for constant inputs, via ``workbench.narx.equilibria.fixed_points``.

        ``bracket`` defaults to the training output range [y_min, y_max] widened by
        ``margin``·(y_max - y_min) on each side (an RBF map is bounded, so fixed points
        far outside the data are artefacts of the basis). Stability from the
        companion matrix of the autograd lag gradient.
        """
        u = self._u_vector(u_bar)
        if bracket is None:
            lo, hi = self.y_range
            span = max(hi - lo, 1e-12)
            bracket = (lo - margin * span, hi + margin * span)
        return fixed_points(lambda g: self._static(np.asarray(g, dtype=float), u), bracket,
                            lag_gradient=lambda r: self._grad(float(r), u), n_grid=n_grid, xtol=xtol,
                            u=tuple(u.tolist()))

    # -- presentation, persistence --------------------------------------------
    def describe(self) -> ModelDescription:
        C, D = self.n_centers, self.n_regressors
        regs = ", ".join(self.regressor_names())
        lin = self.net.linear is not None
        text = (f"RBF-NARX: {self.output_name}(k) = {self.output_name}_mean + {self.output_name}_std * "
                f"(sum_i a_i exp(-||(z - c_i)/w_i||^2) + {'l^T z + ' if lin else ''}b), z = standardised [{regs}]; "
                f"{C} Gaussian units on {D} regressors, {self.n_parameters} parameters")
        md = "\n".join([
            "### RBF-NARX (Gaussian radial basis network)",
            "",
            f"- regressors (D = {D}): {', '.join('`' + r + '`' for r in self.regressor_names())}, standardised",
            f"- hidden layer: {C} Gaussian units, φ_i = exp(-‖(z − c_i) ⊘ w_i‖²), learnable centres c (C×D) and widths w (C×D)",
            ("- output: linear layer with bias and a direct linear connection from z, ŷ = μ_y + σ_y (aᵀφ + lᵀz + b)"
             if lin else "- output: linear layer with bias, ŷ = μ_y + σ_y (aᵀφ + b)"),
            f"- parameters: {self.n_parameters} (centres {C * D}, widths {C * D}, weights {C}, bias 1"
            + (f", linear {D})" if lin else ")"),
            "",
            "Reference: Du, Lam & Zhang (2006), RBF networks for MR dampers.",
        ])
        details: dict[str, Any] = {"n_centers": C, "n_regressors": D, "regressors": self.regressor_names(),
                                   "ylag": self.ylag, "xlag": self.xlag, "hyper": dict(self.hyper)}
        if self.training_ is not None:
            details["training"] = dict(self.training_.__dict__)
        return ModelDescription(kind=MODEL_KIND, n_parameters=self.n_parameters, n_terms=C, text=text,
                                markdown=md, details=details)

    def to_dict(self, *, include_parameters: bool = False) -> dict[str, Any]:
        """JSON-able description: kind/version, hyper-parameters, scalers, training summary.

        With ``include_parameters`` the network parameters are added as nested lists
        (the state dict itself is saved by :meth:`save`).
        """
        d: dict[str, Any] = {
            "kind": MODEL_KIND, "version": MODEL_VERSION, "name": self.name,
            "input_names": list(self.input_names), "output_name": self.output_name,
            "ylag": self.ylag, "xlag": self.xlag, "n_centers": self.n_centers, "n_regressors": self.n_regressors,
            "n_parameters": self.n_parameters, "regressors": self.regressor_names(),
            "x_mean": self.x_mean.tolist(), "x_std": self.x_std.tolist(), "y_mean": self.y_mean, "y_std": self.y_std,
            "y_range": list(self.y_range), "hyper": dict(self.hyper),
            "training": None if self.training_ is None else dict(self.training_.__dict__),
            "loss_history": {k: np.asarray(v).tolist() for k, v in self.loss_history_.items()},
        }
        if include_parameters:
            d["parameters"] = {k: v.detach().cpu().numpy().tolist() for k, v in self.net.state_dict().items()}
        return d

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The network parameters (CPU copies): centers (C, D), log_width (C, D), weight (C,), bias ()."""
        return {k: v.detach().cpu().clone() for k, v in self.net.state_dict().items()}

    def save(self, path_prefix: str | Path) -> tuple[Path, Path]:
        """Write ``<prefix>.json`` (``to_dict``) and ``<prefix>.pt`` (``torch.save`` of the state dict)."""
        p = Path(path_prefix)
        pj, pt = p.with_name(p.name + ".json"), p.with_name(p.name + ".pt")
        pj.write_text(json.dumps(self.to_dict(), indent=1))
        torch.save(self.state_dict(), pt)
        return pj, pt

    @classmethod
    def load(cls, path_prefix: str | Path, *, device: str = "cpu") -> "RBFFitted":
        """Read a model written by :meth:`save` (``torch.load(..., weights_only=True)``)."""
        p = Path(path_prefix)
        d = json.loads(p.with_name(p.name + ".json").read_text())
        pt = p.with_name(p.name + ".pt")
        if not pt.is_file():
            raise FileNotFoundError(f"RBF state file {pt} does not exist")
        try:
            state = torch.load(pt, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - the weights-only unpickler raises many types on bad files
            raise ValueError(f"{pt}: not an RBF state file ({type(exc).__name__}: {exc})") from None
        return cls.from_dict(d, state, device=device)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], state: Mapping[str, Any] | None = None, *,
                  device: str = "cpu") -> "RBFFitted":
        """Rebuild from ``to_dict`` output and a state dict (or ``d["parameters"]``)."""
        check_document(d, MODEL_KIND, MODEL_VERSION)
        if state is None:
            if "parameters" not in d:
                raise ValueError(f"{MODEL_KIND} document has no parameters and no state dict was given")
            state = d["parameters"]
        try:
            t = {k: torch.as_tensor(np.asarray(state[k], dtype=float), dtype=DTYPE)
                 for k in ("centers", "log_width", "weight", "bias")}
            lin = torch.as_tensor(np.asarray(state["linear"], dtype=float), dtype=DTYPE) if "linear" in state else None
            net = _RBFNet(t["centers"], t["log_width"], t["weight"], t["bias"], lin)
            tr = d.get("training")
            return cls(input_names=d["input_names"], output_name=d["output_name"], ylag=d["ylag"], xlag=d["xlag"],
                       net=net, x_mean=np.asarray(d["x_mean"]), x_std=np.asarray(d["x_std"]), y_mean=d["y_mean"],
                       y_std=d["y_std"], y_range=tuple(d["y_range"]), hyper=d.get("hyper"),
                       device=resolve_device(device), name=d.get("name", "rbf"),
                       loss_history={k: np.asarray(v) for k, v in d.get("loss_history", {}).items()},
                       training=TrainingReport(**tr) if tr else None)
        except KeyError as exc:
            raise ValueError(f"{MODEL_KIND} document or state dict lacks key {exc.args[0]!r}") from None

    def __repr__(self) -> str:
        return (f"RBFFitted(centers={self.n_centers}, regressors={self.regressor_names()}, "
                f"parameters={self.n_parameters})")


# --------------------------------------------------------------------------- pipeline
class RBFPipeline:
    """RBF-NARX pipeline: ``fit(train: Dataset) -> RBFFitted`` (Du, Lam & Zhang 2006).

    ``__init__`` stores plain parameters only (mirrored by the Hydra config
    ``_target_: workbench.pipelines.rbf.RBFPipeline``); ``fit`` validates them.

    Args:
        ylag, xlag: output / input lags (regressors y(k-1..k-ylag), u_j(k-1..k-xlag)).
        n_centers: Gaussian units C. epochs: max teacher-forced epochs (Adam, lr ``lr``,
            minibatches of ``batch_size`` rows). width_init: initial widths in standardised units.
        free_run_epochs: max free-run fine-tuning epochs (0: none), over windows of
            ``window`` samples tiling the training part (random offset per epoch),
            back-propagating through ``tbptt`` steps at a time; lr ``free_run_lr`` (None: ``lr``/3).
        validation_fraction: held-out tail of the record for early stopping (one-step
            MSE in phase 1, free-run MSE in phase 2), with ``patience`` epochs.
        ridge: ridge of the initial least-squares output layer.
        seed: all randomness (k-means++, shuffling, offsets). device: ``cpu``, ``cuda``, ``auto``.
        log_every: INFO line on ``workbench.rbf`` every this many epochs (0: none).
        linear: add a direct linear connection z -> output (D parameters); it lets the
            model extrapolate like an ARX model outside the training range (Gaussian
            units decay to zero there). ``False`` gives the plain RBF network.
        num_threads: torch intra-op threads during ``fit`` (scoped, restored after);
            1 by default because the tensors are tiny and extra threads only add
            synchronisation cost; ``None`` keeps torch's setting.
    """

    def __init__(self, name: str = "rbf", ylag: int = 1, xlag: int = 1, n_centers: int = 40, epochs: int = 600,
                 lr: float = 0.003, batch_size: int = 64, width_init: float = 2.0, free_run_epochs: int = 200,
                 window: int = 150, tbptt: int = 50, validation_fraction: float = 0.2, patience: int = 80,
                 seed: int = 0, device: str = "cpu", log_every: int = 25, free_run_lr: float | None = 0.001,
                 ridge: float = 1e-6, linear: bool = True, num_threads: int | None = 1) -> None:
        self.name = name
        self.ylag = ylag
        self.xlag = xlag
        self.n_centers = n_centers
        self.epochs = epochs
        self.lr = lr
        self.batch_size = batch_size
        self.width_init = width_init
        self.free_run_epochs = free_run_epochs
        self.window = window
        self.tbptt = tbptt
        self.validation_fraction = validation_fraction
        self.patience = patience
        self.seed = seed
        self.device = device
        self.log_every = log_every
        self.free_run_lr = free_run_lr
        self.ridge = ridge
        self.linear = linear
        self.num_threads = num_threads

    def get_params(self) -> dict[str, Any]:
        return constructor_params(self)

    def _validated(self) -> dict[str, Any]:
        p: dict[str, Any] = {}
        p["ylag"] = _int_param(self.ylag, "ylag", 1)
        p["xlag"] = _int_param(self.xlag, "xlag", 1)
        p["n_centers"] = _int_param(self.n_centers, "n_centers", 1)
        p["epochs"] = _int_param(self.epochs, "epochs", 1)
        p["free_run_epochs"] = _int_param(self.free_run_epochs, "free_run_epochs", 0)
        p["batch_size"] = _int_param(self.batch_size, "batch_size", 1)
        p["window"] = _int_param(self.window, "window", 1)
        p["tbptt"] = _int_param(self.tbptt, "tbptt", 1)
        p["patience"] = _int_param(self.patience, "patience", 1)
        p["log_every"] = _int_param(self.log_every, "log_every", 0)
        p["seed"] = _int_param(self.seed, "seed", 0)
        p["lr"] = _float_param(self.lr, "lr")
        p["free_run_lr"] = p["lr"] / 3.0 if self.free_run_lr is None else _float_param(self.free_run_lr, "free_run_lr")
        p["width_init"] = _float_param(self.width_init, "width_init")
        p["ridge"] = _float_param(self.ridge, "ridge", positive=False)
        if p["ridge"] < 0:
            raise ValueError(f"ridge must be >= 0, got {self.ridge!r}")
        vf = _float_param(self.validation_fraction, "validation_fraction", positive=False)
        if not 0.0 <= vf < 1.0:
            raise ValueError(f"validation_fraction must be in [0, 1), got {self.validation_fraction!r}")
        p["validation_fraction"] = vf
        if not isinstance(self.linear, (bool, np.bool_)):
            raise ValueError(f"linear must be True or False, got {self.linear!r}")
        p["linear"] = bool(self.linear)
        p["num_threads"] = None if self.num_threads is None else _int_param(self.num_threads, "num_threads", 1)
        p["device"] = resolve_device(self.device)
        return p

    def fit(self, train: Dataset) -> RBFFitted:
        """Fit on ``train`` (the identification record); returns an :class:`RBFFitted`.

        Raises ValueError for bad hyper-parameters, NaN in the data (naming the
        column and row) or an empty training window. A diverging loss does not
        raise: training stops, the best parameters are kept and
        ``fitted.training_.success`` is False with the reason in ``message``.
        """
        p = self._validated()
        if not isinstance(train, Dataset):
            raise ValueError(f"train must be a workbench.data.Dataset, got {type(train).__name__}")
        _check_finite_dataset(train, "training")
        t0 = time.perf_counter()
        threads = torch.get_num_threads()
        try:
            if p["num_threads"] is not None:
                torch.set_num_threads(p["num_threads"])
            with _deterministic(p["seed"]):
                fitted = self._fit(train, p, t0)
        finally:
            torch.set_num_threads(threads)
        return fitted

    # ---------------------------------------------------------------- training
    def _fit(self, train: Dataset, p: dict[str, Any], t0: float) -> RBFFitted:
        dev: torch.device = p["device"]
        ylag, xlag = p["ylag"], p["xlag"]
        L = max(ylag, xlag)
        y = np.asarray(train.output, dtype=float)
        U = train.input_matrix if train.input_names else np.empty((len(train), 0))
        N = y.shape[0]
        n_hold = int(round(p["validation_fraction"] * N))
        split = N - n_hold  # rows k < split train, k >= split held out
        if split - L < 1:
            raise ValueError(f"empty training window: {N} samples, max lag {L}, held-out tail {n_hold} "
                             f"(validation_fraction={p['validation_fraction']}) leave no training sample")
        if n_hold > 0 and n_hold < 2:
            n_hold, split = 0, N
        X = _lagged(y, U, ylag, xlag)  # rows k = L..N-1
        T = y[L:]
        Xtr, Ttr = X[: split - L], T[: split - L]
        if Xtr.shape[0] < p["n_centers"]:
            raise ValueError(f"n_centers={p['n_centers']} exceeds the {Xtr.shape[0]} training regressors")
        x_mean, x_std = Xtr.mean(axis=0), Xtr.std(axis=0)
        x_std = np.where(x_std > 0, x_std, 1.0)  # constant column: unit scale
        y_mean, y_std = float(Ttr.mean()), float(Ttr.std())
        y_std = y_std if y_std > 0 else 1.0
        Z = (X - x_mean) / x_std
        Ts = (T - y_mean) / y_std

        # initialisation: k-means++ centres, constant widths, ridge output layer
        C0 = kmeans(Z[: split - L], p["n_centers"], seed=p["seed"])
        lw0 = np.full_like(C0, math.log(p["width_init"]))
        Phi = np.exp(-np.sum(((Z[: split - L, None, :] - C0[None]) / p["width_init"]) ** 2, axis=2))
        C = p["n_centers"]
        A = np.column_stack([Phi] + ([Z[: split - L]] if p["linear"] else []) + [np.ones(Phi.shape[0])])
        reg = p["ridge"] * max(1.0, float(np.trace(A.T @ A)) / A.shape[1]) * np.eye(A.shape[1])
        reg[-1, -1] = 0.0
        sol = np.linalg.solve(A.T @ A + reg, A.T @ Ts[: split - L])
        tt = lambda a: torch.as_tensor(np.array(a, dtype=float, copy=True), dtype=DTYPE, device=dev)  # noqa: E731
        net = _RBFNet(tt(C0), tt(lw0), tt(sol[:C]), tt(sol[-1]), tt(sol[C:-1]) if p["linear"] else None)
        fitted = RBFFitted(input_names=train.input_names, output_name=train.output_name, ylag=ylag, xlag=xlag,
                           net=net, x_mean=x_mean, x_std=x_std, y_mean=y_mean, y_std=y_std,
                           y_range=(float(y.min()), float(y.max())), hyper={**self.get_params(), "device": str(dev)},
                           device=dev, name=self.name)

        Zt, Tt = tt(Z), tt(Ts)
        Ztr, Ttr_t = Zt[: split - L], Tt[: split - L]
        Zho, Tho = Zt[split - L:], Tt[split - L:]
        gen = torch.Generator(device="cpu").manual_seed(p["seed"])
        hist: dict[str, list[float]] = {"epoch": [], "phase": [], "train": [], "heldout": []}
        state = {"best": math.inf, "best_state": copy.deepcopy(net.state_dict()), "best_epoch": 0, "epoch": 0}
        message, success, stopped_early = "", True, False

        def record(phase: int, tr: float, ho: float) -> None:
            state["epoch"] += 1
            e = state["epoch"]
            hist["epoch"].append(e)
            hist["phase"].append(phase)
            hist["train"].append(tr)
            hist["heldout"].append(ho)
            if p["log_every"] and (e % p["log_every"] == 0):
                logger.info("rbf epoch %d (%s): train loss %.6g, held-out loss %.6g", e,
                            "one-step" if phase == 0 else "free-run", tr, ho)

        counter = {"since": 0}

        def patience_exhausted(loss: float) -> bool:
            """Keep the best parameters so far; True once ``patience`` epochs brought no improvement."""
            if loss < state["best"]:
                state.update(best=loss, best_state=copy.deepcopy(net.state_dict()), best_epoch=state["epoch"])
                counter["since"] = 0
                return False
            counter["since"] += 1
            return counter["since"] >= p["patience"]

        # ---- phase 1: teacher-forced one-step MSE
        opt = torch.optim.Adam(net.parameters(), lr=p["lr"])
        n_tr = Ztr.shape[0]
        ep1 = 0
        for ep in range(p["epochs"]):
            ep1 += 1
            perm = torch.randperm(n_tr, generator=gen).to(dev)
            tot, bad = 0.0, False
            for s in range(0, n_tr, p["batch_size"]):
                idx = perm[s:s + p["batch_size"]]
                opt.zero_grad(set_to_none=True)
                loss = _mse(net(Ztr[idx]), Ttr_t[idx])
                lv = float(loss.detach())
                if not math.isfinite(lv) or lv > DIVERGENCE_LOSS:
                    bad = True
                    break
                loss.backward()
                opt.step()
                tot += lv * idx.shape[0]
            if not bad:
                with torch.no_grad():
                    tr_loss = float(_mse(net(Ztr), Ttr_t))
                    ho_loss = float(_mse(net(Zho), Tho)) if n_hold else tr_loss
                bad = not (math.isfinite(tr_loss) and math.isfinite(ho_loss)) or tr_loss > DIVERGENCE_LOSS
            if bad:
                success = False
                message = (f"one-step training loss diverged (non-finite or > {DIVERGENCE_LOSS:g}) in epoch "
                           f"{state['epoch'] + 1}; kept the best parameters (epoch {state['best_epoch']})")
                logger.warning("rbf: %s", message)
                break
            record(0, tr_loss, ho_loss)
            if patience_exhausted(ho_loss):
                stopped_early = True
                break
        net.load_state_dict(state["best_state"])

        # ---- phase 2: free-run fine-tuning with truncated BPTT
        ep2 = 0
        if success and p["free_run_epochs"] > 0:
            Ut = tt(U)[None]  # (1, N, m)
            ys_all = tt((y - y_mean) / y_std)

            def heldout_free_run() -> float:
                with torch.no_grad():
                    if n_hold:
                        d2u = fitted._input_part(Ut)
                        h0 = ys_all[split - ylag:split].flip(0)[None]
                        out = fitted._run(d2u, h0, split, N)
                        return float(_mse(out[0], ys_all[split:]))
                    return math.nan

            ho0 = heldout_free_run()
            if n_hold:
                state.update(best=ho0 if math.isfinite(ho0) else math.inf,
                             best_state=copy.deepcopy(net.state_dict()))
            opt = torch.optim.Adam(net.parameters(), lr=p["free_run_lr"])
            W = min(p["window"], split - L)
            counter["since"] = 0
            for ep in range(p["free_run_epochs"]):
                ep2 += 1
                off = int(torch.randint(0, W, (1,), generator=gen)) if split - L > W else 0
                starts = list(range(L + off, split - W + 1, W)) or [L]
                starts_t = torch.as_tensor(starts, device=dev)
                # windows of inputs with their lag history: samples start-L .. start+W-1
                idx = starts_t[:, None] + torch.arange(-L, W, device=dev)[None]
                Uw = Ut[0][idx]  # (B, L+W, m)
                Yw = ys_all[idx]  # (B, L+W)
                hist_y = Yw[:, :L].flip(1)[:, :ylag]
                tot, cnt, bad = 0.0, 0, False
                for s in range(L, L + W, p["tbptt"]):
                    e_ = min(s + p["tbptt"], L + W)
                    opt.zero_grad(set_to_none=True)
                    d2u = fitted._input_part(Uw)
                    out = fitted._run(d2u, hist_y, s, e_)
                    loss = _mse(out, Yw[:, s:e_])
                    lv = float(loss.detach())
                    if not math.isfinite(lv) or lv > DIVERGENCE_LOSS:
                        bad = True
                        break
                    loss.backward()
                    opt.step()
                    tot += lv * (e_ - s)
                    cnt += e_ - s
                    with torch.no_grad():
                        full = torch.cat([out.detach().flip(1), hist_y], dim=1)
                        hist_y = full[:, :ylag]
                ho_loss = heldout_free_run() if not bad else math.nan
                if not bad and n_hold and not math.isfinite(ho_loss):
                    bad = True
                if bad:
                    success = False
                    message = (f"free-run training loss diverged (non-finite or > {DIVERGENCE_LOSS:g}) in epoch "
                               f"{state['epoch'] + 1}; kept the best parameters (epoch {state['best_epoch']})")
                    logger.warning("rbf: %s", message)
                    break
                tr_loss = tot / max(cnt, 1)
                record(1, tr_loss, ho_loss)
                if patience_exhausted(ho_loss if n_hold else tr_loss):
                    stopped_early = True
                    break
            net.load_state_dict(state["best_state"])

        fit_time = time.perf_counter() - t0
        if success:
            message = (f"trained {ep1} one-step + {ep2} free-run epochs; best held-out loss "
                       f"{state['best']:.6g} at epoch {state['best_epoch']}")
        logger.info("rbf: %s (%.2f s)", message, fit_time)
        fitted.loss_history_ = {"epoch": np.asarray(hist["epoch"], dtype=int),
                                "phase": np.asarray(hist["phase"], dtype=int),
                                "train": np.asarray(hist["train"], dtype=float),
                                "heldout": np.asarray(hist["heldout"], dtype=float)}
        fitted.training_ = TrainingReport(success=success, message=message, epochs_one_step=ep1,
                                          epochs_free_run=ep2, best_epoch=int(state["best_epoch"]),
                                          best_heldout=float(state["best"]), stopped_early=stopped_early,
                                          fit_time_s=float(fit_time), threads=int(torch.get_num_threads()),
                                          device=str(dev))
        return fitted
