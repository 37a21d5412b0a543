"""Free-run simulation of a polynomial NARX model with its exact parameter sensitivities.

For y(k) = F(ŷ(k-1), …, ŷ(k-n_y), u; θ) = Σ_i θ_i p_i(k), the free run ŷ feeds the
simulated output back. Its sensitivities s_j(k) = ∂ŷ(k)/∂θ_j obey the forward recursion
(docs/design.md, "Simulation-error methods"; Piroddi & Spinelli 2003)

    s_j(k) = p_j(k) + Σ_{l=1..n_y} a_l(k) s_j(k-l),   a_l(k) = ∂F/∂ŷ(k-l),

with s_j = 0 over the initial-condition window (measured outputs). Once ŷ is known, p_j(k)
and a_l(k) are vectorised over k, and the recursion for all parameters at once is the unit
lower-triangular banded system (I - A) S = Φ (bandwidth n_y), solved by forward substitution
(compiled, :func:`workbench.narx.freerun.solve_sensitivities`) in O(N·n·n_y). The free run itself is the compiled recursion of :mod:`workbench.narx.freerun`
(docs/design.md, "The compiled free run": one kernel for every structure, the parameters are
arguments), the input-only parts of every term precomputed as arrays.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.narx.freerun import recursion_tables, run_recursion, run_recursion_error, solve_sensitivities
from workbench.narx.model import PolynomialNARX, as_input_matrix
from workbench.narx.output_functions import entry_partials, entry_value, key_reach, names_of, output_key
from workbench.narx.regressors import regressor_matrix
from workbench.narx.terms import Term

YMono = tuple[tuple, ...]  # output key: ((lag, power), ...) of y, (lag, power, kind) of sign(Δy)/|Δy|


@dataclass(frozen=True)
class JacobianWork:
    """Arrays that :meth:`SensitivityKernel.jacobian` writes instead of allocating them, for a caller that
    takes many Jacobians of one structure over one record and keeps none (the sem screen: 15.7 MB each for
    60 candidates over 32,768 samples, which the allocator maps and the kernel faults in afresh on every call
    otherwise: 360,000 page faults in one oscillator search). ``phi`` (R, n) Fortran order, ``a``
    (ylag + 1, R) and ``S`` (N, n) C order, R = N - max_lag; the Jacobian returned is ``S`` itself."""

    phi: np.ndarray
    a: np.ndarray
    S: np.ndarray


@dataclass(frozen=True)
class FreeRun:
    """Free run ``y`` (N,) and sensitivities ``S`` = ∂y/∂θ (N, n) (None if not asked or diverged).

    The first ``max_lag`` samples are the given initial conditions (S = 0 there). After a
    divergence (|y| > ``bound`` or non-finite at sample ``diverged_at``) y is NaN onwards.
    """

    y: np.ndarray
    S: np.ndarray | None
    diverged: bool
    diverged_at: int | None
    bound: float

    @property
    def success(self) -> bool:
        """True when the free run stayed within its bound."""
        return not self.diverged


def default_bound(y0: np.ndarray) -> float:
    """``model.simulate``'s default divergence bound: 1e6·max(1, |y0|)."""
    return 1e6 * max(1.0, float(np.max(np.abs(y0), initial=0.0)))


