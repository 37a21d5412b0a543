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

The one home of refinement (docs/design.md, "Simulation-error methods"): besides the numerics
(:func:`refine_simulation`), the pipelines' refinement step (:func:`refine_model`, run by the ``refinement``
part, ``workbench.pipelines.parts.Refinement``), its record (:class:`RefinementRecord`: the stability domain
before and after) and the Gauss–Newton covariance of the refined parameters.

Extrapolation safeguard (identification information only): simulation-error refinement raises the
coefficients of cubic output/input terms, and a refined model can diverge on inputs slightly outside
the identification range. A refined model is therefore accepted only if its free run on the stress
record -- the identification inputs with every continuous (not multi-valued) input scaled by
``stress`` (default ``STRESS_SCALE``) -- stays within ``STRESS_BOUND``·max|y|, and its edge amplification
there (:func:`workbench.narx.stability.edge_amplification`: how much more a perturbation of the outputs a
prediction starts from grows within the k-step horizon than along the identification record) stays within
the larger of ``AMPLIFICATION_LIMIT`` and the start's: a refinement may not make predictions from measured
starts near the data's edge blow up (the damper's cluster model of seed 0: 1.2 -> 294 before this test). The
ridge towards the start (``ridge``) is raised along ``RIDGE_LADDER`` until a refinement passes; when none does,
the start is kept.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np

from workbench.core.lazy import lazy
from workbench.core.metrics import rrse
from workbench.core.progress import Progress
from workbench.core.validation import nonnegative
from workbench.narx.equilibria import stability_domain
from workbench.narx.freerun import run_segment_recursions
from workbench.narx.model import PolynomialNARX, as_input_matrix
from workbench.narx.reduction import reduced_problem
from workbench.narx.sensitivity import SensitivityKernel, free_run_sensitivity
from workbench.narx.stability import AMPLIFICATION_LIMIT, edge_amplification
from workbench.narx.uncertainty import jacobian_covariance

scipy_optimize = lazy("scipy.optimize")  # imported on the first refinement, not with the package

METHODS = ("trf", "lm", "dogbox")
#: segments of the multi-step objective start every length // SHOOTING_STRIDE samples
SHOOTING_STRIDE = 4
#: constant-input points (rows of the identification record) at which the stability domain is compared
STABILITY_POINTS = 40
#: the stress record scales every continuous identification input by this factor
STRESS_SCALE = 1.5
#: a free run on the stress record beyond this multiple of max|y| (identification) fails the safeguard
STRESS_BOUND = 10.0
#: ``method="lm"`` solves the reduced (n + 1)-row problem (workbench.narx.reduction); False: the full one (the
#: reference the tests compare it with)
REDUCED_LM = True
#: ... when the tall problem's QR work m·n² reaches this (below, MINPACK's own QR is the faster: the damper's
#: 4-term cluster refinement, 1,500 × 4, took 3.2 ms reduced against 2.4 ms; 1,500 × 24 took 21 against 23-33)
REDUCED_MIN_WORK = 1e5
#: ridges tried after ``ridge`` (those above it), in order, until a refinement passes the stress test
RIDGE_LADDER = (1e-3, 1e-2, 1e-1)

log = logging.getLogger(__name__)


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
    shooting: int = 0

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
            "shooting": self.shooting,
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


