"""The fitted RBF-NARX model: one-step map, free run, equilibria, description and persistence.

(Longer than most modules: persistence validates every field it reads — shapes, scalers, channels,
checksum — next to the model it rebuilds.)

One-step map (Du, Lam & Zhang 2006 used RBF networks for this MR damper)::

    x(k)  = [y(k-1..k-ylag), u_1(k-1..k-xlag_1), ..., u_m(k-1..k-xlag_m)]  (D,)
    z     = (x - x_mean) / x_std                                          standardised
    φ_i   = exp(-Σ_d ((z_d - c_id) / w_id)²),  i = 1..C                   Gaussian units
    ŷ(k)  = y_mean + y_std · (Σ_i a_i φ_i + lᵀz + b)                     linear layer, skip connection, bias

Everything runs in float64. Training lives in :mod:`workbench.rbf.training`.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from workbench.core.dataset import Dataset
from workbench.core.files import read_input_bytes
from workbench.core.io import MAX_JSON_BYTES, document_checksum, read_json, run_metadata, write_checked_json
from workbench.core.results import ModelDescription, SimulationResult, TrainingReport
from workbench.core.scales import ChannelScales, measured_output, model_units_output, record_inputs
from workbench.core.threads import blas_threads
from workbench.core.validation import (
    check_bound,
    check_model_lag,
    cut_at_divergence,
    integer,
    json_numbers,
    simulation_bound,
)
from workbench.narx.equilibria import (
    Equilibrium,
    constant_input_rows,
    constant_inputs,
    equilibria_rescaled,
    fixed_points_many,
)
from workbench.narx.prediction import check_steps, k_step_ahead_horizons
from workbench.narx.steps import SelectionSteps
from workbench.rbf.device import resolve_device
from workbench.rbf.network import DTYPE, RBFNet, input_lags, lagged_regressors
from workbench.rbf.recursion import free_run

MODEL_KIND = "RBFNARX"
MODEL_VERSION = 2
#: rows per block of the one-step map (:meth:`RBFFitted.one_step`)
ROW_BLOCK = 2048
#: default widening of the training output range for the equilibrium bracket (fraction of the span, each side)
BRACKET_MARGIN = 0.5


def _plain(v: Any) -> Any:
    if isinstance(v, (np.ndarray, np.generic)):
        return v.tolist()
    raise TypeError(f"{type(v).__name__} is not JSON-serialisable")


def _array(value: Any, name: str) -> np.ndarray:
    """A finite float64 array from a document or state-dict entry; ValueError naming ``name`` (a document's
    strings or bools among the numbers are refused, not converted)."""
    if isinstance(value, (list, tuple)):
        try:
            json_numbers(value, name)
        except ValueError:
            raise ValueError(f"{name} is not an array of numbers") from None
    try:
        a = (
            value.detach().cpu().numpy().astype(float)
            if isinstance(value, torch.Tensor)
            else np.asarray(value, dtype=float)
        )
    except (TypeError, ValueError):
        raise ValueError(f"{name} is not an array of numbers") from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} holds non-finite values")
    return a


def _scalar(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


class RBFFitted:
    """A fitted RBF-NARX model honouring the ``Fitted`` protocol (docs/design.md, contracts).

    Regressor layout (D = ylag + Σ_j xlag_j): y(k-1..k-ylag) then each input channel j at lags
    1..xlag_j, in ``input_names`` order; ``xlag`` is one int for every input or one per input.
    ``max_lag = max(ylag, max_j xlag_j)``.
    """

    #: the model document's ``kind`` (what ``workbench.control.inverse.inverse_for`` dispatches on)
    kind = MODEL_KIND

    def __init__(
        self,
        *,
        input_names: Sequence[str],
        output_name: str,
        ylag: int,
        xlag: int | Sequence[int],
        net: RBFNet,
        x_mean: np.ndarray,
        x_std: np.ndarray,
        y_mean: float,
        y_std: float,
        y_range: tuple[float, float],
        hyper: Mapping[str, Any] | None = None,
        device: str | torch.device = "cpu",
        name: str = "rbf",
        loss_history: Mapping[str, np.ndarray] | None = None,
        training: TrainingReport | None = None,
        scales: ChannelScales | None = None,
    ) -> None:
        self.name = str(name)
        self.input_names: tuple[str, ...] = tuple(input_names)
        self.output_name = str(output_name)
        self.ylag = int(ylag)
        self.xlags: tuple[int, ...] = input_lags(xlag, len(self.input_names))
        self.xlag: int | list[int] = int(xlag) if isinstance(xlag, (int, np.integer)) else list(self.xlags)
        self.max_lag: int = max((self.ylag, *self.xlags))
        self.device = torch.device(device) if not isinstance(device, torch.device) else device
        self.net = net.to(self.device)
        self.x_mean = np.asarray(x_mean, dtype=float).copy()
        self.x_std = np.asarray(x_std, dtype=float).copy()
        self.y_mean, self.y_std = float(y_mean), float(y_std)
        self.y_range = (float(y_range[0]), float(y_range[1]))
        self.hyper = dict(hyper or {})
        self.loss_history_: dict[str, np.ndarray] = {k: np.asarray(v) for k, v in (loss_history or {}).items()}
        self.training_ = training
        self.steps = SelectionSteps()  # no structure selection: the architecture is fixed by the hyper-parameters
        self._xm = torch.as_tensor(self.x_mean, dtype=DTYPE, device=self.device)
        self._xs = torch.as_tensor(self.x_std, dtype=DTYPE, device=self.device)
        self.scales = scales if scales is not None else ChannelScales.identity(self.input_names, self.output_name)

    def record_identification(self, train: Dataset) -> None:
        """Keep the identification record's channel units and scales (called by the pipeline's ``fit``)."""
        self.scales = ChannelScales.from_dataset(train)

    # -- sizes ---------------------------------------------------------------
    @property
    def n_centers(self) -> int:
        """The number C of Gaussian units."""
        return int(self.net.centers.shape[0])

    @property
    def n_regressors(self) -> int:
        """The number D of regressors: ylag output lags plus each input's lags (:meth:`regressor_names`)."""
        return int(self.net.centers.shape[1])

    @property
    def n_parameters(self) -> int:
        """The network's trainable parameters: centres and widths (C, D), weights (C,), bias and the
        optional linear connection (D,).
        """
        return int(sum(p.numel() for p in self.net.parameters()))

    @property
    def fit_time_s_(self) -> float | None:
        """Wall time of the fit in seconds (None for a model that was not trained here, e.g. one loaded)."""
        return None if self.training_ is None else self.training_.fit_time_s

    def regressor_names(self) -> list[str]:
        """The regressors in the network's column order, e.g. ``["F(k-1)", "F(k-2)", "v(k-1)"]``: the
        output's lags 1..ylag, then each input's lags 1..xlag.
        """
        names = [f"{self.output_name}(k-{i})" for i in range(1, self.ylag + 1)]
        for u, xl in zip(self.input_names, self.xlags):
            names += [f"{u}(k-{i})" for i in range(1, xl + 1)]
        return names

    # -- evaluation ----------------------------------------------------------
    def _t(self, a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.array(a, dtype=float, copy=True), dtype=DTYPE, device=self.device)

    def one_step(self, X: np.ndarray) -> np.ndarray:
        """The one-step map on raw regressor rows ``X`` (n, D) -> ŷ (n,), in blocks of :data:`ROW_BLOCK`
        rows (the (n, C) distance and activation arrays of a block stay in cache: 2.5x faster at n = 10⁴
        than one pass, bit-identical since every row is computed alone)."""
        X = np.atleast_2d(X)
        with torch.no_grad():
            out = [self._one_step_block(X[i : i + ROW_BLOCK]) for i in range(0, X.shape[0], ROW_BLOCK)]
        if len(out) == 1:
            return out[0]
        return np.concatenate(out) if out else np.empty(0)

    def _one_step_block(self, X: np.ndarray) -> np.ndarray:
        z = (self._t(X) - self._xm) / self._xs
        return (self.y_mean + self.y_std * self.net(z)).cpu().numpy()

    def predict_one_step(self, data: Any, y: Any = None, *, scaled: bool | None = None) -> np.ndarray:
        """One-step-ahead prediction (N,) from the inputs of ``data`` and the measured output ``y`` (a
        Dataset's own by default); the first ``max_lag`` samples are the measured output. Physical values
        unless ``scaled=True`` or a scaled Dataset (as :meth:`simulate`)."""
        native, U = self._model_inputs(data, scaled)
        ym = self._measured(data, y, native, U.shape[0])
        out = ym.copy()
        with blas_threads():
            out[self.max_lag :] = self.one_step(lagged_regressors(ym, U, self.ylag, self.xlags))
        return out if native else self.scales.physical(out)

    def _measured(self, data: Any, y: Any, native: bool, n: int) -> np.ndarray:
        """The measured output (``y``, or a Dataset's own) in model units, (n,); ValueError naming ``y``."""
        return measured_output(self.scales, data, y, native, n)

    def _model_inputs(self, data: Any, scaled: bool | None) -> tuple[bool, np.ndarray]:
        """(whether ``data`` is in model units, its inputs in model units); ValueError for too few samples or a
        missing channel (:func:`~workbench.core.scales.record_inputs`)."""
        return record_inputs(self.scales, data, scaled, len(self.input_names), self.max_lag)

    def predict(
        self,
        data: Any,
        steps: int | float | None = 1,
        *,
        y: Any = None,
        bound: float | None = None,
        scaled: bool | None = None,
    ) -> np.ndarray:
        """k-step-ahead prediction (N,) (:mod:`workbench.narx.prediction`): 1 = :meth:`predict_one_step`,
        None / inf / ≥ N − max_lag = :meth:`simulate`; in between the one-step map on all start points at once.
        ``data``/``y`` and units as in :meth:`predict_one_step` (``bound`` in the units of the data)."""
        native, U = self._model_inputs(data, scaled)
        ym = self._measured(data, y, native, U.shape[0])
        s = 1.0 if native else self.scales.output_scale
        k = check_steps(steps, len(ym), self.max_lag)
        if k is None:
            return (
                self.simulate(
                    U, ym[: self.max_lag], bound=None if bound is None else check_bound(bound) / s, scaled=True
                ).y
                * s
            )
        if k == 1:
            return self.predict_one_step(U, ym, scaled=True) * s
        return self._horizons(U, ym, (k,), None if bound is None else check_bound(bound) / s)[k] * s

    def predict_horizons(
        self,
        data: Any,
        horizons: Sequence[int],
        *,
        y: Any = None,
        bound: float | None = None,
        scaled: bool | None = None,
    ) -> dict[int, np.ndarray]:
        """{k: k-step-ahead prediction (N,)} for several horizons 1 ≤ k < N − max_lag from one recursion of
        max(k) network evaluations (:func:`~workbench.narx.prediction.k_step_ahead_horizons`); ``data``, ``y``,
        ``bound`` and units as :meth:`predict`."""
        native, U = self._model_inputs(data, scaled)
        ym = self._measured(data, y, native, U.shape[0])
        s = 1.0 if native else self.scales.output_scale
        out = self._horizons(U, ym, horizons, None if bound is None else check_bound(bound) / s)
        return {k: v * s for k, v in out.items()}

    def _horizons(
        self, U: np.ndarray, ym: np.ndarray, horizons: Sequence[int], bound: float | None
    ) -> dict[int, np.ndarray]:
        """:meth:`predict_horizons` on a record in model units (``bound`` too)."""
        X = lagged_regressors(ym, U, self.ylag, self.xlags)  # rows t = L..N-1, the first ylag columns y(t-i)

        def step(j: int, lagged: list[np.ndarray]) -> np.ndarray:
            Xj = X[j:].copy()
            if self.ylag:
                Xj[:, : self.ylag] = np.column_stack(lagged)
            return self.one_step(Xj)

        bnd = simulation_bound(ym[: self.max_lag], bound)
        with blas_threads():
            return k_step_ahead_horizons(step, ym, self.max_lag, self.ylag, horizons, bnd)

    def polynomial(self) -> None:
        """No polynomial form (the Fitted protocol's hook for parameter-covariance analyses)."""
        return None

    def one_step_residuals(self, data: Any, y: Any = None, *, scaled: bool | None = None) -> dict[str, np.ndarray]:
        """{"one-step": y − ŷ (N − max_lag,)}: the residuals the correlation tests read (units of the data)."""
        native, U = self._model_inputs(data, scaled)
        ym = self._measured(data, y, native, U.shape[0])
        r = (ym - self.predict_one_step(U, ym, scaled=True))[self.max_lag :]
        return {"one-step": r if native else self.scales.physical(r)}

    def _input_part(self, U: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Input part of the map for every k, U (B, N, n_in) -> squared distances (B, N, C)
        and linear part (B, N) (rows k < L zero)."""
        B, N, m = U.shape
        L, C = self.max_lag, self.n_centers
        d2 = torch.zeros(B, N, C, dtype=DTYPE, device=U.device)
        li = torch.zeros(B, N, dtype=DTYPE, device=U.device)
        if m == 0:
            return d2, li
        cols = [U[:, L - i : N - i, j] for j, xl in enumerate(self.xlags) for i in range(1, xl + 1)]
        Xu = torch.stack(cols, dim=-1)  # (B, N-L, m*xlag)
        zu = (Xu - self._xm[self.ylag :]) / self._xs[self.ylag :]
        d2[:, L:] = self.net.sqdist(zu, slice(self.ylag, None))
        li[:, L:] = self.net.lin(zu, slice(self.ylag, None))
        return d2, li

    def standardised_free_run(self, U: torch.Tensor, ystd0: torch.Tensor, start: int, stop: int) -> torch.Tensor:
        """The network's free run in standardised output units from k = ``start`` to ``stop`` - 1, differentiable
        in the network's parameters (the free-run training phase's loss and its held-out score,
        :mod:`workbench.rbf.training`, run it in batches of windows).

        Parameters
        ----------
        U : torch.Tensor
            Inputs (B, N, n_in) in the model's units (those :meth:`simulate_batch` takes), on the network's
            device and dtype.
        ystd0 : torch.Tensor
            (B, ylag) standardised outputs y(start - 1), ..., y(start - ylag), most recent first.
        start, stop : int
            The samples run, ``max_lag <= start``, ``stop <= N``.

        Returns
        -------
        torch.Tensor
            The standardised ŷ (B, stop - start) (empty where ``stop <= start``).
        """
        return self._run(self._input_part(U), ystd0, start, stop)

    def _run(self, part: tuple[torch.Tensor, torch.Tensor], ystd0: torch.Tensor, start: int, stop: int) -> torch.Tensor:
        """Free run in standardised output units from k = start to stop-1 (:meth:`standardised_free_run`).

        ``part`` = (squared input distances (B, N, C), linear input part (B, N)) from
        ``_input_part``; ``ystd0`` (B, ylag) standardised y(start-1..start-ylag)
        (most recent first). Returns standardised ŷ (B, stop-start). Differentiable.

        The output-lag part of the squared distances is the quadratic form of
        :meth:`RBFNet.quadratic_form` (A, Bq (ylag, C), evaluated at the fed-back outputs each step);
        everything that does not depend on the fed-back output is computed for all steps at once in torch,
        and the recursion itself is one compiled, differentiable operation
        (:func:`workbench.rbf.recursion.free_run`, numba forward and adjoint kernels).
        """
        d2u, liu = part
        ny = self.ylag
        if stop <= start:
            return ystd0.new_zeros(ystd0.shape[0], 0)
        # standardisation of the y regressor columns, in standardised-output units (constants)
        a = self.y_std / self._xs[:ny]
        b = (self.y_mean - self._xm[:ny]) / self._xs[:ny]
        A, Bq, c0 = self.net.quadratic_form(slice(0, ny))
        base = d2u[:, start:stop] + c0  # (B, n, C)
        off = liu[:, start:stop] + self.net.bias  # (B, n)
        ly = None if self.net.linear is None else self.net.linear[:ny]
        return free_run(base, A, Bq, self.net.weight, off, ly, ystd0, a, b)

    def simulate_batch(
        self, u: np.ndarray, y0: np.ndarray, *, bound: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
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
        bnd = simulation_bound(y0, bound)
        with torch.no_grad():
            ys0 = (self._t(y0[:, ::-1][:, : self.ylag]) - self.y_mean) / self.y_std
            ys = self.standardised_free_run(self._t(u), ys0, L, N)
            yk = (self.y_mean + self.y_std * ys).cpu().numpy()
        y = np.empty((B, N))
        y[:, :L] = y0
        y[:, L:] = yk
        return y, cut_at_divergence(y, L, bnd)

    def simulate(
        self, data: Any, y0: Any = None, *, bound: float | None = None, scaled: bool | None = None
    ) -> SimulationResult:
        """Free run over the inputs of ``data`` from y(0..max_lag-1) = ``y0`` (a Dataset's first outputs by
        default); never raises on divergence.

        ``data``: a Dataset, an (N, n_inputs) array or a mapping channel -> (N,), in physical units (the
        result too) unless ``scaled=True``; a scaled Dataset is taken and answered in its normalised units.
        ``bound`` is in the units of the data.
        """
        native, U = self._model_inputs(data, scaled)
        if y0 is None:
            if not isinstance(data, Dataset):
                raise ValueError("y0: the initial outputs are needed when u is an array")
            y0 = data.output[: self.max_lag]
        y0m = model_units_output(self.scales, y0, native, "y0")
        if y0m.shape[0] < self.max_lag:
            raise ValueError(f"y0 has {y0m.shape[0]} values, the model needs {self.max_lag} initial conditions")
        y0m = y0m[: self.max_lag]
        s = 1.0 if native else self.scales.output_scale
        bnd = simulation_bound(y0m, None if bound is None else check_bound(bound) / s)
        with blas_threads():
            y, div = self.simulate_batch(U[None], y0m[None], bound=bnd)
        if div[0] >= 0:
            at = int(div[0])
            msg = f"free run diverged at sample {at} (|y| > {bnd * s:.3g} or non-finite)"
            return SimulationResult(y[0] * s, True, at, bnd * s, msg)
        return SimulationResult(y[0] * s if s != 1.0 else y[0], False, None, bnd * s)

    # -- equilibria ----------------------------------------------------------
    def _u_vector(self, u_bar: Mapping[str, float] | Sequence[float]) -> np.ndarray:
        return constant_inputs(self.input_names, u_bar)

    def static_map(self, y_bar: np.ndarray, u_bar: Mapping[str, float] | Sequence[float]) -> np.ndarray:
        """F(ȳ, ū): the one-step map with every output lag ȳ (G,) and inputs held at ū -> (G,)."""
        u = self._u_vector(u_bar)
        return self._static(np.asarray(y_bar, dtype=float).reshape(-1), u)

    def _static(self, yb: np.ndarray, u: np.ndarray) -> np.ndarray:
        X = np.column_stack(
            [np.repeat(yb[:, None], self.ylag, axis=1), np.tile(np.repeat(u, self.xlags), (yb.shape[0], 1))]
        )
        return self.one_step(X)

    def lag_gradient(self, y_bar: float, u_bar: Mapping[str, float] | Sequence[float]) -> np.ndarray:
        """∂y(k)/∂y(k-i), i = 1..ylag, at the steady state (ȳ, ū) by torch autograd, (ylag,)."""
        return self._grad(float(y_bar), self._u_vector(u_bar))

    def _grad(self, yb: float, u: np.ndarray) -> np.ndarray:
        x = np.concatenate([np.full(self.ylag, yb), np.repeat(u, self.xlags)])
        xt = self._t(x).requires_grad_(True)
        out = self.y_mean + self.y_std * self.net((xt - self._xm) / self._xs)
        (g,) = torch.autograd.grad(out, xt)
        return g[: self.ylag].detach().cpu().numpy()

    def _static_rows(self, yb: np.ndarray, U: np.ndarray) -> np.ndarray:
        """F(ȳ[m], U[m]) (M,): the one-step map at every output lag ȳ (M,) with inputs held at the rows U (M, n)."""
        return self.one_step(self._steady_rows(yb, U))

    def _steady_rows(self, yb: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Regressor rows (M, D) of the steady states (ȳ (M,), ū (M, n)): ȳ at every output lag, ū at every input lag."""
        return np.column_stack([np.repeat(yb[:, None], self.ylag, axis=1), np.repeat(U, self.xlags, axis=1)])

    def _grads(self, yb: np.ndarray, U: np.ndarray) -> np.ndarray:
        """∂y(k)/∂y(k-i) (M, ylag) at the steady states (ȳ (M,), ū (M, n)): one autograd pass over the rows."""
        xt = self._t(self._steady_rows(yb, U)).requires_grad_(True)
        out = self.y_mean + self.y_std * self.net((xt - self._xm) / self._xs)
        (g,) = torch.autograd.grad(out.sum(), xt)
        return g[:, : self.ylag].detach().cpu().numpy()

    def equilibria(
        self,
        u_bar: Mapping[str, float] | Sequence[float],
        *,
        bracket: tuple[float, float] | None = None,
        margin: float = BRACKET_MARGIN,
        n_grid: int = 401,
        xtol: float = 1e-13,
        scaled: bool = True,
    ) -> list[Equilibrium]:
        """Equilibria ȳ = F(ȳ, ū) for constant inputs, via ``workbench.narx.equilibria.fixed_points``.

        ``bracket`` defaults to the training output range [y_min, y_max] widened by
        ``margin``·(y_max - y_min) on each side (an RBF map is bounded, so fixed points
        far outside the data are artefacts of the basis). Stability from the
        companion matrix of the autograd lag gradient. ``scaled=True`` (the analyses' units): ``u_bar``,
        ``bracket``, ȳ and ū in model units; ``scaled=False``: in physical units (the raw data's).
        One point of :meth:`equilibria_many`.
        """
        u = self._u_vector(u_bar)
        return self.equilibria_many(u[None], bracket=bracket, margin=margin, n_grid=n_grid, xtol=xtol, scaled=scaled)[0]

    def equilibria_many(
        self,
        U: np.ndarray,
        *,
        bracket: tuple[float, float] | None = None,
        margin: float = BRACKET_MARGIN,
        n_grid: int = 401,
        xtol: float = 1e-13,
        scaled: bool = True,
    ) -> list[list[Equilibrium]]:
        """:meth:`equilibria` at every row of ``U`` (G, n_inputs) together (``fixed_points_many``: the grids of
        all rows in one pass of the network, each Brent iteration one pass over the open brackets, the lag
        gradients one autograd pass); one list per row."""
        U = constant_input_rows(self.input_names, U)
        for row in U:
            constant_inputs(self.input_names, row)  # finite, as the per-point check
        if not scaled:
            s = self.scales
            b = None if bracket is None else (bracket[0] / s.output_scale, bracket[1] / s.output_scale)
            rows = self.equilibria_many(s.model_inputs(U), bracket=b, margin=margin, n_grid=n_grid, xtol=xtol)
            return [equilibria_rescaled(eqs, s.output_scale, s.input_scales) for eqs in rows]
        if bracket is None:
            lo, hi = self.y_range
            span = max(hi - lo, 1e-12)
            bracket = (lo - margin * span, hi + margin * span)
        return fixed_points_many(
            lambda y, rows: self._static_rows(np.asarray(y, dtype=float), U[rows]),
            bracket,
            U,
            lag_gradients=lambda r, rows: self._grads(r, U[rows]),
            n_grid=n_grid,
            xtol=xtol,
        )

    # -- presentation, persistence --------------------------------------------
    def equation(self, *, latex: bool = False, scaled: bool = False, digits: int = 4) -> str:
        """The network's printable form (its structure and sizes; the C·(2D+1)+1 weights are in
        ``to_dict(include_parameters=True)``): ``F(k) = μ + σ·(Σ_{i=1}^{C} a_i exp(−‖(z − c_i) ⊘ w_i‖²) + lᵀz + b)``
        with the output's mean μ and standard deviation σ over the identification record in physical units
        (with the output's unit; ``scaled=True``: the normalised units it was trained in) and z the D standardised
        regressors, named. ``latex``: the same as a LaTeX expression."""
        digits = integer(digits, "digits", 1)
        scale = 1.0 if scaled else self.scales.scale_of(self.output_name)
        unit = "" if scaled else (self.scales.unit_of(self.output_name) or "")
        mu, sigma = f"{self.y_mean * scale:.{digits}g}", f"{self.y_std * scale:.{digits}g}"
        lin = self.net.linear is not None
        regs = ", ".join(self.regressor_names())
        if latex:
            u = rf"\,\mathrm{{[{unit}]}}" if unit else ""
            body = rf"\sum_{{i=1}}^{{{self.n_centers}}} a_i e^{{-\lVert (z - c_i) \oslash w_i \rVert^2}}"
            linear = r" + l^\top z" if lin else ""
            return (
                rf"{self.output_name}_{{k}} = {mu}{u} + {sigma}{u}\left({body}{linear} + b\right),"
                rf"\quad z = \mathrm{{standardised}}\,[\mathrm{{{regs}}}]"
            )
        u = f" [{unit}]" if unit else ""
        return (
            f"{self.output_name}(k) = {mu}{u} + {sigma}{u}·(Σ_{{i=1..{self.n_centers}}} a_i·exp(−‖(z − c_i) ⊘ w_i‖²)"
            f"{' + lᵀz' if lin else ''} + b), z = standardised [{regs}] ({self.n_regressors} regressors, "
            f"{self.n_centers} Gaussian units, {self.n_parameters} parameters)"
        )

    def describe(self) -> ModelDescription:
        """The model's description: the network's equation y(k) = μ + σ·(Σ_i a_i exp(−‖(z − c_i)/w_i‖²) [+ lᵀz]
        + b) on the standardised regressors z, its regressors, sizes and channel scales (markdown for the summary and the
        recording; Du, Lam & Zhang 2006).
        """
        C, D = self.n_centers, self.n_regressors
        regs = ", ".join(self.regressor_names())
        lin = self.net.linear is not None
        text = (
            f"RBF-NARX: {self.output_name}(k) = {self.output_name}_mean + {self.output_name}_std * "
            f"(sum_i a_i exp(-||(z - c_i)/w_i||^2) + {'l^T z + ' if lin else ''}b), z = standardised [{regs}]; "
            f"{C} Gaussian units on {D} regressors, {self.n_parameters} parameters"
        )
        md = "\n".join(
            [
                "### RBF-NARX (Gaussian radial basis network)",
                "",
                f"- regressors (D = {D}): {', '.join('`' + r + '`' for r in self.regressor_names())}, standardised",
                f"- hidden layer: {C} Gaussian units, φ_i = exp(-‖(z − c_i) ⊘ w_i‖²), learnable centres c (C×D) and widths w (C×D)",
                (
                    "- output: linear layer with bias and a direct linear connection from z, ŷ = μ_y + σ_y (aᵀφ + lᵀz + b)"
                    if lin
                    else "- output: linear layer with bias, ŷ = μ_y + σ_y (aᵀφ + b)"
                ),
                f"- parameters: {self.n_parameters} (centres {C * D}, widths {C * D}, weights {C}, bias 1"
                + (f", linear {D})" if lin else ")"),
                f"- channel scales ({self.scales.kind}; the network sees value / scale, then standardised): "
                + ", ".join(
                    f"{c} {self.scales.scale_of(c):.6g}{' ' + self.scales.unit_of(c) if self.scales.unit_of(c) else ''}"
                    for c in (*self.input_names, self.output_name)
                ),
                "",
                "Reference: Du, Lam & Zhang (2006), RBF networks for MR dampers.",
            ]
        )
        details: dict[str, Any] = {
            "n_centers": C,
            "n_regressors": D,
            "regressors": self.regressor_names(),
            "ylag": self.ylag,
            "xlag": self.xlag,
            "hyper": dict(self.hyper),
        }
        if self.training_ is not None:
            details["training"] = dict(self.training_.__dict__)
        return ModelDescription(
            kind=MODEL_KIND, n_parameters=self.n_parameters, n_terms=C, text=text, markdown=md, details=details
        )

    def to_dict(self, *, include_parameters: bool = False) -> dict[str, Any]:
        """JSON-able description: kind/version, hyper-parameters, scalers, training summary.

        With ``include_parameters`` the network parameters are added as nested lists
        (the state dict itself is saved by :meth:`save`).
        """
        d: dict[str, Any] = {
            "kind": MODEL_KIND,
            "version": MODEL_VERSION,
            "name": self.name,
            "input_names": list(self.input_names),
            "output_name": self.output_name,
            "ylag": self.ylag,
            "xlag": self.xlag,
            "n_centers": self.n_centers,
            "n_regressors": self.n_regressors,
            "n_parameters": self.n_parameters,
            "regressors": self.regressor_names(),
            "x_mean": self.x_mean.tolist(),
            "x_std": self.x_std.tolist(),
            "y_mean": self.y_mean,
            "y_std": self.y_std,
            "y_range": list(self.y_range),
            "hyper": dict(self.hyper),
            "training": None if self.training_ is None else dict(self.training_.__dict__),
            "loss_history": {k: np.asarray(v).tolist() for k, v in self.loss_history_.items()},
            "scaling": self.scales.to_dict(),
        }
        if include_parameters:
            d["parameters"] = {k: v.detach().cpu().numpy().tolist() for k, v in self.net.state_dict().items()}
        return d

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The network parameters (CPU copies): centers (C, D), log_width (C, D), weight (C,), bias ()."""
        return {k: v.detach().cpu().clone() for k, v in self.net.state_dict().items()}

    def document(self, metadata: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The whole model as one JSON document: ``to_dict(include_parameters=True)``, ``run`` =
        ``metadata`` and the sha256 ``checksum`` of everything else (:func:`document_checksum`)."""
        d = self.to_dict(include_parameters=True)
        if metadata is not None:
            d["run"] = run_metadata(metadata)
        d["checksum"] = document_checksum(d)
        return d

    def save(self, path: str | Path, *, metadata: Mapping[str, Any] | None = None) -> tuple[Path]:
        """Write the model as ONE file, ``path`` (``.json`` appended when missing): :meth:`document`,
        weights included, written atomically (a crash leaves the old file or the new one, never a
        mismatched pair). Pure JSON: loading runs no pickle. Returns ``(path,)``."""
        p = Path(path)
        pj = p if p.suffix == ".json" else p.with_name(p.name + ".json")
        write_checked_json(pj, self.document(metadata), indent=1)
        return (pj,)

    @classmethod
    def load(cls, path: str | Path, *, device: str = "cpu", scales: Mapping[str, Any] | None = None) -> RBFFitted:
        """Read a model written by :meth:`save` (``path`` with or without ``.json``).

        A document without embedded parameters is the two-file format of earlier versions: its weights
        are read from ``<prefix>.pt`` with ``torch.load(..., weights_only=True)``. ``scales``: as in
        :meth:`from_dict` (for version-1 files). Every error is a ValueError naming the file
        (FileNotFoundError for a missing one).
        """
        p = Path(path)
        pj = p if p.suffix == ".json" else p.with_name(p.name + ".json")
        if not os.path.lexists(pj):  # a FIFO or a device exists: read_json names what it is
            raise FileNotFoundError(f"RBF model file {pj} does not exist")
        d = read_json(pj)
        if isinstance(d, Mapping) and "parameters" in d and "checksum" not in d:  # required in a file
            raise ValueError(f"{pj}: carries no checksum (written by an older version, or edited): refused")
        state = (
            _two_file_state(pj) if isinstance(d, Mapping) and "parameters" not in d and "checksum" not in d else None
        )
        try:
            return cls.from_dict(d, state, device=device, scales=scales)
        except ValueError as exc:
            raise ValueError(f"{pj}: {exc}") from None

    @classmethod
    def from_dict(
        cls,
        d: Mapping[str, Any],
        state: Mapping[str, Any] | None = None,
        *,
        device: str = "cpu",
        scales: Mapping[str, Any] | None = None,
    ) -> RBFFitted:
        """Rebuild from :meth:`document`/``to_dict`` output and a state dict (or ``d["parameters"]``).

        Validated (ValueError naming the field): kind and version, the checksum when present, input names
        (distinct strings), lags, every array's shape against C centres and D = ylag + n_inputs·xlag
        regressors, finite values, positive finite scalers ``x_std``, ``y_std``, and the channel scales.
        A version-1 document (no channel scales) is migrated with ``scales``, the data block of its run's
        summary (``{"scaling": ..., "units": ...}``), and refused without.
        """
        version = _check_version(d)
        state = _state_of(d, state)
        try:
            names, ylag, xlag = _names_and_lags(d)
            D = ylag + (sum(xlag) if isinstance(xlag, list) else len(names) * xlag)
            net = _network(state, D, d.get("n_centers"))
            x_mean, x_std, y_mean, y_std, y_range = _scalers(d, D)
            output = d["output_name"]
            sc = (
                ChannelScales.from_dict(d.get("scaling"), names, output)
                if version == MODEL_VERSION
                else ChannelScales.from_run_data(scales, names, output)
            )
            tr = d.get("training")
            fitted = cls(
                input_names=names,
                output_name=output,
                ylag=ylag,
                xlag=xlag,
                net=net,
                x_mean=x_mean,
                x_std=x_std,
                y_mean=y_mean,
                y_std=y_std,
                y_range=y_range,
                hyper=_mapping(d.get("hyper"), "hyper"),
                device=resolve_device(device),
                name=_name(d.get("name", "rbf")),
                loss_history={k: np.asarray(v) for k, v in d.get("loss_history", {}).items()},
                training=TrainingReport(**tr) if tr else None,
                scales=sc,
            )
            _check_regressors(d.get("regressors"), fitted.regressor_names())
            return fitted
        except KeyError as exc:
            raise ValueError(f"{MODEL_KIND} document or state dict lacks key {exc.args[0]!r}") from None
        except TypeError as exc:
            raise ValueError(f"malformed {MODEL_KIND} document: {exc}") from None

    def __repr__(self) -> str:
        return (
            f"RBFFitted(centers={self.n_centers}, regressors={self.regressor_names()}, parameters={self.n_parameters}, "
            f"scaling {self.scales.kind})"
        )