class SensitivityKernel:
    """Free run and Jacobian for one structure (output ``output``, ``inputs``, ``terms``).

    Build once per structure, :meth:`input_parts` once per input record, then
    :meth:`run` for any θ (n,).
    """

    def __init__(self, terms: Sequence[Term | str], output: str, inputs: Sequence[str]) -> None:
        self.terms = tuple(t if isinstance(t, Term) else Term.parse(t) for t in terms)
        self.output = str(output)
        self.inputs = tuple(str(s) for s in inputs)
        side = (self.output, *names_of(self.output))  # y and its increments' functions (docs/design.md)
        known = {*side, *self.inputs}
        for t in self.terms:
            unknown = t.signals - known
            if unknown:
                raise ValueError(f"term {str(t)!r} uses unknown signal(s) {sorted(unknown)}; known: {sorted(known)}")
            if any(f.signal in side and f.lag == 0 for f in t.factors):
                raise ValueError(f"term {str(t)!r} uses the current output {self.output}(k)")
        self.max_lag = max([1] + [t.max_lag for t in self.terms])
        self.ymono: tuple[YMono, ...] = tuple(output_key(t.factors, self.output) for t in self.terms)
        self.xparts = tuple(t.without(side) for t in self.terms)
        self.ylag = max([0] + [key_reach(key) for key in self.ymono])
        groups: dict[YMono, list[int]] = defaultdict(list)
        for i, key in enumerate(self.ymono):
            groups[key].append(i)
        self.groups = sorted(groups.items())
        #: per group: True when no term of it has an input factor (coefficient is a scalar)
        self.constant_group = tuple(all(self.xparts[i].is_constant for i in idx) for _, idx in self.groups)
        self.tables = recursion_tables(self.ymono, range(len(self.terms)))  # term i: column i of input_parts

    @classmethod
    def from_model(cls, model: PolynomialNARX) -> SensitivityKernel:
        """The kernel of ``model``'s structure (its terms, output and inputs)."""
        return cls(model.terms, model.output, model.inputs)

    # -- precomputation ---------------------------------------------------
    def input_parts(self, u: Any) -> np.ndarray:
        """Input-only factor of every term, X (N - max_lag, n) (Fortran order: the Jacobian reads columns);
        rows are k = max_lag..N-1."""
        U = as_input_matrix(u, self.inputs)
        N, L = U.shape[0], self.max_lag
        if N <= L:
            raise ValueError(f"too few samples: {N} for a model with lags up to {L}")
        if not self.terms:
            return np.ones((N - L, 0))
        if not self.inputs:
            return np.ones((N - L, len(self.terms)))
        sig = {name: U[:, i] for i, name in enumerate(self.inputs)}
        return regressor_matrix(list(self.xparts), sig, start=L, validate=False)

    # -- evaluation -------------------------------------------------------
    def run(
        self,
        theta: np.ndarray,
        X: np.ndarray,
        y0: Sequence[float],
        *,
        bound: float | None = None,
        jacobian: bool = True,
    ) -> FreeRun:
        """Free run (and S if ``jacobian``) for parameters ``theta`` (n,) on input parts ``X``.

        ``X`` from :meth:`input_parts` (N - L, n) (the compiled recursion reads a C-order copy); ``y0`` the
        first L = max_lag outputs.
        """
        theta = np.asarray(theta, dtype=float).reshape(-1)
        Xc = np.ascontiguousarray(X, dtype=float)  # the recursion reads rows, the Jacobian columns
        n, L = len(self.terms), self.max_lag
        if theta.shape[0] != n:
            raise ValueError(f"{n} terms but {theta.shape[0]} parameters")
        if X.ndim != 2 or X.shape[1] != n:
            raise ValueError(f"input parts must have shape (rows, {n}), got {X.shape}")
        y0 = np.asarray(y0, dtype=float).reshape(-1)[:L]
        if y0.shape[0] < L or not np.all(np.isfinite(y0)):
            raise ValueError(f"the model needs {L} finite initial conditions, got {y0.shape[0]}")
        R = X.shape[0]
        N = R + L
        bnd = default_bound(y0) if bound is None else float(bound)
        if not bnd > 0.0:
            raise ValueError(f"bound must be positive, got {bound!r}")
        bnd = min(bnd, sys.float_info.max)
        out = np.full(N, np.nan)
        out[:L] = y0
        at = run_recursion(self.tables, Xc, L, theta, out, L, N, bnd)
        if at >= 0:
            out[at:] = np.nan
            return FreeRun(out, None, True, int(at), bnd)
        S = self.jacobian(theta, X, out) if jacobian else None
        if S is not None and not np.all(np.isfinite(S)):
            return FreeRun(out, None, True, L + int(np.argmax(~np.all(np.isfinite(S[L:]), axis=1))), bnd)
        return FreeRun(out, S, False, None, bnd)

    def free_run_error(
        self,
        theta: np.ndarray,
        X: np.ndarray,
        y: np.ndarray,
        start: int,
        bound: float,
        limit: float = float("inf"),
        chunk: int = 4096,
    ) -> tuple[float, np.ndarray | None]:
        """Sum of squared free-run errors Σ_{k >= start} (ŷ(k) - y(k))² on the record ``y`` (N,), run in
        chunks of ``chunk`` samples and stopped as soon as the partial sum exceeds ``limit``.

        Returns (sse, ŷ): ``sse`` is exact when <= ``limit`` (ŷ the whole free run), a partial sum > ``limit``
        when stopped early (ŷ None; the full sum is at least as large), inf on divergence (ŷ None).
        Initial conditions: y(0..max_lag-1). ``start`` >= max_lag.
        """
        L = self.max_lag
        N = X.shape[0] + L
        target = np.ascontiguousarray(y, dtype=float)
        out = np.full(N, np.nan)
        out[:L] = target[:L]
        bnd = min(float(bound), sys.float_info.max)
        X = np.ascontiguousarray(X, dtype=float)
        run = run_recursion_error(self.tables, X, L, theta, out, target, L, start, chunk, bnd, limit)
        if run.diverged:
            return float("inf"), None
        return (run.sse, None) if run.stopped else (run.sse, out)

    def workspace(self, n_samples: int) -> JacobianWork:
        """The arrays of :meth:`jacobian` over a record of ``n_samples`` samples (:class:`JacobianWork`)."""
        R, n = int(n_samples) - self.max_lag, len(self.terms)
        return JacobianWork(np.empty((R, n), order="F"), np.empty((self.ylag + 1, R)), np.zeros((R + self.max_lag, n)))

    def jacobian(
        self,
        theta: np.ndarray,
        X: np.ndarray,
        y: np.ndarray,
        restart: np.ndarray | None = None,
        work: JacobianWork | None = None,
    ) -> np.ndarray:
        """S = ∂ŷ/∂θ (N, n) at parameters ``theta`` along the bounded free run ``y`` (N,) (which need not be
        this structure's own: terms with θ_i = 0 give the sensitivities of adding them).

        ``restart`` (N - max_lag,) bool, optional: rows of ``X`` (samples k = max_lag..N-1) that are initial
        conditions of a later segment of stitched segments (multiple shooting: ``y`` the segments' free
        runs one after another, each from its own measured outputs): S = 0 there, so every segment's
        sensitivities start from zero as in a run of its own (bit for bit: only exact zeros are added).

        ``work``, optional: :meth:`workspace` of this record, written instead of new arrays; the result is its
        ``S``, overwritten by the next call (the same values as without it, bit for bit).
        """
        theta, y = np.asarray(theta, dtype=float), np.asarray(y, dtype=float)
        n, L = len(self.terms), self.max_lag
        R = X.shape[0]
        N = R + L
        if work is None:
            work = self.workspace(N)
        elif work.S.shape != (N, n) or work.phi.shape != (R, n):
            raise ValueError(f"workspace for {work.S.shape[0]} samples and {work.S.shape[1]} terms, not {N} and {n}")
        lagged = {lag: y[L - lag : N - lag] for lag in range(1, self.ylag + 1)}  # ŷ(k-lag), k = L..N-1
        mono = MonomialValues(lagged, R)

        Phi = work.phi  # built by columns; the compiled solve reads it in blocks of rows
        for i, key in enumerate(self.ymono):
            np.multiply(X[:, i], mono(key), out=Phi[:, i])
        if restart is not None:  # initial conditions of a later segment: no sensitivity there
            Phi[restart] = 0.0
        S = work.S  # rows 0..L-1 stay 0 (the initial conditions); the rest is written below
        if self.ylag == 0 or n == 0:
            S[L:] = Phi
            return S
        a = work.a
        self._lag_partials(a, theta, X, lagged, mono)
        if restart is not None:  # initial conditions of a later segment: none carried over
            a[:, restart] = 0.0
        solve_sensitivities(a, Phi, S[L:])  # (I - A) S = Φ (docs/design.md, "The compiled free run")
        return S

    def lag_partials(self, theta: np.ndarray, X: np.ndarray, y: np.ndarray) -> np.ndarray:
        """a (ylag + 1, N − max_lag): a[l, r] = ∂F/∂ŷ(k − l) at sample k = max_lag + r of the run ``y`` (N,), for
        parameters ``theta`` (n,) and input parts ``X`` (N − max_lag, n) (:meth:`input_parts`); row 0 is 0. The
        tangent-linear recursion of the free run: δŷ(k) = Σ_l a[l, k − max_lag] δŷ(k − l)."""
        theta, y = np.asarray(theta, dtype=float), np.asarray(y, dtype=float)
        L, R = self.max_lag, X.shape[0]
        lagged = {lag: y[L - lag : R + L - lag] for lag in range(1, self.ylag + 1)}
        a = np.empty((self.ylag + 1, R))
        self._lag_partials(a, theta, X, lagged, MonomialValues(lagged, R))
        return a

    def _lag_partials(
        self, a: np.ndarray, theta: np.ndarray, X: np.ndarray, lagged: dict[int, np.ndarray], mono: MonomialValues
    ) -> None:
        """a_l(k) = ∂F/∂ŷ(k−l) = Σ_i θ_i X_i(k) ∂m_i/∂ŷ(k−l) into ``a`` (ylag + 1, N − max_lag; row 0 unused),
        from the input parts ``X`` (N − max_lag, n) and the lagged outputs ``lagged`` (lag -> (N − max_lag,))."""
        a.fill(0.0)
        for (key, idx), const in zip(self.groups, self.constant_group):
            if not key or not np.any(theta[idx]):  # θ = 0 (a candidate the model lacks): adds exact zeros
                continue
            c = float(theta[idx].sum()) if const else X[:, idx] @ theta[idx]
            for j, e in enumerate(key):
                rest = tuple(kp for jj, kp in enumerate(key) if jj != j)
                if len(e) == 3:  # sign(Δy): piecewise constant; |Δy|: ±sign(Δy) at lags i, i + 1
                    for lag, g in entry_partials(e, lagged):
                        a[lag] += c * (mono(rest) * g)
                    continue
                lag, p = e
                d = mono(rest)
                if p > 1:
                    d = d * (p * (lagged[lag] if p == 2 else lagged[lag] ** (p - 1)))
                a[lag] += c * d