def shooting_segments(n_samples: int, length: int, min_length: int) -> list[tuple[int, int]]:
    """The multi-step objective's plan: the whole record, then short segments of ``length`` samples started
    every ``length // SHOOTING_STRIDE`` samples (overlapping), each from the measured outputs before it."""
    if isinstance(length, bool) or not isinstance(length, (int, np.integer)) or length < 1:
        raise ValueError(f"shooting must be a positive number of samples, got {length!r}")
    if length < min_length or length >= n_samples:
        raise ValueError(
            f"shooting={length}: a segment needs {min_length}..{n_samples - 1} samples (initial conditions plus one "
            f"sample per parameter, shorter than the record of {n_samples})"
        )
    step = max(1, int(length) // SHOOTING_STRIDE)
    return [(0, n_samples)] + [(a, a + int(length)) for a in range(0, n_samples - int(length) + 1, step)]


def _check_options(method: str, max_nfev: Any, ridge: float, bound_factor: float) -> None:
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; allowed: {list(METHODS)}")
    if not isinstance(max_nfev, (int, np.integer)) or isinstance(max_nfev, bool) or max_nfev < 1:
        raise ValueError(f"max_nfev must be a positive integer, got {max_nfev!r}")
    if not (np.isfinite(ridge) and ridge >= 0.0):
        raise ValueError(f"ridge must be a finite number >= 0, got {ridge!r}")
    if not (np.isfinite(bound_factor) and bound_factor > 1.0):
        raise ValueError(f"bound_factor must be a finite number > 1, got {bound_factor!r}")


class _Objective:
    """The simulation-error residuals and Jacobian of one model structure on one record.

    ``plan``: per segment (input-part rows, initial conditions, first sample, stop, offset of the first
    residual).
    ``evaluate`` (and ``evaluate_reduced``, the same point as the reduced problem) caches the last point
    (least_squares asks for the Jacobian right after the residuals), records the data objective of every
    evaluation (``history``, NaN when penalised) and the best bounded point seen.
    """

    def __init__(
        self,
        kernel: SensitivityKernel,
        U: np.ndarray,
        y: np.ndarray,
        skip: int,
        bound: float,
        segs: list[tuple[int, int]],
        progress: Progress,
    ) -> None:
        self.kernel, self.U, self.y, self.skip, self.bound = kernel, U, y, skip, bound
        self.penalty = 10.0 * bound
        L = kernel.max_lag
        self.X_full = kernel.input_parts(U)  # rows k = L..N-1
        self.plan = []
        for a, b in segs:
            first = max(a + L, skip)  # first residual sample
            self.plan.append((self.X_full[a : b - L], y[a : a + L], a, b, first - a))
        self.n_res = sum(b - a - off for _, _, a, b, off in self.plan)
        self.n = len(kernel.terms)
        if len(self.plan) > 1:
            self._stitch()
        self.cache: dict[bytes, _Point] = {}
        self.history: list[float] = []
        self.best_cost, self.best_theta = float("inf"), None
        self.diverged, self.njev = 0, 0
        self.progress = progress

    def free_run_cost(self, theta: np.ndarray) -> tuple[float, np.ndarray | None]:
        """Half the sum of squared free-run errors over the whole record (inf if diverged), and the run."""
        L = self.kernel.max_lag
        fr = self.kernel.run(theta, self.X_full, self.y[:L], bound=self.bound, jacobian=False)
        if fr.diverged:
            return float("inf"), None
        e = fr.y[self.skip :] - self.y[self.skip :]
        return 0.5 * float(e @ e), fr.y

    def objective(self, theta: np.ndarray) -> float:
        """Half the sum of squared residuals over the whole plan (inf if some run diverges): with a multi-step
        plan the free-run error over the record plus every short segment's. The runs only: no Jacobian."""
        point = self._runs(theta, jacobian=False)
        return float("inf") if point.diverged else 0.5 * float(point.r @ point.r)

    def _segments(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Residuals (n_res,) and Jacobian (n_res, n) over the plan, None if some free run diverges (not recorded
        in ``history``: :meth:`evaluate` records)."""
        point = self._runs(theta)
        return None if point.diverged else (point.r, point.jacobian())

    def _runs(self, theta: np.ndarray, jacobian: bool = True) -> _Point:
        """The residuals and Jacobian of the plan at ``theta`` (a diverged :class:`_Point` if some free run diverges;
        without ``jacobian`` the residuals alone, and only a diverged free run makes the point diverged).

        One segment: the kernel's run. Several (multiple shooting): the segments' compiled free runs in one call
        (:func:`workbench.narx.freerun.run_segment_recursions`), then one Jacobian over the segments stitched end
        to end (:meth:`_stitch`): the NumPy assembly and the banded solve run once over the record instead of
        once per segment. The Jacobian is kept with a row per stitched sample (the rows without a residual, each
        segment's initial conditions, are zero): the residual rows are gathered only when asked for."""
        if len(self.plan) == 1:
            X, y0, a, b, off = self.plan[0]
            fr = self.kernel.run(theta, X, y0, bound=self.bound, jacobian=jacobian)
            if fr.diverged:
                return _Point.divergence()
            S = fr.S[off:] if jacobian else None
            return _Point(fr.y[off:] - self.y[a + off : b], S, None, S)
        Y = self.Y_start.copy()
        if run_segment_recursions(self.kernel.tables, self.X_rows, theta, Y, *self.segment_rows, self.run_bound) >= 0:
            return _Point.divergence()
        if not jacobian:
            return _Point(Y[self.rows] - self.y_rows, None, self.rows, None)
        S = self.kernel.jacobian(theta, self.stitched, Y, restart=self.restart)
        if not np.all(np.isfinite(S)):
            return _Point.divergence()
        S[self.no_residual] = 0.0
        return _Point(Y[self.rows] - self.y_rows, S, self.rows, None)

    def _stitch(self) -> None:
        """The segments end to end: input parts ``stitched`` (Σ(b - a) - L, n) with zero rows, marked in
        ``restart``, where a later segment's L initial conditions stand; ``starts`` each segment's first
        sample in the stitched record; ``rows`` the residual rows in it and ``y_rows`` their measured outputs."""
        L, n = self.kernel.max_lag, self.n
        total = sum(b - a for _, _, a, b, _ in self.plan)
        self.stitched = np.zeros((total - L, n), order="F")
        self.restart = np.zeros(total - L, dtype=bool)
        self.starts, pos = [], 0
        for X, _, a, b, _ in self.plan:
            self.starts.append(pos)
            self.stitched[pos : pos + b - a - L] = X
            if pos:
                self.restart[pos - L : pos] = True
            pos += b - a
        self.rows = np.concatenate(
            [np.arange(p + off, p + b - a) for (_, _, a, b, off), p in zip(self.plan, self.starts)]
        )
        self.y_rows = np.concatenate([self.y[a + off : b] for _, _, a, b, off in self.plan])
        self.no_residual = np.ones(total, dtype=bool)
        self.no_residual[self.rows] = False
        # the batched free runs: initial conditions in place, input rows, samples written, per segment
        self.Y_start = np.zeros(total)
        for (_, y0, a, b, _), p in zip(self.plan, self.starts):
            self.Y_start[p : p + L] = y0
        starts = np.array(self.starts, dtype=np.int64)
        first = np.array([a for _, _, a, _, _ in self.plan], dtype=np.int64)
        lengths = np.array([b - a for _, _, a, b, _ in self.plan], dtype=np.int64)
        self.segment_rows = (starts - first + L, starts + L, starts + lengths)
        self.X_rows = np.ascontiguousarray(self.X_full)  # the recursion reads rows
        self.run_bound = min(float(self.bound), sys.float_info.max)

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(residuals (n_res,), Jacobian (n_res, n)) at ``theta``; a diverged iterate: penalty residuals, no
        Jacobian."""
        point = self._point(theta)
        if point.diverged:
            return np.full(self.n_res, self.penalty), None
        return point.r, point.jacobian()

    def evaluate_reduced(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`evaluate` as the reduced problem (:func:`workbench.narx.reduction.reduced_problem`): residuals
        (n + 1,) and Jacobian (n + 1, n) with the same JᵀJ, Jᵀr and ‖r‖; a diverged iterate: the penalty
        residuals' norm in the last entry, no Jacobian."""
        point = self._point(theta)
        if point.diverged:
            r = np.zeros(self.n + 1)
            r[-1] = self.penalty * np.sqrt(self.n_res)
            return r, None
        return point.reduced()

    def _point(self, theta: np.ndarray) -> _Point:
        """The evaluation at ``theta``: the last point is cached (least_squares asks for the Jacobian right after
        the residuals); a new point is recorded in ``history`` (NaN when penalised) and as the best bounded one."""
        key = theta.tobytes()
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        point = self._runs(theta)
        if point.diverged:
            self.diverged += 1
            self.history.append(float("nan"))
        else:
            cost = 0.5 * float(point.r @ point.r)
            self.history.append(cost)
            if cost < self.best_cost:
                self.best_cost, self.best_theta = cost, theta.copy()
        self.cache.clear()
        self.cache[key] = point
        best = f"best objective {self.best_cost:.6g}" if self.best_theta is not None else "no bounded iterate yet"
        self.progress.advance(1, detail=best)
        return point


class _Point:
    """One evaluation of :class:`_Objective`: residuals ``r`` (n_res,) and the Jacobian ``S`` (rows, n), either
    the residual rows themselves (``rows`` None) or a row per stitched sample, zero where no residual is
    (``rows`` (n_res,) the residual rows); ``diverged`` when some free run diverged (no residuals). The gathered
    Jacobian and the reduced problem are formed once, when first asked for."""

    def __init__(self, r: np.ndarray | None, S: np.ndarray | None, rows: np.ndarray | None, J: np.ndarray | None):
        self.r, self.S, self.rows, self.J = r, S, rows, J
        self.diverged = r is None
        self._reduced: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def divergence(cls) -> _Point:
        """A point whose free run diverged."""
        return cls(None, None, None, None)

    def jacobian(self) -> np.ndarray:
        """The Jacobian's residual rows (n_res, n)."""
        if self.J is None:
            self.J = self.S[self.rows]
        return self.J

    def reduced(self) -> tuple[np.ndarray, np.ndarray]:
        """(r̃ (n + 1,), J̃ (n + 1, n)) of :func:`workbench.narx.reduction.reduced_problem`; the zero rows of the
        stitched Jacobian (and their zero residuals) add nothing to it, so they are not gathered away."""
        if self._reduced is None:
            if self.rows is None:
                J_red, r_red = reduced_problem(self.S, self.r)
            else:
                r_full = np.zeros(self.S.shape[0])
                r_full[self.rows] = self.r
                J_red, r_red = reduced_problem(self.S, r_full)
            self._reduced = (r_red, J_red)
        return self._reduced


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
    shooting: int | None = None,
) -> RefineResult:
    """Refine ``model``'s parameters by simulation-error minimisation on ``u`` (N, n_inputs), ``y`` (N,).

    ``skip``: residuals from sample ``skip`` (default ``model.max_lag``, as the workbench's
    metrics); ``bound_factor``: a free run beyond ``bound_factor``·max|y| counts as diverged;
    ``segments``: multiple shooting (None, a count, or (start, stop) pairs);
    ``method``/``ftol``/``xtol``/``gtol``/``max_nfev``: of ``scipy.optimize.least_squares``;
    ``ridge`` (>= 0): adds ``ridge``·n_res·Σ_j (d_j (θ_j - θ0_j))² to the objective, d_j the RMS of
    the start's sensitivity column j (so ridge is dimensionless: a parameter change that moves ŷ by
    its RMS costs as much as an RMS error of sqrt(ridge)·that in every sample).
    ``shooting`` (samples): the multi-step objective (docs/design.md, "Stability as a verdict"): the free-run
    error over the record **plus** that of short overlapping segments of ``shooting`` samples, each started from
    the measured outputs before it (:func:`shooting_segments`; the k-step errors of every k ≤ ``shooting`` from
    starts every ``shooting // SHOOTING_STRIDE`` samples); the candidates are then compared and accepted on that
    objective (not ``segments`` at the same time).
    Robustness beyond the identification range is checked after the fit, not inside it (one stress
    mechanism: :func:`safeguarded_refinement`).
    Progress (evaluations of at most ``max_nfev``, ETA) is logged on ``workbench.narx.refine`` when the
    refinement takes more than ~2 s. One sequential recipe: check (:func:`_checked_record`), set up the
    objective (:class:`_Objective`), evaluate the start, solve and accept (:func:`_fit_and_accept`), report
    (:func:`_result`).
    """
    t0 = time.perf_counter()
    _check_options(method, max_nfev, ridge, bound_factor)
    U, y = _checked_record(model, u, y)
    N, n = U.shape[0], model.n_parameters
    kernel = SensitivityKernel.from_model(model)
    L = kernel.max_lag
    skip = L if skip is None else int(skip)
    if not L <= skip < N - n:
        raise ValueError(f"skip must be in {L}..{N - n - 1} (max_lag..N-n_parameters-1), got {skip}")
    bound = float(bound_factor) * max(float(np.max(np.abs(y))), 1e-300)
    progress = Progress("refine", int(max_nfev) + 1, log, unit="evaluations")
    if shooting is not None and segments is not None:
        raise ValueError("give segments or shooting, not both")
    min_len = L + max(n, 1) + 1
    segs = segment_bounds(N, segments, min_len) if shooting is None else shooting_segments(N, shooting, min_len)
    obj = _Objective(kernel, U, y, skip, bound, segs, progress)
    theta0 = np.array(model.theta, dtype=float)
    if obj.n_res <= n:
        raise ValueError(f"{obj.n_res} residual samples for {n} parameters; lower skip or use fewer segments")
    start = PolynomialNARX(model.output, model.inputs, model.terms, model.theta, residual=model.residual)
    cost0, y_free0 = obj.free_run_cost(theta0)
    before = (
        rrse(y, y_free0, skip) if y_free0 is not None else float("inf"),
        rrse(y, start.predict_one_step(U, y), skip),
    )

    def finish(theta: np.ndarray, improved: bool, success: bool, message: str, nfev: int) -> RefineResult:
        progress.finish(message)
        res = _result(obj, model, start, theta, before, not np.isfinite(cost0), improved, success, message, nfev, t0)
        return dataclasses.replace(res, shooting=int(shooting or 0))

    _, J0 = obj.evaluate(theta0)
    if J0 is None:
        where = "over the whole record" if len(segs) == 1 else "on some segment"
        hint = " (try segments)" if len(segs) == 1 else ""
        msg = f"the start's free run diverges {where} (|y| > {bound:.3g}); nothing to refine{hint}"
        return finish(theta0, False, False, msg, 1)
    if n == 0:
        return finish(theta0, False, True, "no parameters", 1)
    solver = {"method": method, "max_nfev": int(max_nfev), "ftol": ftol, "xtol": xtol, "gtol": gtol}
    return finish(*_fit_and_accept(obj, theta0, cost0, J0, ridge, solver, shooting is not None))


def _checked_record(model: PolynomialNARX, u: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    """(U (N, n_inputs), y (N,)) as float arrays; ValueError for mismatched lengths or a non-finite output."""
    U = as_input_matrix(u, model.inputs)
    y = np.asarray(y, dtype=float)
    if y.shape != (U.shape[0],):
        raise ValueError(f"output has shape {y.shape}, inputs have {U.shape[0]} samples (mismatched lengths)")
    if not np.all(np.isfinite(y)):
        raise ValueError(f"output has a non-finite value at row {int(np.flatnonzero(~np.isfinite(y))[0])}")
    return U, y


def _fit_and_accept(
    obj: _Objective,
    theta0: np.ndarray,
    cost0: float,
    J0: np.ndarray,
    ridge: float,
    solver: dict[str, Any],
    on_shooting: bool,
) -> tuple[np.ndarray, bool, bool, str, int]:
    """Solve from ``theta0`` (``solver``: method, max_nfev, ftol, xtol, gtol of ``least_squares``; the ridge's
    weights from the start's Jacobian ``J0``), then accept the better of the solver's final point and the best
    bounded point seen, on the full free run (or the shooting objective when ``on_shooting``), only if it is no
    worse than the start. Returns (θ, improved, success, message, free runs evaluated)."""
    weights = np.sqrt(ridge * obj.n_res) * np.sqrt(np.mean(J0**2, axis=0))
    s = solver
    sol = _solve(obj, theta0, weights, ridge, s["method"], s["max_nfev"], s["ftol"], s["xtol"], s["gtol"])
    cands = [np.asarray(sol.x, dtype=float)] + ([obj.best_theta] if obj.best_theta is not None else [])
    judge = obj.objective if on_shooting else (lambda c: obj.free_run_cost(c)[0])
    scored = [(judge(c), i, c) for i, c in enumerate(cands)]
    cost1, _, theta1 = min(scored, key=lambda x: (x[0], x[1]))
    ref0 = judge(theta0) if on_shooting else cost0
    nfev = len(obj.history)  # free runs with sensitivities (least_squares' first call is the cached start)
    msg = f"least_squares ({s['method']}): {sol.message}"
    if obj.diverged:
        msg += f"; {obj.diverged} diverged iterate(s) penalised"
    if np.isfinite(cost1) and (not np.isfinite(ref0) or cost1 <= ref0):
        return theta1, bool(cost1 < ref0), bool(sol.success), msg, nfev
    return theta0, False, False, msg + "; no bounded estimate better than the start, start kept", nfev


def _solve(
    obj: _Objective,
    theta0: np.ndarray,
    weights: np.ndarray,
    ridge: float,
    method: str,
    max_nfev: int,
    ftol: float,
    xtol: float,
    gtol: float,
) -> Any:
    """``least_squares`` on the residuals (plus the ridge rows ``weights``·(θ - θ0) when ``ridge`` > 0); for
    ``method="lm"`` on the reduced problem (:meth:`_Objective.evaluate_reduced`)."""
    n = theta0.shape[0]
    # MINPACK's LM reads J and r only through JᵀJ, Jᵀr and ‖r‖: it gets the (n + 1)-row reduced problem
    # (workbench.narx.reduction), the same iterates up to rounding at a fraction of its QR's cost
    reduced = method == "lm" and REDUCED_LM and obj.n_res * n * n >= REDUCED_MIN_WORK
    evaluate, rows = (obj.evaluate_reduced, n + 1) if reduced else (obj.evaluate, obj.n_res)

    def fun(theta: np.ndarray) -> np.ndarray:
        r, J = evaluate(theta)
        if ridge == 0.0:
            return r
        extra = np.full(n, obj.penalty) if J is None else weights * (theta - theta0)
        return np.concatenate([r, extra])

    def jac(theta: np.ndarray) -> np.ndarray:
        obj.njev += 1
        J = evaluate(theta)[1]
        J = np.zeros((rows, n)) if J is None else J
        return J if ridge == 0.0 else np.vstack([J, np.diag(weights)])

    with np.errstate(over="ignore", invalid="ignore"):
        return scipy_optimize.least_squares(
            fun, theta0, jac=jac, method=method, x_scale="jac", max_nfev=max_nfev, ftol=ftol, xtol=xtol, gtol=gtol
        )


def _result(
    obj: _Objective,
    model: PolynomialNARX,
    start: PolynomialNARX,
    theta: np.ndarray,
    before: tuple[float, float],
    start_diverged: bool,
    improved: bool,
    success: bool,
    message: str,
    nfev: int,
    t0: float,
) -> RefineResult:
    """The :class:`RefineResult` for the parameters ``theta`` (RRSEs after, on the same record)."""
    out = PolynomialNARX(model.output, model.inputs, model.terms, theta, residual=model.residual)
    _, yf = obj.free_run_cost(theta)
    y, skip = obj.y, obj.skip
    free1 = rrse(y, yf, skip) if yf is not None else float("inf")
    one1 = rrse(y, out.predict_one_step(obj.U, y), skip)
    return RefineResult(
        out,
        start,
        success,
        message,
        improved,
        nfev,
        obj.njev,
        time.perf_counter() - t0,
        before[0],
        free1,
        before[1],
        one1,
        start_diverged,
        obj.diverged,
        len(obj.plan),
        skip,
        np.array(obj.history),
    )


# -- the pipelines' refinement step: safeguard, stability domain, covariance ------------------------------------


@dataclass(frozen=True)
class RefinementRecord:
    """Simulation-error refinement of a pipeline's model (docs/design.md, "Simulation-error methods").

    ``result``: the :class:`RefineResult` (RRSE before/after, evaluations, time); ``points`` (G, n_inputs):
    constant inputs drawn from the identification record (multi-valued inputs at each of their values)
    where the equilibria were checked; ``stable_before``/``stable_after`` (G,): a stable equilibrium exists.
    """

    result: RefineResult
    points: np.ndarray
    stable_before: np.ndarray
    stable_after: np.ndarray

    @property
    def stability_domain_changed(self) -> bool:
        """True when some constant-input point changed between stable and unstable."""
        return bool(np.any(self.stable_before != self.stable_after))

    def summary(self) -> dict[str, Any]:
        """The refinement's figures and the stability fractions before/after (JSON-safe)."""
        return {
            **self.result.summary(),
            "stability_points": int(self.points.shape[0]),
            "stable_fraction_before": float(np.mean(self.stable_before)) if self.points.size else None,
            "stable_fraction_after": float(np.mean(self.stable_after)) if self.points.size else None,
            "stability_domain_changed": self.stability_domain_changed,
        }


def stability_points(U: np.ndarray, multi_valued: Sequence[bool], n: int = STABILITY_POINTS) -> np.ndarray:
    """(G, n_inputs) constant inputs: ``n`` rows spread over the identification inputs ``U`` (N, n_inputs), every
    multi-valued input (``multi_valued`` (n_inputs,) flags) at each of its non-zero values."""
    U = np.asarray(U, dtype=float)
    rows = U[np.unique(np.linspace(0, len(U) - 1, min(n, len(U))).round().astype(int))]
    for j in np.flatnonzero(np.asarray(multi_valued, dtype=bool)):
        values = [v for v in np.unique(U[:, j]) if v != 0.0] or [0.0]
        rows = np.concatenate([np.where(np.arange(U.shape[1]) == j, v, rows) for v in values])
    return rows


def stress_inputs(U: np.ndarray, multi_valued: Sequence[bool], scale: float = STRESS_SCALE) -> np.ndarray:
    """(N, n_inputs) identification inputs ``U`` with every continuous input (``multi_valued`` (n_inputs,) False)
    times ``scale``."""
    U = np.array(U, dtype=float)
    U[:, ~np.asarray(multi_valued, dtype=bool).reshape(U.shape[1])] *= scale
    return U


def stress_peak(
    model: PolynomialNARX, U: np.ndarray, y0: np.ndarray, y_max: float, bound: float = STRESS_BOUND
) -> float:
    """max|ŷ| / ``y_max`` of ``model``'s free run on the stress inputs ``U`` (N, n_inputs) from the measured
    outputs ``y0`` (its first max_lag samples are read); inf beyond ``bound``·y_max."""
    run = model.simulate(U, y0[: model.max_lag], bound=bound * y_max)
    return float("inf") if run.diverged else float(np.max(np.abs(run.y))) / y_max


def _kept_start(res: RefineResult, why: str) -> RefineResult:
    """``res`` with the start as its model (nothing accepted), the after-figures set to the before-figures."""
    return dataclasses.replace(
        res,
        model=res.start,
        improved=False,
        success=False,
        free_run_rrse_after=res.free_run_rrse_before,
        one_step_rrse_after=res.one_step_rrse_before,
        message=f"{res.message}; {why}",
    )


def safeguarded_refinement(
    model: PolynomialNARX,
    U: np.ndarray,
    y: np.ndarray,
    multi_valued: Sequence[bool],
    *,
    max_nfev: int,
    ridge: float,
    stress: float = STRESS_SCALE,
    shooting: int = 0,
    edge_limit: float = AMPLIFICATION_LIMIT,
) -> RefineResult:
    """Refinement on the identification inputs ``U`` (N, n_inputs) and output ``y`` (N,) with the extrapolation
    safeguard (module docstring): the first ridge of ``ridge`` followed by the larger ``RIDGE_LADDER`` entries
    whose refined model passes the stress test. ``multi_valued`` (n_inputs,): the inputs the stress record leaves
    as they are. ``seconds``, ``nfev`` and ``njev`` of the result cover every rung tried. ``stress``: the stress
    record's factor on every continuous input; 0 turns the safeguard off (one refinement at ``ridge``).
    ``shooting`` > 0: the multi-step objective over segments of that many samples (``refine_simulation(shooting=)``;
    0: the free run alone). ``edge_limit``: the refined model's edge amplification on the stress record must stay
    within the larger of it and the start's (0: no edge test)."""
    opts = {"max_nfev": max_nfev, "shooting": int(shooting) if shooting else None}
    scale = nonnegative(stress, "stress")
    if scale == 0:
        return refine_simulation(model, U, y, ridge=ridge, **opts)
    U_s = stress_inputs(U, multi_valued, scale)
    y_max = max(float(np.max(np.abs(y))), 1e-300)
    ladder = [float(ridge)] + [r for r in RIDGE_LADDER if r > ridge]
    verdicts: list[str] = []
    totals = {"nfev": 0, "njev": 0}
    t0 = time.perf_counter()
    edge = float(edge_limit) > 0

    def edge_of(m: PolynomialNARX) -> float:
        return edge_amplification(m, U, y, U_s, bound=STRESS_BOUND * y_max) if edge else 1.0

    amp_limit = max(float(edge_limit), edge_of(model)) if edge else float("inf")
    head = f"safeguard ({scale:g}× continuous inputs, bound {STRESS_BOUND:g}·max|y|"
    head += f", edge amplification ≤ {amp_limit:.3g}): " if edge else "): "
    res = None
    for r in ladder:
        res = refine_simulation(model, U, y, ridge=r, **opts)
        totals["nfev"] += res.nfev
        totals["njev"] += res.njev
        peak = stress_peak(res.model, U_s, y, y_max, STRESS_BOUND)
        amp = edge_of(res.model) if np.isfinite(peak) else np.inf
        verdicts.append(
            f"ridge {r:g}: stress peak {peak:.3g}·max|y|" + (f", edge amplification {amp:.3g}" if edge else "")
        )
        if np.isfinite(peak) and amp <= amp_limit:
            return dataclasses.replace(
                res,
                message=f"{res.message}; {head}{', '.join(verdicts)} -> accepted",
                seconds=time.perf_counter() - t0,
                **totals,
            )
    assert res is not None
    res = dataclasses.replace(res, seconds=time.perf_counter() - t0, **totals)
    return _kept_start(res, f"{head}{', '.join(verdicts)} -> no refinement passes, start kept")


def refine_model(
    model: PolynomialNARX,
    U: np.ndarray,
    y: np.ndarray,
    multi_valued: Sequence[bool],
    *,
    max_nfev: int,
    ridge: float,
    stress: float = STRESS_SCALE,
    shooting: int = 0,
    edge_limit: float = AMPLIFICATION_LIMIT,
) -> tuple[PolynomialNARX, RefinementRecord]:
    """Refine ``model`` on the identification inputs ``U`` (N, n_inputs) and output ``y`` (N,) by simulation-error
    minimisation, safeguarded (``multi_valued``, ``stress``, ``shooting``, ``edge_limit`` of
    :func:`safeguarded_refinement`), with
    the stability domain before and after and the covariance at the refined parameters."""
    res = safeguarded_refinement(
        model,
        U,
        y,
        multi_valued,
        max_nfev=max_nfev,
        ridge=ridge,
        stress=stress,
        shooting=shooting,
        edge_limit=edge_limit,
    )
    pts = stability_points(U, multi_valued)
    record = RefinementRecord(res, pts, stability_domain(model, pts), stability_domain(res.model, pts))
    # refined: the Gauss–Newton covariance at the new θ; kept start (same θ): the one-step estimate's
    cov = simulation_error_covariance(res.model, U, y) if res.improved else model.covariance
    return res.model.with_covariance(cov), record


def simulation_error_covariance(model: PolynomialNARX, U: np.ndarray, y: np.ndarray) -> np.ndarray | None:
    """Gauss–Newton covariance σ̂²(JᵀJ)⁻¹ (n, n) of a simulation-error estimate on the inputs ``U`` (N, n_inputs)
    and output ``y`` (N,), J = ∂ŷ_s/∂θ the free-run sensitivities from sample ``max_lag`` (docs/design.md, "Model
    validation: uncertainty"); None where the free run diverges or J is rank-deficient (no covariance is better
    than a wrong one). A ridge towards the start is not part of it (the covariance of the unregularised fit at
    this θ)."""
    L = model.max_lag
    y = np.asarray(y, dtype=float)
    run = free_run_sensitivity(model, U, y[:L])
    if run.diverged or run.S is None:
        return None
    try:
        return jacobian_covariance(run.S[L:], y[L:] - run.y[L:], [str(t) for t in model.terms])
    except ValueError:
        return None
