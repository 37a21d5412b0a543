"""Simulation-error (output-error) refinement of a polynomial NARX model's parameters.

Minimises Σ_k (y(k) - ŷ_s(k; θ))² over θ, ŷ_s the free run from measured initial
conditions, starting from the one-step (LS/ELS) estimate, by
``scipy.optimize.least_squares`` with the exact Jacobian of the forward sensitivity
recursion (:mod:`workbench.narx.sensitivity`; docs/design.md, "Simulation-error
methods"; Piroddi & Spinelli 2003). Under output-error noise (y = y_true + white noise)
least squares on lagged measured outputs is biased; the simulation-error estimate is not.

Divergence guard: an iterate whose free run diverges (non-finite or |ŷ| > ``bound``) gets a
large finite residual (10·bound per sample), so the trust region shrinks; the best bounded
estimate seen is kept, and the result is never worse in free run on the given data than the
start. Multiple shooting (``segments``): the record is split into segments that each restart
from measured initial conditions, which keeps long or nearly unstable records tractable;
the acceptance test is always on the single free run over the whole record.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from workbench.core.metrics import rrse
from workbench.narx.model import PolynomialNARX, as_input_matrix
from workbench.narx.sensitivity import SensitivityKernel

METHODS = ("trf", "lm", "dogbox")


@dataclass(frozen=True)
class RefineResult:
    """Outcome of :func:`refine_simulation` (python-control style: ``success``, ``message``).

    ``model``: the refined model (process terms only; the ELS noise model does not apply to an
    output-error fit), or the start's process part when nothing better was found (``improved``
    False). RRSEs are on the given data from sample ``skip``: ``free_run_*`` of the single free
    run over the record, ``one_step_*`` of the one-step predictor. ``nfev``/``njev``: residual and
    Jacobian evaluations; ``diverged_evaluations``: iterates whose free run diverged (penalised);
    ``start_diverged``: the start's free run over the record diverged. ``history``: data objective
    (half the sum of squared free-run errors, ridge excluded) of every evaluation, NaN when penalised.
    """

    model: PolynomialNARX
    start: PolynomialNARX
    success: bool
    message: str
    improved: bool
    nfev: int
    njev: int
    seconds: float
    free_run_rrse_before: float
    free_run_rrse_after: float
    one_step_rrse_before: float
    one_step_rrse_after: float
    start_diverged: bool
    diverged_evaluations: int
    segments: int
    skip: int
    history: np.ndarray = field(repr=False)

    @property
    def theta_change(self) -> np.ndarray:
        """Relative parameter change (n,) = (θ_after - θ_before) / max(|θ_before|, 1e-12)."""
        b = np.asarray(self.start.theta)
        return (np.asarray(self.model.theta) - b) / np.maximum(np.abs(b), 1e-12)

    def summary(self) -> dict[str, Any]:
        """JSON-friendly figures (for summary.json)."""
        return {
            "success": self.success,
            "message": self.message,
            "improved": self.improved,
            "nfev": self.nfev,
            "njev": self.njev,
            "refine_seconds": self.seconds,
            "free_run_rrse_before": self.free_run_rrse_before,
            "free_run_rrse_after": self.free_run_rrse_after,
            "one_step_rrse_before": self.one_step_rrse_before,
            "one_step_rrse_after": self.one_step_rrse_after,
            "start_diverged": self.start_diverged,
            "diverged_evaluations": self.diverged_evaluations,
            "segments": self.segments,
            "skip": self.skip,
        }


def segment_bounds(
    n_samples: int, segments: int | Sequence[tuple[int, int]] | None, min_length: int
) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` sample ranges: None -> the whole record, int -> that many equal parts."""
    if segments is None:
        return [(0, n_samples)]
    if isinstance(segments, (int, np.integer)) and not isinstance(segments, bool):
        s = int(segments)
        if s < 1:
            raise ValueError(f"segments must be >= 1, got {segments!r}")
        edges = np.linspace(0, n_samples, s + 1).round().astype(int)
        out = [(int(a), int(b)) for a, b in pairwise(edges)]
    else:
        try:
            out = [(int(a), int(b)) for a, b in segments]
        except (TypeError, ValueError):
            raise ValueError(f"segments must be None, an int or (start, stop) pairs, got {segments!r}") from None
    for a, b in out:
        if not 0 <= a < b <= n_samples:
            raise ValueError(f"segment ({a}, {b}) is outside the record 0..{n_samples}")
        if b - a < min_length:
            raise ValueError(
                f"segment ({a}, {b}) has {b - a} samples, fewer than {min_length} "
                f"(initial conditions plus one sample per parameter); use fewer segments"
            )
    return out