class MonomialValues:
    """The values (R,) of output monomials over the lagged outputs ``lagged`` (lag -> (R,)), each computed once
    (the empty monomial is 1.0): products of :func:`entry_value` in the key's order.

    A key's value is its prefix's (cached) times its last entry's factor (cached per entry): the same products
    in the same order as 1·f₁·f₂·… formed afresh, bit for bit, without recomputing shared prefixes and powers."""

    def __init__(self, lagged: dict[int, np.ndarray], rows: int) -> None:
        self.lagged, self.rows = lagged, rows
        self.cache: dict[YMono, np.ndarray] = {}
        self.factors: dict[tuple, np.ndarray] = {}

    def __call__(self, key: YMono) -> np.ndarray | float:
        if not key:
            return 1.0
        v = self.cache.get(key)
        if v is None:
            head = np.ones(self.rows) if len(key) == 1 else self(key[:-1])
            v = head * self._factor(key[-1])
            self.cache[key] = v
        return v

    def _factor(self, e: tuple) -> np.ndarray:
        """:func:`entry_value` of entry ``e`` (R,), computed once."""
        f = self.factors.get(e)
        if f is None:
            f = self.factors[e] = entry_value(e, self.lagged)
        return f


def free_run_sensitivity(model: PolynomialNARX, u: Any, y0: Sequence[float], *, bound: float | None = None) -> FreeRun:
    """Free run of ``model`` over inputs ``u`` (N, n_inputs) from ``y0`` with S = ∂ŷ/∂θ (N, n).

    Matches ``model.simulate`` (noise terms dropped); see :class:`SensitivityKernel`.
    """
    kernel = SensitivityKernel.from_model(model)
    return kernel.run(model.theta, kernel.input_parts(u), y0, bound=bound)
