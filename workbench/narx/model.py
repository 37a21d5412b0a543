"""Polynomial NARX(MAX) models: one-step prediction, free-run simulation, clusters.

y(k) = Σ_i θ_i p_i(k) + Σ_j θ^e_j p^e_j(k) + e(k), with process terms p_i of
lagged output/inputs and noise terms p^e_j containing lagged residuals
(Billings 2013, ch. 2). Simulation (free run) feeds the simulated output back
and drops the noise part.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from workbench.core.io import check_document
from workbench.core.results import SimulationResult
from workbench.core.validation import check_model_lag, json_numbers, simulation_bound
from workbench.narx.equilibria import Equilibrium, polynomial_equilibria, polynomial_equilibria_many
from workbench.narx.freerun import RecursionTables, recursion_tables, run_recursion
from workbench.narx.output_functions import entry_value, key_reach, names_of, output_key
from workbench.narx.prediction import check_steps, k_step_ahead_horizons
from workbench.narx.regressors import regressor_matrix
from workbench.narx.static_tables import EquilibriumTables, equilibrium_tables
from workbench.narx.terms import Cluster, Term
from workbench.narx.uncertainty import check_covariance, standard_errors

MODEL_KIND = "PolynomialNARX"
MODEL_VERSION = 1
#: Fewest samples per block of input parts in the free run (:meth:`PolynomialNARX._block_size`).
BLOCK_MIN = 1024


def as_input_matrix(u: Any, inputs: Sequence[str]) -> np.ndarray:
    """Inputs as (N, n_inputs): accepts an array or a mapping name -> (N,)."""
    if isinstance(u, Mapping):
        missing = [name for name in inputs if name not in u]
        if missing:
            raise ValueError(f"missing input channels {missing}; given {sorted(u)}")
        u = np.column_stack([np.asarray(u[name], dtype=float) for name in inputs]) if inputs else None
    arr = np.asarray(u, dtype=float)
    if arr.ndim == 1 and len(inputs) == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != len(inputs):
        raise ValueError(f"inputs must have shape (N, {len(inputs)}) for {list(inputs)}, got {arr.shape}")
    if arr.size and not (np.isfinite(arr.max()) and np.isfinite(arr.min())):
        r, c = np.argwhere(~np.isfinite(arr))[0]  # (max/min propagate NaN and inf: no N-sized temporary; the
        # whole-array reductions, not per column: axis=0 of a (N, 3) C-order array is 60x slower)
        raise ValueError(f"input {inputs[c]!r} has a non-finite value at row {r}")
    return arr


class PolynomialNARX:
    """A polynomial NARX(MAX) model.

    ``terms`` (n,) with ``theta`` (n,) form the process part; ``noise_terms``
    with ``noise_theta`` the moving-average part (signal ``residual``), used by
    one-step prediction with ``with_noise=True`` and dropped in simulation.
    ``covariance`` (n, n): the estimate's covariance of ``theta`` (None when unknown; docs/design.md,
    "Model validation: uncertainty"), saved with the model.
    """

    def __init__(
        self,
        output: str,
        inputs: Sequence[str],
        terms: Sequence[Term | str],
        theta: Sequence[float],
        noise_terms: Sequence[Term | str] = (),
        noise_theta: Sequence[float] = (),
        residual: str = "e",
        *,
        covariance: np.ndarray | None = None,
    ) -> None:
        self.output = str(output)
        self.inputs = tuple(str(s) for s in inputs)
        self.residual = str(residual)
        self.terms = tuple(t if isinstance(t, Term) else Term.parse(t) for t in terms)
        self.theta = np.array(theta, dtype=float).reshape(-1)
        self.noise_terms = tuple(t if isinstance(t, Term) else Term.parse(t) for t in noise_terms)
        self.noise_theta = np.array(noise_theta, dtype=float).reshape(-1)
        self._validate()
        self.covariance = check_covariance(covariance, self.theta.shape[0], "covariance of theta")
        self.theta.setflags(write=False)
        self.noise_theta.setflags(write=False)
        if self.covariance is not None:
            self.covariance.setflags(write=False)
        self._recursion: RecursionTables | None = None
        self._ylag: int | None = None
        self._parts: list[Term] | None = None  # the terms' input parts (free run)
        self._clusters: dict[Cluster, float] | None = None
        self._equilibrium_tables: EquilibriumTables | None = None

    def _validate(self) -> None:
        known = {self.output, *self.inputs}
        if len(known) != len(self.inputs) + 1 or self.residual in known:
            raise ValueError(f"signal names must be distinct: {self.output!r}, {self.inputs}, {self.residual!r}")
        if len(self.terms) != self.theta.shape[0]:
            raise ValueError(f"{len(self.terms)} terms but {self.theta.shape[0]} parameters")
        if len(self.noise_terms) != self.noise_theta.shape[0]:
            raise ValueError(f"{len(self.noise_terms)} noise terms but {self.noise_theta.shape[0]} noise parameters")
        if set(names_of(self.output)) & set(self.inputs):
            raise ValueError(f"input names {list(names_of(self.output))} are reserved for the output's increments")
        known_process = known | set(names_of(self.output))  # sign(Δy), |Δy| (docs/design.md)
        for group, allowed in ((self.terms, known_process), (self.noise_terms, known_process | {self.residual})):
            seen = set()
            for t in group:
                if t in seen:
                    raise ValueError(f"duplicate term {str(t)!r}")
                seen.add(t)
                unknown = t.signals - allowed
                if unknown:
                    raise ValueError(
                        f"term {str(t)!r} uses unknown signal(s) {sorted(unknown)}; known: {sorted(allowed)}"
                    )
                if any(self._output_side(f.signal) and f.lag == 0 for f in t.factors):
                    raise ValueError(f"term {str(t)!r} uses the current output {self.output}(k)")
        for t in self.noise_terms:
            if self.residual not in t.signals:
                raise ValueError(f"noise term {str(t)!r} has no factor of the residual {self.residual!r}")
        for name, v in (("theta", self.theta), ("noise_theta", self.noise_theta)):
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size:
                raise ValueError(f"{name}[{bad[0]}] is not finite ({v[bad[0]]})")

    def _output_side(self, signal: str) -> bool:
        """The output or one of its increments' functions sign(Δy), |Δy|."""
        return signal == self.output or signal in names_of(self.output)

    @property
    def output_side(self) -> tuple[str, ...]:
        """The signals the recursion computes from its own outputs: y, sign_dy, abs_dy."""
        return (self.output, *names_of(self.output))

    # -- structure ---------------------------------------------------------
    @property
    def max_lag(self) -> int:
        """Initial-condition window: the largest lag of the process terms (>= 1)."""
        return max([1] + [t.max_lag for t in self.terms])

    @property
    def ylag(self) -> int:
        """Output history the one-step map reads: the largest output lag, one more for a factor of sign(Δy)
        or |Δy| (sign_dy(k-i) reads y(k-i-1))."""
        if self._ylag is None:  # computed once (terms are read-only): the equilibria's gradients read it per term
            self._ylag = max([0] + [key_reach(output_key(t.factors, self.output)) for t in self.terms])
        return self._ylag

    @property
    def output_driven(self) -> bool:
        """Whether some process term has a factor of sign(Δy) or |Δy| (docs/design.md, "Output-driven hysteresis")."""
        return any(f.signal in names_of(self.output) for t in self.terms for f in t.factors)

    @property
    def n_parameters(self) -> int:
        """Number of process parameters (the noise terms are not counted)."""
        return len(self.terms)

    @property
    def standard_errors(self) -> np.ndarray | None:
        """√diag(covariance) (n,), None without a covariance."""
        return None if self.covariance is None else standard_errors(self.covariance)

    def with_covariance(self, covariance: np.ndarray | None) -> PolynomialNARX:
        """The same model with another covariance of ``theta``."""
        return PolynomialNARX(
            self.output,
            self.inputs,
            self.terms,
            self.theta,
            self.noise_terms,
            self.noise_theta,
            self.residual,
            covariance=covariance,
        )

    def clusters(self) -> dict[Cluster, float]:
        """Cluster coefficients Σ_Ω: the sum of the parameters of each cluster's terms (computed once: terms
        and θ are read-only; the equilibria of a bounding structure read them at every grid point)."""
        if self._clusters is None:
            out: dict[Cluster, float] = defaultdict(float)
            for t, v in zip(self.terms, self.theta):
                out[t.cluster] += float(v)
            self._clusters = dict(sorted(out.items(), key=lambda kv: (kv[0].degree, str(kv[0]))))
        return dict(self._clusters)

    def equilibria(self, u_bar: Mapping[str, float] | Sequence[float], direction: float = 0.0) -> list[Equilibrium]:
        """Real equilibria for constant inputs; see :func:`workbench.narx.equilibria.polynomial_equilibria`.

        ``direction``: for a model with sign(Δy) or |Δy| factors, the quasi-static branch: +1 loading,
        -1 unloading (sign(Δy) = ±1, |Δy| -> 0), 0 the fixed point at rest (sign(0) = 0).
        The bounding structure (equilibria over a grid of inputs, per value of a multi-valued input) is
        :func:`workbench.analysis.hysteresis.bounding_structure`.
        """
        return polynomial_equilibria(self, u_bar, direction=direction)

    def equilibria_many(self, U: np.ndarray, direction: float = 0.0) -> list[list[Equilibrium]]:
        """:meth:`equilibria` at every row of ``U`` (G, n_inputs) at once (one list per row; see
        :func:`workbench.narx.equilibria.polynomial_equilibria_many`)."""
        return polynomial_equilibria_many(self, U, direction=direction)

    def equilibrium_tables(self) -> EquilibriumTables:
        """The steady-state algebra as arrays (:mod:`workbench.narx.static_tables`), built once: terms and θ
        are read-only, and a bounding structure evaluates it at every grid point."""
        if self._equilibrium_tables is None:
            self._equilibrium_tables = equilibrium_tables(self)
        return self._equilibrium_tables

    # -- evaluation --------------------------------------------------------
    def _signals(self, u: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
        sig = {name: u[:, i] for i, name in enumerate(self.inputs)}
        sig[self.output] = y
        return sig

    def predict_one_step(self, u: Any, y: np.ndarray, *, with_noise: bool = False) -> np.ndarray:
        """One-step-ahead prediction (N,), the first ``max_lag`` samples copied from ``y``.

        Process part only (the NARX predictor) unless ``with_noise``, which adds
        the noise terms with residuals e(k) = y(k) - ŷ(k) computed recursively.
        """
        U, y = self._prediction_record(u, y)
        L = self.max_lag
        P = regressor_matrix(self.terms, self._signals(U, y), start=L)
        yhat = y.copy()
        yhat[L:] = P @ self.theta
        if with_noise and self.noise_terms:
            yhat[L:] += self._noise_part(U, y, yhat, L)
        return yhat

    def _noise_part(self, U: np.ndarray, y: np.ndarray, narx: np.ndarray, L: int) -> np.ndarray:
        """Σ_j θ^e_j p^e_j(k) for k = L..N-1 with the residuals e(k) = y(k) − ŷ(k) computed recursively
        (e = 0 before L): each noise term's factors without e are vectorised, the recursion in e is a
        scalar loop over Python floats."""
        parts = [t.without([self.residual]) for t in self.noise_terms]
        pad = max([0] + [t.max_lag - L for t in parts])  # signals before sample 0 read as 0 (as e before L)
        sig = {n: np.concatenate([np.zeros(pad), v]) for n, v in self._signals(U, y).items()}
        C = regressor_matrix(parts, sig, start=L + pad, validate=False) * self.noise_theta  # (N - L, m)
        elags = [[(f.lag, f.power) for f in t.factors if f.signal == self.residual] for t in self.noise_terms]
        e = [0.0] * y.shape[0]
        gap = (y[L:] - narx[L:]).tolist()
        rows = C.tolist()
        out = [0.0] * len(gap)
        for i, (g, c) in enumerate(zip(gap, rows)):
            k = L + i
            v = 0.0
            for cj, lags in zip(c, elags):
                for lag, p in lags:
                    cj *= e[k - lag] ** p if k - lag >= L else 0.0
                v += cj
            out[i] = v
            e[k] = g - v
        return np.array(out)

    def predict(
        self, u: Any, y: np.ndarray, steps: int | float | None = 1, *, bound: float | None = None
    ) -> np.ndarray:
        """k-step-ahead prediction (N,) of the process part (:mod:`workbench.narx.prediction`): ``steps`` = 1
        is :meth:`predict_one_step`, None / inf / ≥ N − max_lag the free run :meth:`simulate` from y(0..L−1);
        in between, every start point at once (N·k vectorised work). Predictions beyond ``bound`` (default
        as :meth:`simulate`) are NaN."""
        U, y = self._prediction_record(u, y)
        L = self.max_lag
        k = check_steps(steps, U.shape[0], L)
        if k is None:
            return self.simulate(U, y[:L], bound=bound).y
        if k == 1:
            return self.predict_one_step(U, y)
        return self._horizons(U, y, (k,), bound)[k]

    def predict_horizons(
        self, u: Any, y: np.ndarray, horizons: Sequence[int], *, bound: float | None = None
    ) -> dict[int, np.ndarray]:
        """{k: k-step-ahead prediction (N,)} for several horizons 1 ≤ k < N − max_lag from one recursion of
        max(k) steps (:func:`~workbench.narx.prediction.k_step_ahead_horizons`); ``bound`` as :meth:`predict`."""
        U, y = self._prediction_record(u, y)
        return self._horizons(U, y, horizons, bound)

    def _prediction_record(self, u: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Inputs (N, n_in) and measured output (N,) checked: matching lengths, more than max_lag samples."""
        U = as_input_matrix(u, self.inputs)
        y = np.asarray(y, dtype=float)
        if y.shape != (U.shape[0],):
            raise ValueError(f"output has shape {y.shape}, inputs have {U.shape[0]} samples (mismatched lengths)")
        if U.shape[0] <= self.max_lag:
            raise ValueError(f"too few samples: {U.shape[0]} for a model with lags up to {self.max_lag}")
        return U, y

    def _horizons(
        self, U: np.ndarray, y: np.ndarray, horizons: Sequence[int], bound: float | None
    ) -> dict[int, np.ndarray]:
        """:meth:`predict_horizons` on a checked record."""
        L = self.max_lag
        groups = [key for key, _ in self._y_groups()]
        coeffs = self._input_coefficients(U, L)

        def step(j: int, lagged: list[np.ndarray]) -> np.ndarray:
            v = np.zeros(U.shape[0] - L - j)
            by_lag = {i + 1: a for i, a in enumerate(lagged)}  # sign(Δy)/|Δy| entries read two lags
            for key, c in zip(groups, coeffs):
                term = np.array(c[j:], dtype=float) if isinstance(c, np.ndarray) else np.full(v.shape, c)
                for e in key:
                    term *= entry_value(e, by_lag)
                v += term
            return v

        return k_step_ahead_horizons(step, y, L, self.ylag, horizons, simulation_bound(y[:L], bound))

    def _y_groups(self) -> list[tuple[tuple[tuple[int, int], ...], list[int]]]:
        """Process terms grouped by their output monomial ((lag, power), ...)."""
        groups: dict[tuple, list[int]] = defaultdict(list)
        for i, t in enumerate(self.terms):
            groups[output_key(t.factors, self.output)].append(i)
        return sorted(groups.items())

    def _input_coefficients(
        self, U: np.ndarray, L: int, lo: int | None = None, hi: int | None = None
    ) -> list[np.ndarray | float]:
        """For each output monomial, Σ θ_i·(input part of term i) at k = lo..hi-1, or a float.

        ``lo`` defaults to ``L`` (>= the largest input lag), ``hi`` to N; arrays have shape
        (hi - lo,). Input factors of any lag >= 0 are read as u(k - lag), so a direct
        feedthrough u(k) works like any other lag.
        """
        lo = L if lo is None else lo
        hi = U.shape[0] if hi is None else hi
        sig = {name: U[lo - L : hi, i] for i, name in enumerate(self.inputs)}
        coeffs: list[np.ndarray | float] = []
        for _, idx in self._y_groups():
            xparts = [self.terms[i].without(self.output_side) for i in idx]
            th = self.theta[idx]
            if all(x.is_constant for x in xparts):
                coeffs.append(float(th.sum()))
                continue
            Px = regressor_matrix(xparts, sig, start=L, validate=False) if self.inputs else np.ones((hi - lo, len(idx)))
            col = Px[:, 0] * th[0]  # sample by sample, the same bits whatever the block
            for j in range(1, len(idx)):
                col += Px[:, j] * th[j]
            coeffs.append(col)
        return coeffs

    def _tables(self) -> RecursionTables:
        """The process terms as the compiled recursion's tables (docs/design.md, "The compiled free run"):
        term i reads column i of :meth:`_input_parts`. Built once (terms are read-only)."""
        if self._recursion is None:
            keys = [output_key(t.factors, self.output) for t in self.terms]
            self._recursion = recursion_tables(keys, range(len(self.terms)))
        return self._recursion

    def _input_parts(self, U: np.ndarray, lo: int, hi: int) -> np.ndarray:
        """Input part of every process term (its factors of the inputs; 1 for none) at k = lo..hi-1,
        C-contiguous (hi - lo, n); ``lo`` >= max_lag (>= the largest input lag)."""
        L = self.max_lag
        if self._parts is None:
            self._parts = [t.without(self.output_side) for t in self.terms]
        parts = self._parts
        if not self.inputs:
            return np.ones((hi - lo, len(parts)))
        sig = {name: U[lo - L : hi, i] for i, name in enumerate(self.inputs)}
        return np.ascontiguousarray(regressor_matrix(parts, sig, start=L, validate=False))

    def _block_size(self, N: int) -> int:
        """Samples per block of input parts: the block's (C-order copy of the) regressors stay below
        ~1.5 B per sample of the whole record whatever the number n of terms (blocks of N / (16 n),
        at least :data:`BLOCK_MIN`)."""
        return max(BLOCK_MIN, N // (16 * max(1, len(self.terms))))

    def simulate(self, u: Any, y0: Sequence[float], *, bound: float | None = None) -> SimulationResult:
        """Free run over inputs ``u`` (N, n_inputs); ``y0`` gives y(0..max_lag-1).

        Never raises on divergence: the first sample that is non-finite or
        exceeds ``bound`` (default 1e6·max(1, |y0|)) is reported and the rest is NaN.
        The recursion is compiled (:mod:`workbench.narx.freerun`), run over blocks of precomputed input parts.
        """
        U = as_input_matrix(u, self.inputs)
        N, L = U.shape[0], self.max_lag
        y0 = np.asarray(y0, dtype=float).reshape(-1)
        if y0.shape[0] < L:
            raise ValueError(f"y0 has {y0.shape[0]} values, the model needs {L} initial conditions")
        if not np.all(np.isfinite(y0[:L])):
            raise ValueError("initial conditions y0 must be finite")
        if N < L:
            raise ValueError(f"too few samples: {N} for a model with lags up to {L}")
        bnd = simulation_bound(y0[:L], bound)
        out = np.full(N, np.nan)  # samples the loop never reaches (divergence) stay NaN
        out[:L] = y0[:L]
        tables, block, at = self._tables(), self._block_size(N), -1
        for lo in range(L, N, block):
            hi = min(N, lo + block)
            at = run_recursion(tables, self._input_parts(U, lo, hi), lo, self.theta, out, lo, hi, bnd)
            if at >= 0:
                break
        if at >= 0:
            out[at:] = np.nan
            return SimulationResult(
                out, True, int(at), bnd, f"free run diverged at sample {at} (|y| > {bnd:.3g} or non-finite)"
            )
        return SimulationResult(out, False, None, bnd)

    def simulate_batch(
        self, u: np.ndarray, y0: np.ndarray, *, bound: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Free run of B trajectories: ``u`` (B, N, n_inputs), ``y0`` (B, max_lag), one compiled recursion
        (:mod:`workbench.narx.freerun`) per trajectory.

        Returns ``y`` (B, N) (NaN after divergence) and ``diverged_at`` (B,) (-1 if bounded); ``bound`` (default
        1e6·max(1, |y0|) over the whole batch) as :meth:`simulate`.
        """
        u = np.asarray(u, dtype=float)
        y0 = np.asarray(y0, dtype=float)
        if u.ndim != 3 or u.shape[2] != len(self.inputs):
            raise ValueError(f"u must have shape (B, N, {len(self.inputs)}), got {u.shape}")
        B, N, _ = u.shape
        L = self.max_lag
        if y0.shape != (B, L):
            raise ValueError(f"y0 must have shape ({B}, {L}), got {y0.shape}")
        bnd = simulation_bound(y0, bound)
        y = np.full((B, N), np.nan)
        y[:, :L] = y0
        div = np.full(B, -1)
        tables = self._tables()
        for b in range(B):
            if N > L:
                div[b] = run_recursion(tables, self._input_parts(u[b], L, N), L, self.theta, y[b], L, N, bnd)
            if div[b] >= 0:
                y[b, div[b] :] = np.nan
        return y, div

    # -- presentation, persistence ----------------------------------------
    def equation(self, latex: bool = False, digits: int = 4) -> str:
        """The model as ``y(k) = ...`` (plain text) or LaTeX."""
        lhs = f"{self.output}_{{k}}" if latex else f"{self.output}(k)"
        parts = []
        for t, v in zip(self.terms, self.theta):
            body = (t.latex() if latex else str(t)) if not t.is_constant else ""
            coef = f"{abs(v):.{digits}g}"
            sep = " " if latex else " "
            parts.append(("- " if v < 0 else "+ ") + coef + (sep + body if body else ""))
        rhs = " ".join(parts) if parts else "0"
        if rhs.startswith("+ "):
            rhs = rhs[2:]
        return f"{lhs} = {rhs}"

    def to_dict(self) -> dict[str, Any]:
        """The model as a JSON-safe document (``from_dict`` reads it back exactly)."""
        return {
            "kind": MODEL_KIND,
            "version": MODEL_VERSION,
            "output": self.output,
            "inputs": list(self.inputs),
            "residual": self.residual,
            "terms": [str(t) for t in self.terms],
            "theta": self.theta.tolist(),
            "noise_terms": [str(t) for t in self.noise_terms],
            "noise_theta": self.noise_theta.tolist(),
            **({"covariance": self.covariance.tolist()} if self.covariance is not None else {}),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PolynomialNARX:
        """The model of a :meth:`to_dict` document (ValueError naming a malformed entry)."""
        check_document(d, MODEL_KIND, MODEL_VERSION)
        _check_document_lags(d)
        for key in ("theta", "noise_theta"):  # one number per term: a string, a bool or a nested list refused
            v = d.get(key, [])
            if not isinstance(v, list) or any(isinstance(x, list) for x in v):
                raise ValueError(f"malformed {MODEL_KIND} document: {key} must be a list of numbers, got {v!r}")
            json_numbers(v, key)
        if d.get("covariance") is not None:
            json_numbers(d["covariance"], "covariance")
        try:
            return cls(
                d["output"],
                d["inputs"],
                d["terms"],
                d["theta"],
                d.get("noise_terms", ()),
                d.get("noise_theta", ()),
                d.get("residual", "e"),
                covariance=d.get("covariance"),
            )
        except KeyError as exc:
            raise ValueError(f"{MODEL_KIND} document lacks key {exc.args[0]!r}") from None
        except TypeError as exc:  # e.g. inputs: 5, theta: {...}: a corrupted document
            raise ValueError(f"malformed {MODEL_KIND} document: {exc}") from None

    def __repr__(self) -> str:
        return f"PolynomialNARX({self.equation()!r})"


def _check_document_lags(d: Mapping[str, Any]) -> None:
    """ValueError naming the first term of a model document whose lag exceeds ``MAX_MODEL_LAG`` (checked
    before the model is built: a term ``y(k-1000000000)`` would ask for gigabytes)."""
    for key in ("terms", "noise_terms"):
        terms = d.get(key) or ()
        for t in terms if isinstance(terms, (list, tuple)) else ():
            if isinstance(t, str):
                check_model_lag(Term.parse(t).max_lag, f"{key[:-1].replace('_', ' ')} {t!r}")