# -- reading a document back (RBFFitted.from_dict) ---------------------------------------------------


def _mapping(value: Any, key: str) -> dict[str, Any] | None:
    """A document's optional object entry (``hyper``): a JSON object or null; ValueError naming ``key``."""
    if value is not None and not isinstance(value, Mapping):
        raise ValueError(f"{key} must be a JSON object, got {type(value).__name__} {value!r}")
    return None if value is None else dict(value)


def _name(value: Any) -> str:
    """The model's pipeline name: a non-empty string (it names the model in summaries and figures)."""
    if not isinstance(value, str) or not value:
        raise ValueError(f"name must be the pipeline's name (a non-empty string), got {value!r}")
    return value


def _check_regressors(recorded: Any, actual: list[str]) -> None:
    """A document's ``regressors`` list (optional) must name the regressors its input names and lags give, in
    order; ValueError otherwise (a list that says ``v(k-1)`` where the lags give ``E(k-1)`` mislabels every
    column of the network)."""
    if recorded is not None and list(recorded) != list(actual):
        raise ValueError(f"regressors {recorded!r} contradict the input names and lags, which give {actual}")


def _two_file_state(pj: Path) -> Mapping[str, Any]:
    """The weights of the two-file format of earlier versions, ``<prefix>.pt`` (no pickle: weights only)."""
    pt = pj.with_suffix(".pt")
    if not os.path.lexists(pt):
        raise FileNotFoundError(f"{pj}: holds no parameters and the state file {pt} does not exist")
    raw = read_input_bytes(pt, MAX_JSON_BYTES, "RBF state file")  # a FIFO or /dev/zero: refused, not read
    try:
        state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ValueError(f"{pt}: not an RBF state file ({type(exc).__name__}: {exc})") from None
    if not isinstance(state, Mapping):
        raise ValueError(f"{pt}: not an RBF state file (a {type(state).__name__}, not a state dict)")
    return state