def refine_simulation(
    model: PolynomialNARX,
    u: Any,
    y: np.ndarray,
    *,
    skip: int | None = None,
    max_nfev: int = 100,
    segments: int | Sequence[tuple[int, int]] | None = None,
    bound_factor: float = 100.0,
    method: str = "lm",
    ftol: float = 1e-8,
    xtol: float = 1e-8,
    gtol: float = 1e-8,
    ridge: float = 0.0,
    stress: Sequence[tuple[Any, Sequence[float]]] = (),
) -> RefineResult:
    """Refine ``model``'s parameters by simulation-error minimisation on ``u`` (N, n_inputs), ``y`` (N,).

    ``skip``: residuals from sample ``skip`` (default ``model.max_lag``, as the workbench's
    metrics); ``bound_factor``: a free run beyond ``bound_factor``·max|y| counts as diverged;
    ``segments``: multiple shooting (None, a count, or (start, stop) pairs);
    ``method``/``ftol``/``xtol``/``gtol``/``max_nfev``: of ``scipy.optimize.least_squares``;
    ``ridge`` (>= 0): adds ``ridge``·n_res·Σ_j (d_j (θ_j - θ0_j))² to the objective, d_j the RMS of
    the start's sensitivity column j (so ridge is dimensionless: a parameter change that moves ŷ by
    its RMS costs as much as an RMS error of sqrt(ridge)·that in every sample);
    ``stress``: extra (inputs (M, n_inputs), initial outputs) records, e.g. the identification
    inputs over a wider range, on which every iterate's free run must stay within the bound
    (else it is penalised like a divergence); the start must pass them.
    """
    t0 = time.perf_counter()
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; allowed: {list(METHODS)}")
    if not isinstance(max_nfev, (int, np.integer)) or isinstance(max_nfev, bool) or max_nfev < 1:
        raise ValueError(f"max_nfev must be a positive integer, got {max_nfev!r}")
    if not (np.isfinite(ridge) and ridge >= 0.0):
        raise ValueError(f"ridge must be a finite number >= 0, got {ridge!r}")
    if not (np.isfinite(bound_factor) and bound_factor > 1.0):
        raise ValueError(f"bound_factor must be a finite number > 1, got {bound_factor!r}")
    U = as_input_matrix(u, model.inputs)
    y = np.asarray(y, dtype=float)
    if y.shape != (U.shape[0],):
        raise ValueError(f"output has shape {y.shape}, inputs have {U.shape[0]} samples (mismatched lengths)")
    if not np.all(np.isfinite(y)):
        raise ValueError(f"output has a non-finite value at row {int(np.flatnonzero(~np.isfinite(y))[0])}")
    N = U.shape[0]
    n = model.n_parameters
    kernel = SensitivityKernel.from_model(model)
    L = kernel.max_lag
    skip = L if skip is None else int(skip)
    if not L <= skip < N - n:
        raise ValueError(f"skip must be in {L}..{N - n - 1} (max_lag..N-n_parameters-1), got {skip}")
    bound = float(bound_factor) * max(float(np.max(np.abs(y))), 1e-300)
    penalty = 10.0 * bound
    X_full = kernel.input_parts(U)  # rows k = L..N-1
    start = PolynomialNARX(model.output, model.inputs, model.terms, model.theta, residual=model.residual)

    stress_runs = []
    for i, rec in enumerate(stress):
        try:
            su, sy0 = rec
        except (TypeError, ValueError):
            raise ValueError(f"stress[{i}] must be an (inputs, initial outputs) pair") from None
        stress_runs.append((kernel.input_parts(su), np.asarray(sy0, dtype=float).reshape(-1)[:L]))

    def stressed(theta: np.ndarray) -> bool:
        """True when some stress record's free run diverges."""
        return any(kernel.run(theta, Xs, y0s, bound=bound, jacobian=False).diverged for Xs, y0s in stress_runs)

    if stress_runs and stressed(np.asarray(model.theta, dtype=float)):
        raise ValueError("the start's free run diverges on a stress record; drop it or widen bound_factor")
    segs = segment_bounds(N, segments, L + max(n, 1) + 1)
    # per segment: input-part rows, initial conditions, residual rows (k >= skip within the record)
    plan = []
    for a, b in segs:
        first = max(a + L, skip)  # first residual sample
        plan.append((X_full[a : b - L], y[a : a + L], a, b, first - a))
    n_res = sum(b - a - off for _, _, a, b, off in plan)
    if n_res <= n:
        raise ValueError(f"{n_res} residual samples for {n} parameters; lower skip or use fewer segments")

    def free_run_cost(theta: np.ndarray) -> tuple[float, np.ndarray | None]:
        """Half the sum of squared free-run errors over the whole record (inf if diverged)."""
        fr = kernel.run(theta, X_full, y[:L], bound=bound, jacobian=False)
        if fr.diverged:
            return float("inf"), None
        e = fr.y[skip:] - y[skip:]
        return 0.5 * float(e @ e), fr.y

    cache: dict[bytes, tuple[np.ndarray, np.ndarray | None]] = {}
    history: list[float] = []
    best = {"cost": float("inf"), "theta": None}
    counters = {"diverged": 0, "njev": 0}

    def evaluate(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        key = theta.tobytes()
        hit = cache.get(key)
        if hit is not None:
            return hit
        r = np.empty(n_res)
        J: np.ndarray | None = np.empty((n_res, n))
        pos = 0
        ok = True
        if stress_runs and stressed(theta):
            ok = False
        for X, y0, a, b, off in plan if ok else ():
            fr = kernel.run(theta, X, y0, bound=bound, jacobian=True)
            m = b - a - off
            if fr.diverged:
                ok = False
                break
            r[pos : pos + m] = fr.y[off:] - y[a + off : b]
            J[pos : pos + m] = fr.S[off:]
            pos += m
        if not ok:
            counters["diverged"] += 1
            r = np.full(n_res, penalty)
            J = None
            history.append(float("nan"))
        else:
            cost = 0.5 * float(r @ r)
            history.append(cost)
            if cost < best["cost"]:
                best["cost"], best["theta"] = cost, theta.copy()
        cache.clear()  # least_squares asks for jac right after fun at the same point
        cache[key] = (r, J)
        return r, J

    weights = np.zeros(n)  # ridge rows: sqrt(ridge·n_res)·d_j, set from the start's Jacobian below

    def fun(theta: np.ndarray) -> np.ndarray:
        r = evaluate(theta)[0]
        if ridge == 0.0:
            return r
        extra = np.full(n, penalty) if evaluate(theta)[1] is None else weights * (theta - theta0)
        return np.concatenate([r, extra])

    def jac(theta: np.ndarray) -> np.ndarray:
        counters["njev"] += 1
        J = evaluate(theta)[1]
        J = np.zeros((n_res, n)) if J is None else J
        return J if ridge == 0.0 else np.vstack([J, np.diag(weights)])

    theta0 = np.array(model.theta, dtype=float)
    cost0, y_free0 = free_run_cost(theta0)
    start_diverged = not np.isfinite(cost0)
    one0 = rrse(y, start.predict_one_step(U, y), skip)
    free0 = rrse(y, y_free0, skip) if y_free0 is not None else float("inf")

    def finish(theta: np.ndarray, improved: bool, success: bool, message: str, nfev: int) -> RefineResult:
        out = PolynomialNARX(model.output, model.inputs, model.terms, theta, residual=model.residual)
        _, yf = free_run_cost(theta)
        free1 = rrse(y, yf, skip) if yf is not None else float("inf")
        one1 = rrse(y, out.predict_one_step(U, y), skip)
        return RefineResult(
            out,
            start,
            success,
            message,
            improved,
            nfev,
            counters["njev"],
            time.perf_counter() - t0,
            free0,
            free1,
            one0,
            one1,
            start_diverged,
            counters["diverged"],
            len(segs),
            skip,
            np.array(history),
        )

    _, J0 = evaluate(theta0)
    if J0 is not None:
        weights = np.sqrt(ridge * n_res) * np.sqrt(np.mean(J0**2, axis=0))
    if J0 is None:
        where = "over the whole record" if len(segs) == 1 else "on some segment"
        return finish(
            theta0,
            False,
            False,
            f"the start's free run diverges {where} (|y| > {bound:.3g}); "
            f"nothing to refine" + (" (try segments)" if len(segs) == 1 else ""),
            1,
        )
    if n == 0:
        return finish(theta0, False, True, "no parameters", 1)
    with np.errstate(over="ignore", invalid="ignore"):
        sol = least_squares(
            fun, theta0, jac=jac, method=method, x_scale="jac", max_nfev=max_nfev, ftol=ftol, xtol=xtol, gtol=gtol
        )
    # candidates: the solver's final point and the best bounded point seen; accept on the full free run
    cands = [np.asarray(sol.x, dtype=float)]
    if best["theta"] is not None:
        cands.append(best["theta"])
    scored = [
        (free_run_cost(c)[0] if not (stress_runs and stressed(c)) else float("inf"), i, c) for i, c in enumerate(cands)
    ]
    cost1, _, theta1 = min(scored, key=lambda s: (s[0], s[1]))
    nfev = len(history)  # free runs with sensitivities (least_squares' first call is the cached start)
    msg = f"least_squares ({method}): {sol.message}"
    if counters["diverged"]:
        msg += f"; {counters['diverged']} diverged iterate(s) penalised"
    if np.isfinite(cost1) and (start_diverged or cost1 <= cost0):
        return finish(theta1, bool(cost1 < cost0), bool(sol.success), msg, nfev)
    return finish(theta0, False, False, msg + "; no bounded estimate better than the start, start kept", nfev)