def _check_version(d: Any) -> int:
    """The format version of a document this build reads (1: migrated, 2: current), else ValueError."""
    if not isinstance(d, Mapping) or d.get("kind") != MODEL_KIND:
        got = d.get("kind") if isinstance(d, Mapping) else type(d).__name__
        raise ValueError(f"not a {MODEL_KIND} document (kind={got!r})")
    if d.get("version") not in (1, MODEL_VERSION):
        raise ValueError(
            f"unsupported {MODEL_KIND} version {d.get('version')!r}; this build reads 1 and {MODEL_VERSION}"
        )
    return int(d["version"])


def _state_of(d: Mapping[str, Any], state: Mapping[str, Any] | None) -> Mapping[str, Any]:
    """The parameters: ``state`` or the document's own, after the checksum check."""
    if state is None:
        if "parameters" not in d:
            raise ValueError(f"{MODEL_KIND} document has no parameters and no state dict was given")
        state = d["parameters"]
    if "checksum" in d and document_checksum(d) != d["checksum"]:
        raise ValueError("does not match its checksum (corrupted or edited)")
    if not isinstance(state, Mapping):
        raise ValueError(f"{MODEL_KIND} parameters must be a mapping, got {type(state).__name__}")
    return state


def _names_and_lags(d: Mapping[str, Any]) -> tuple[list[str], int, int | list[int]]:
    """Input names (distinct strings), ``ylag`` (>= 1) and ``xlag`` (an int, or one int >= 1 per input)."""
    names = d["input_names"]
    if isinstance(names, str) or not isinstance(names, Sequence) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"input_names must be a list of names, got {names!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"input_names {list(names)} repeat a channel")
    ylag, xlag = d["ylag"], d["xlag"]
    lo = 0 if not names else 1
    if isinstance(xlag, list):  # per-input lags: one integer >= 1 per input channel
        if len(xlag) != len(names) or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in xlag):
            raise ValueError(f"xlag must be an integer or {len(names)} integers >= 1 (one per input), got {xlag!r}")
    for key, v, least in (("ylag", ylag, 1), ("xlag", xlag, lo)):
        if not isinstance(v, list) and (isinstance(v, bool) or not isinstance(v, int) or v < least):
            raise ValueError(f"{key} must be an integer >= {least}, got {v!r}")
        check_model_lag(max(v) if isinstance(v, list) and v else v if isinstance(v, int) else 0, f"{key}={v!r}")
    return list(names), ylag, xlag


def _network(state: Mapping[str, Any], D: int, n_centers: Any) -> RBFNet:
    """The network from its state dict, every array's shape checked against C centres and D regressors."""
    arrays = {k: _array(state[k], k) for k in ("centers", "log_width", "weight", "bias")}
    C = arrays["weight"].shape[0] if arrays["weight"].ndim == 1 else -1
    want = {"centers": (C, D), "log_width": (C, D), "weight": (C,), "bias": ()}
    if "linear" in state:
        arrays["linear"] = _array(state["linear"], "linear")
        want["linear"] = (D,)
    for k, shape in want.items():
        if arrays[k].shape != shape and not (k == "bias" and arrays[k].shape == (1,)):
            raise ValueError(
                f"parameter {k!r} has shape {arrays[k].shape}, expected {shape} "
                f"({C} centres, D = ylag + the input lags = {D} regressors)"
            )
    if C < 1:
        raise ValueError("the network has no centres")
    if n_centers is not None and n_centers != C:
        raise ValueError(f"n_centers = {n_centers!r} but the parameters hold {C} centres")
    t = {k: torch.as_tensor(a.reshape(()) if k == "bias" else a, dtype=DTYPE) for k, a in arrays.items()}
    return RBFNet(t["centers"], t["log_width"], t["weight"], t["bias"], t.get("linear"))


def _scalers(d: Mapping[str, Any], D: int) -> tuple[np.ndarray, np.ndarray, float, float, tuple[float, float]]:
    """The standardisation (x_mean, x_std (D,), y_mean, y_std) and the training output range, checked."""
    x_mean, x_std = _array(d["x_mean"], "x_mean"), _array(d["x_std"], "x_std")
    for k, a in (("x_mean", x_mean), ("x_std", x_std)):
        if a.shape != (D,):
            raise ValueError(f"{k} has shape {a.shape}, expected ({D},) (one per regressor)")
    if not np.all(x_std > 0):
        raise ValueError(f"x_std must be positive, got {x_std.tolist()}")
    y_mean, y_std = _scalar(d["y_mean"], "y_mean"), _scalar(d["y_std"], "y_std")
    if not y_std > 0:
        raise ValueError(f"y_std must be positive, got {y_std!r}")
    y_range = _array(d["y_range"], "y_range")
    if y_range.shape != (2,):
        raise ValueError(f"y_range must be [low, high], got {d['y_range']!r}")
    return x_mean, x_std, y_mean, y_std, (float(y_range[0]), float(y_range[1]))
