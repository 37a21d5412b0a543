"""Simulation-error model selection for polynomial NARX models (Piroddi & Spinelli 2003).

docs/design.md, "Simulation-error methods". The candidates are pre-ranked by ERR on the
one-step problem (FROLS, :mod:`workbench.narx.frols`) and the top ``prerank`` kept. Starting
from the empty model, each step adds the candidate whose model (parameters by one-step least
squares) has the lowest free-run (simulation) MSE on the identification data, then prunes, one at a time, terms whose removal does not raise it, or raises
it by less than the criterion's penalty of a term (or by an SRR below ``srr_tol``). Every
model reached is scored by an information criterion on the simulation error,
N·ln σ²_sim + penalty(n); the best one is chosen, with its least-squares parameters (a pipeline refines them
afterwards in its ``refinement`` part, :func:`workbench.narx.refine.refine_model`). A model whose free run
diverges scores +inf.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.core.lazy import lazy
from workbench.core.progress import Progress
from workbench.narx.freerun import recursion_tables, run_recursion_error
from workbench.narx.frols import frols
from workbench.narx.model import PolynomialNARX
from workbench.narx.output_functions import names_of, output_key
from workbench.narx.pool import CandidatePool, build_pool
from workbench.narx.regressors import check_signals, regressor_matrix
from workbench.narx.screening import TRUST, FirstOrderScreen
from workbench.narx.terms import Term

SEM_CRITERIA = ("aic", "bic", "aicc")
#: bounded candidate models simulated exactly per step after the first-order screen (0: all)
SCREEN = 8
#: the screen starts once the model has this many terms (before, every candidate is simulated: small models
#: run fast, and their estimates are the least reliable: e.g. a first output term added to an input-only
#: model, whose error no estimate seen so far measures)
SCREEN_FROM = 3
#: smallest relative margin above the best exact MSE within which a trusted estimate gets a free run
MARGIN = 1e-3
#: the margin in units of the largest pessimism of a trusted estimate seen in the search
SAFETY = 3.0
#: smallest squared pivot of the Cholesky factor of a candidate model's Gram matrix (unit-norm columns)
MIN_PIVOT = 1e-10
#: samples per chunk of a candidate's free run; its SSE is compared with the step's best after each chunk
CHUNK = 4096

log = logging.getLogger(__name__)
compiled = lazy("workbench.narx._compiled")


def sim_criterion(name: str, sigma2: float, n_terms: int, n_samples: int) -> float:
    """N ln σ² + penalty: ``aic`` 2n, ``bic`` n ln N, ``aicc`` 2n + 2n(n+1)/(N-n-1); inf if σ² is."""
    if not np.isfinite(sigma2):
        return float("inf")
    base = n_samples * np.log(max(sigma2, np.finfo(float).tiny))
    if name == "aic":
        return float(base + 2.0 * n_terms)
    if name == "bic":
        return float(base + n_terms * np.log(n_samples))
    if name == "aicc":
        d = n_samples - n_terms - 1.0
        return float(base + 2.0 * n_terms + (2.0 * n_terms * (n_terms + 1.0) / d if d > 0 else np.inf))
    raise ValueError(f"unknown criterion {name!r}; allowed: {list(SEM_CRITERIA)}")


@dataclass(frozen=True)
class SEMStep:
    """One step of the search: ``action`` "start" | "added" | "pruned" of ``term``; the model
    after it (``terms``, ``theta``), its simulation MSE ``mse`` (inf if diverged) and ``criterion``."""

    step: int
    action: str
    term: Term | None
    terms: tuple[Term, ...]
    theta: np.ndarray = field(repr=False)
    mse: float
    criterion: float

    def to_dict(self) -> dict[str, Any]:
        """The step as a JSON-safe row (action, term, terms, simulation MSE, criterion)."""
        return {
            "step": self.step,
            "action": self.action,
            "term": None if self.term is None else str(self.term),
            "terms": [str(t) for t in self.terms],
            "mse": self.mse,
            "criterion": self.criterion,
        }


@dataclass(frozen=True)
class SearchStop:
    """Why the search stops instead of adding a term (the message of :attr:`SEMResult.message`)."""

    reason: str


@dataclass(frozen=True)
class SEMResult:
    """Outcome of :func:`sem_select`.

    ``model``: the chosen structure with its one-step least-squares parameters; ``history``: every
    step; ``chosen_step``: index into ``history``; ``ranked``: the pre-ranked candidates (ERR order);
    ``n_evaluations``: candidate models simulated; ``n_samples``: residual samples of the MSE; ``success`` is True
    whenever a result is returned (no bounded model raises ValueError), ``message`` says why the
    search stopped.
    """

    model: PolynomialNARX
    success: bool
    message: str
    history: tuple[SEMStep, ...]
    chosen_step: int
    criterion: str
    ranked: tuple[Term, ...]
    n_evaluations: int
    n_samples: int
    seconds: float
    dedupe_removed: tuple[tuple[Term, Term], ...] = ()

    @property
    def terms(self) -> tuple[Term, ...]:
        """The chosen model's terms."""
        return self.model.terms

    def history_table(self) -> list[dict[str, Any]]:
        """Every step of the selection as JSON-safe rows (:meth:`SEMStep.to_dict`)."""
        return [s.to_dict() for s in self.history]


def candidate_input_parts(cand: Sequence[Term], output: str, inputs: Sequence[str], U: np.ndarray) -> np.ndarray:
    """The input part of every candidate (its factors of the inputs; 1 for none) at every sample k = 0..N-1,
    C-contiguous (N, M): row k is valid for a term from k >= its largest input lag (inputs before sample 0 read
    as 0), so any structure's free run from its own max_lag reads valid rows."""
    parts = [t.without((output, *names_of(output))) for t in cand]
    pad = max([0] + [t.max_lag for t in parts])
    sig = {name: np.concatenate([np.zeros(pad), U[:, i]]) for i, name in enumerate(inputs)}
    if not inputs:
        return np.ones((U.shape[0], len(parts)))
    return np.ascontiguousarray(regressor_matrix(parts, sig, start=pad, validate=False))


class _Evaluator:
    """Scores a structure: one-step LS parameters, free-run MSE from k >= start.

    ``score(idx, limit)`` stops a free run as soon as its MSE is certain to exceed ``limit`` (returns a value
    above it, not cached as exact); the exact results are cached by structure.
    """

    def __init__(
        self,
        cand: Sequence[Term],
        P: np.ndarray,
        target: np.ndarray,
        U: np.ndarray,
        y: np.ndarray,
        output: str,
        inputs: Sequence[str],
        start: int,
        bound: float,
    ) -> None:
        self.cand, self.U, self.output, self.inputs = list(cand), U, output, tuple(inputs)
        self.y = np.ascontiguousarray(y, dtype=float)
        self.start, self.bound = start, bound
        self.norms = np.sqrt(np.einsum("ij,ij->j", P, P))
        Pn = P / self.norms
        self.G = np.ascontiguousarray(Pn.T @ Pn)
        self.b = np.ascontiguousarray(Pn.T @ target)
        self.n_res = target.size
        self.count = 0
        self.stopped_early = 0
        self.cache: dict[tuple[int, ...], tuple[float, np.ndarray]] = {}
        self.free_runs: dict[tuple[int, ...], np.ndarray] = {}  # of the cached structures, while needed
        self.X = candidate_input_parts(self.cand, output, self.inputs, U)
        self.keys = [output_key(t.factors, output) for t in self.cand]

    def ls(self, idx: Sequence[int]) -> np.ndarray | None:
        """One-step LS parameters of candidates ``idx`` (normal equations on unit-norm columns, a compiled
        Cholesky solve: thousands of them per search); None when the Gram matrix of ``idx`` is not positive
        definite or a pivot is below 1e-10 (a term nearly collinear with the others)."""
        cols = np.asarray(idx, dtype=np.int64)
        z = np.empty(cols.shape[0])
        if not compiled.subset_cholesky_solve(self.G, cols, self.b, MIN_PIVOT, z):
            return None
        return z / self.norms[cols]

    def __call__(self, idx: Sequence[int]) -> tuple[float, np.ndarray]:
        """(MSE, θ) of the structure ``idx`` (exact; inf if its free run diverges or LS is singular)."""
        mse, theta = self.score(idx, float("inf"))
        return float("inf") if mse is None else mse, theta

    def score(self, idx: Sequence[int], limit: float) -> tuple[float | None, np.ndarray]:
        """(MSE, θ), the free run stopped once the MSE is certain to exceed ``limit``: MSE None then (and
        nothing cached). A structure simulated to the end keeps its free run in ``free_runs``."""
        key = tuple(sorted(idx))
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        self.count += 1
        theta = self.ls(key) if key else np.zeros(0)
        if theta is None:
            out = (float("inf"), np.zeros(len(key)))
            self.cache[key] = out
            return out
        sse, y_free = self._free_run(key, theta, limit * self.n_res)
        if np.isfinite(sse) and y_free is None:  # stopped early: only a lower bound
            self.stopped_early += 1
            return None, theta
        out = (sse / self.n_res, theta)
        self.cache[key] = out
        if y_free is not None:
            self.free_runs[key] = y_free
        return out

    def _free_run(self, key: tuple[int, ...], theta: np.ndarray, limit: float) -> tuple[float, np.ndarray | None]:
        """(SSE, ŷ) of the structure ``key``: the compiled free run (docs/design.md, "The compiled free run")
        from its own max_lag, stopped after the chunk of :data:`CHUNK` samples that takes the SSE beyond ``limit``
        (ŷ None, SSE a lower bound); (inf, None) if it diverges."""
        if not key:  # the empty model: ŷ = 0 after the initial conditions
            e = self.y[self.start :]
            return float(e @ e), np.concatenate([self.y[: self.start], np.zeros(e.size)])
        tables = recursion_tables([self.keys[i] for i in key], key)
        L = max([1] + [self.cand[i].max_lag for i in key])
        out = np.full(self.y.shape[0], np.nan)
        out[:L] = self.y[:L]
        bound = min(self.bound, sys.float_info.max)
        run = run_recursion_error(tables, self.X, 0, theta, out, self.y, L, self.start, CHUNK, bound, limit)
        if run.diverged:
            return float("inf"), None
        return (run.sse, None) if run.stopped else (run.sse, out)

    def free_run(self, idx: Sequence[int]) -> np.ndarray | None:
        """The free run (N,) of the structure ``idx`` with its parameters (None if it diverges)."""
        key = tuple(sorted(idx))
        y_free = self.free_runs.get(key)
        if y_free is None:
            mse, theta = self(key)
            if np.isfinite(mse):
                y_free = self._free_run(key, theta, float("inf"))[1]
        return y_free


class _Search:
    """The add/prune search of :func:`sem_select` over the pre-ranked candidates ``ranked``.

    ``screen`` > 0: once the model has a term, only the ``screen`` candidate models (bounded ones; more
    when some diverge) that the first-order estimate (:class:`~workbench.narx.screening.FirstOrderScreen`)
    ranks best are simulated exactly, every step; 0 simulates all. Every exact free run stops once it
    cannot beat the best of its step (or, pruning, pass the removal test).
    """

    def __init__(
        self,
        ev: _Evaluator,
        screen: FirstOrderScreen | None,
        n_screen: int,
        ranked: Sequence[Term],
        crit: str,
        power: float,
        srr_tol: float,
        initial: Sequence[int] = (),
    ) -> None:
        self.ev, self.screener, self.n_screen, self.ranked = ev, screen, n_screen, tuple(ranked)
        self.crit, self.power, self.srr_tol, self.n_res = crit, power, srr_tol, ev.n_res
        self.current: list[int] = sorted(initial)
        self.mse, theta = ev(tuple(self.current))
        start = tuple(self.ranked[i] for i in self.current)
        self.history = [SEMStep(0, "start", None, start, theta, self.mse, self.criterion(self.mse, len(start)))]
        self.visited: set[tuple[int, ...]] = {(), tuple(self.current)}
        self.steps = 0
        self.counts = {"near": 0, "far": 0, "screened out": 0}  # candidate models by how they were scored
        self.pessimism = 0.0  # largest (estimate - exact) / exact MSE of a trusted estimate seen

    def criterion(self, mse: float, n: int) -> float:
        return sim_criterion(self.crit, mse, n, self.n_res)

    def record(self, action: str, term: int, idx: list[int], mse: float) -> None:
        key = tuple(sorted(idx))
        self.current, self.mse = sorted(idx), mse
        self.visited.add(key)
        self.steps += 1
        theta = self.ev(key)[1]
        self.history.append(
            SEMStep(
                len(self.history),
                action,
                self.ranked[term],
                tuple(self.ranked[i] for i in key),
                theta,
                mse,
                self.criterion(mse, len(key)),
            )
        )

    def _order(
        self, trials: list[tuple[tuple[int, ...], int]]
    ) -> tuple[list[tuple[tuple[int, ...], int]], set[int], dict[int, float]]:
        """``trials`` (structure, term) in the order to simulate them, best first-order estimate first, the
        terms whose estimate is not to be trusted (too far from the current model: always simulated) and
        the estimated MSE of each term's model.

        Also drops the free runs of earlier steps (only the current model's is needed: it is the screen's
        expansion point)."""
        key = tuple(self.current)
        y_free = self.ev.free_run(key) if self.screener is not None else None
        self.ev.free_runs = {} if y_free is None else {key: y_free}
        if y_free is None or not self.current or len(trials) <= 1:
            return trials, {term for _, term in trials}, {}
        self.screener.linearise(key, self.ev(key)[1], y_free)
        models, usable = [], []
        for trial, term in trials:
            theta = self.ev.ls(trial)
            if theta is not None:  # a singular one scores inf: not worth a free run
                models.append((trial, theta))
                usable.append((trial, term))
        if not models:
            return trials, {term for _, term in trials}, {}
        est, step = self.screener.predict(models)
        order = np.argsort(est, kind="stable")
        near = [i for i in order if step[i] <= TRUST]
        far = [i for i in order if not step[i] <= TRUST]
        # the best trusted estimate first (its exact error caps the others' free runs), then the far ones
        ordered = [usable[i] for i in near[:1] + far + near[1:]]
        mse = {usable[i][1]: float(est[i]) / self.n_res for i in range(len(usable))}
        return ordered, {usable[i][1] for i in far}, mse

    def best_of(
        self, trials: list[tuple[tuple[int, ...], int]], limit: float = float("inf")
    ) -> tuple[float, int] | None:
        """The lowest (MSE, term) among ``trials`` with MSE <= ``limit`` (None if none): exact free runs in
        screened order, each stopped once it cannot win. When screening: every candidate too far from the
        current model for the estimate, and of the others those whose estimate is within the margin
        (:meth:`margin`) of the best exact MSE so far, at most ``n_screen`` bounded ones."""
        ordered, far, est = self._order(trials)
        screening = self.screener is not None and len(self.current) >= SCREEN_FROM and self.n_screen > 0
        best: tuple[float, int] | None = None
        bounded = 0
        for trial, term in ordered:
            near = term not in far
            if screening and near and best is not None:
                if bounded >= self.n_screen or est[term] > best[0] * (1.0 + self.margin()):
                    self.counts["screened out"] += 1
                    continue
            self.counts["near" if near else "far"] += 1
            cap = limit if best is None else min(limit, best[0])
            mse = self.ev.score(trial, cap)[0]
            if mse is not None and not np.isfinite(mse):
                continue  # diverged (or singular)
            bounded += near
            if mse is not None and near and term in est and mse > 0.0:
                self.pessimism = max(self.pessimism, (est[term] - mse) / mse)
            if mse is not None and mse <= cap and (best is None or (mse, term) < best):
                best = (mse, term)
        return best

    def margin(self) -> float:
        """Relative margin above the best exact MSE within which a trusted estimate still gets a free run:
        :data:`SAFETY` times the largest pessimism (estimate above the exact MSE, relative) seen so far,
        at least :data:`MARGIN`."""
        return max(MARGIN, SAFETY * self.pessimism)

    def add(self) -> int | SearchStop:
        """One addition (the best candidate): its index into ``ranked``, or the :class:`SearchStop` saying why the
        search must stop instead."""
        trials = []
        for j in range(len(self.ranked)):
            trial = tuple(sorted([*self.current, j]))
            if j not in self.current and trial not in self.visited:
                trials.append((trial, j))
        best = self.best_of(trials)
        if best is None:
            return SearchStop(
                "no candidate left whose model stays bounded in free run" if trials else "no candidate left"
            )
        new_mse, j = best
        srr = (self.mse - new_mse) / self.power
        if self.srr_tol > 0.0 and not srr >= self.srr_tol:
            return SearchStop(f"best addition {str(self.ranked[j])!r} has SRR {srr:.3g} < srr_tol={self.srr_tol:g}")
        self.record("added", j, [*self.current, j], new_mse)
        return j

    def removal_limit(self) -> float:
        """The largest MSE after removing a term that the pruning test can accept (with a rounding margin)."""
        n = len(self.current)
        limit = self.mse
        crit = self.criterion(self.mse, n)
        if np.isfinite(crit):  # N ln m + pen(n-1) <= crit  <=>  m <= exp((crit - pen(n-1)) / N)
            limit = max(limit, float(np.exp(min((crit - self.criterion(1.0, n - 1)) / self.n_res, 700.0))))
        elif crit == float("inf") and np.isfinite(self.mse):
            limit = float("inf")
        if self.srr_tol > 0.0:
            limit = max(limit, self.mse + self.srr_tol * self.power)
        return limit * (1.0 + 1e-9)

    def prune(self, added: int, max_steps: int) -> None:
        """Remove, one at a time, terms (never ``added``) whose removal does not raise the MSE, or raises it by
        less than the criterion's penalty of a term (or by an SRR below ``srr_tol``)."""
        while len(self.current) > 1 and self.steps < max_steps:
            trials = [(tuple(c for c in self.current if c != i), i) for i in self.current if i != added]
            if not trials:
                return
            best = self.best_of(trials, self.removal_limit())
            if best is None:
                return
            m_rm, i_rm = best
            n_rm = len(self.current) - 1
            worse = (m_rm - self.mse) / self.power  # SRR of the term: how much its removal raises the MSE
            if not (
                m_rm <= self.mse
                or self.criterion(m_rm, n_rm) <= self.criterion(self.mse, n_rm + 1)
                or (self.srr_tol > 0.0 and worse < self.srr_tol)
            ):
                return
            self.record("pruned", i_rm, [c for c in self.current if c != i_rm], m_rm)

    def run(self, n_max: int, max_steps: int, progress: Progress | None) -> str:
        """Grow to ``n_max`` terms (pruning after every addition) or ``max_steps`` actions; the stop message."""
        while True:
            if len(self.current) >= n_max:
                return f"reached n_max={n_max} terms"
            if self.steps >= max_steps:
                return f"stopped after max_steps={max_steps} add/prune actions"
            size = len(self.current)
            added = self.add()
            if isinstance(added, SearchStop):
                return added.reason
            self.prune(added, max_steps)
            if progress is not None:  # work: n + 1 units per addition to n terms; what is left to reach n_max
                left = sum(range(len(self.current) + 1, n_max + 1))
                progress.set_total(progress.done + size + 1 + left)
                progress.advance(size + 1, detail=f"{len(self.current)} terms, simulation MSE {self.mse:.4g}")


def _check_options(criterion: str, srr_tol: float, counts: Mapping[str, Any]) -> str:
    crit = str(criterion).lower()
    if crit not in SEM_CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; allowed: {list(SEM_CRITERIA)}")
    if not (np.isfinite(srr_tol) and srr_tol >= 0.0):
        raise ValueError(f"srr_tol must be a finite number >= 0, got {srr_tol!r}")
    for key, v in counts.items():
        low = 0 if key == "screen" else 1
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < low:
            what = "an integer >= 0" if low == 0 else "a positive integer"
            raise ValueError(f"{key} must be {what}, got {v!r}")
    return crit


@dataclass(frozen=True)
class _Problem:
    """The search's data: signals as arrays, the ERR-ranked candidates and their regressor columns."""

    y: np.ndarray
    U: np.ndarray
    start: int
    pool: list[Term]
    P: np.ndarray  # (N - start, M) columns of ``ranked``
    ranked: tuple[Term, ...]
    removed: tuple[tuple[Term, Term], ...]


def _candidate_pool(
    terms: Sequence[Term | str] | CandidatePool, signals: Mapping[str, np.ndarray], start: int | None
) -> CandidatePool:
    """``terms`` as a deduplicated :class:`CandidatePool` on ``signals`` from sample ``start`` (default the largest
    lag, at least 1); a pool given is used as it is (``start`` None or its own)."""
    if isinstance(terms, CandidatePool):
        if start is not None and int(start) != terms.start:
            raise ValueError(f"start={start} differs from the candidate pool's start {terms.start}")
        return terms
    pool = [t if isinstance(t, Term) else Term.parse(t) for t in terms]
    if not pool:
        raise ValueError("the candidate pool is empty")
    L = max([1] + [t.max_lag for t in pool])
    start = L if start is None else int(start)
    if start < L:
        raise ValueError(f"start={start} is smaller than the pool's largest lag {L}")
    return build_pool(pool, signals, start=start)


def _rank(
    terms: Sequence[Term | str] | CandidatePool,
    signals: Mapping[str, np.ndarray],
    output: str,
    inputs: Sequence[str],
    prerank: int,
    start: int | None,
    initial: Sequence[Term] = (),
) -> _Problem:
    """The pool deduplicated, its all-zero columns dropped, pre-ranked by ERR (one-step FROLS), top ``prerank``,
    and the ``initial`` terms after them where the ranking left them out (ValueError for one not in the pool)."""
    N = check_signals(signals)
    missing = [s for s in [output, *inputs] if s not in signals]
    if missing:
        raise ValueError(f"signals lack {missing}; given {sorted(signals)}")
    y = np.asarray(signals[output], dtype=float)
    U = np.column_stack([np.asarray(signals[s], dtype=float) for s in inputs]) if inputs else np.zeros((N, 0))
    cands = _candidate_pool(terms, signals, start)
    start = cands.start
    P, pool = cands.matrix[:, list(cands.columns)], list(cands.terms)
    nz = np.flatnonzero(np.any(P, axis=0))
    if nz.size < P.shape[1]:
        P, pool = P[:, nz], [pool[j] for j in nz]
    order = frols(P, y[start:], pool, n_terms=min(int(prerank), len(pool)), criterion="aic", check_duplicates=False)
    cols = list(order.indices)
    where = {t: j for j, t in enumerate(pool)}
    missing = [str(t) for t in initial if t not in where]
    if missing:
        raise ValueError(f"initial terms {missing} are not in the candidate pool")
    cols += [where[t] for t in initial if where[t] not in cols]
    return _Problem(
        y, U, start, pool, np.asfortranarray(P[:, cols]), tuple(pool[j] for j in cols), cands.dedupe.removed
    )


def sem_select(
    terms: Sequence[Term | str] | CandidatePool,
    signals: Mapping[str, np.ndarray],
    output: str,
    inputs: Sequence[str],
    *,
    n_max: int = 10,
    prerank: int = 30,
    criterion: str = "aic",
    bound_factor: float = 100.0,
    max_steps: int | None = None,
    start: int | None = None,
    srr_tol: float = 0.0,
    screen: int = SCREEN,
    initial: Sequence[Term | str] = (),
) -> SEMResult:
    """Select terms from the pool ``terms`` by simulation error on ``signals`` (docs/design.md, "Simulation-error
    methods"; Piroddi & Spinelli 2003).

    The candidates' parameters are estimated by one-step least squares; every free run stops as soon as it
    cannot be the step's best. Under equation-error noise the simulation error is coloured, so N ln σ²_sim
    over-rewards spurious terms (every information criterion keeps growing); ``srr_tol`` then does the sizing.
    Progress (steps done, ETA) is logged on ``workbench.narx.sem`` when the search takes more than ~2 s.

    Parameters
    ----------
    terms : sequence of Term or str, or CandidatePool
        The candidate terms, or a :class:`~workbench.narx.pool.CandidatePool` built on ``signals`` (its
        deduplication and start kept).
    signals : mapping of str to ndarray
        The NARX signals, name -> (N,): the output and the inputs (and derived signals the terms use).
    output : str
        The output signal's name.
    inputs : sequence of str
        The input signals' names.
    n_max : int
        Largest model size (>= 1).
    prerank : int
        Candidates kept after ERR ranking on the one-step problem (FROLS, :mod:`workbench.narx.frols`; >= 1).
    criterion : {"aic", "bic", "aicc"}
        The information criterion on the simulation MSE, N ln σ²_sim + penalty(n) (:func:`sim_criterion`).
    bound_factor : float
        A free run diverges beyond ``bound_factor`` · max|y| (it then scores +inf).
    max_steps : int, optional
        Add/prune actions at most (default 4 · ``n_max``).
    start : int, optional
        First residual sample (default the pool's largest lag).
    srr_tol : float
        Stop growing when the best addition's simulation error reduction ratio, SRR = (MSE_before −
        MSE_after) / mean(y²), is below it (0: grow to ``n_max``; finite, >= 0).
    screen : int
        Once the model has :data:`SCREEN_FROM` terms, simulate exactly only the ``screen`` candidate models of
        each step that the first-order (sensitivity) estimate of their simulation error ranks best
        (:mod:`workbench.narx.screening`; 0: simulate every candidate).
    initial : sequence of Term or str
        Terms the search starts from (default: the empty model), e.g. the linear output lags y(k−1..k−n_y): a
        greedy addition cannot see that two output lags together make a lightly damped second-order model,
        while either alone, with least-squares parameters, runs worse than a pure input model (the oscillator's
        measured record, docs/design.md, "Simulation-error methods"). They may be pruned like any other.

    Returns
    -------
    SEMResult
        The chosen model (the history's lowest criterion) with its least-squares parameters, and every step.

    Raises
    ------
    ValueError
        For a bad option (naming it), signals lacking a term's signal, or when no bounded model with at least
        one term is found.
    """
    t0 = time.perf_counter()
    crit = _check_options(criterion, srr_tol, {"n_max": n_max, "prerank": prerank, "screen": screen})
    first = tuple(t if isinstance(t, Term) else Term.parse(t) for t in initial)
    prob = _rank(terms, signals, output, inputs, prerank, start, first)
    y, U, start, ranked = prob.y, prob.U, prob.start, prob.ranked
    target = y[start:]
    bound = float(bound_factor) * max(float(np.max(np.abs(y))), 1e-300)
    ev = _Evaluator(ranked, prob.P, target, U, y, output, inputs, start, bound)
    power = max(float(target @ target) / target.size, np.finfo(float).tiny)
    max_steps = 4 * int(n_max) if max_steps is None else int(max_steps)
    screener = FirstOrderScreen(ranked, output, inputs, U, y, start) if screen and len(ranked) > screen else None
    search = _Search(ev, screener, int(screen), ranked, crit, power, srr_tol, [ranked.index(t) for t in first])
    n_top = min(int(n_max), len(ranked))
    progress = Progress("sem", n_top * (n_top + 1) / 2, log, unit="work units")
    message = search.run(int(n_max), max_steps, progress)
    progress.finish(f"{len(search.current)} terms, {ev.count} candidate models simulated; {message}")
    return _choose(search, prob, output, inputs, message, t0)


def sem_select_from(
    starts: Mapping[str, Sequence[Term | str]],
    terms: Sequence[Term | str] | CandidatePool,
    signals: Mapping[str, np.ndarray],
    output: str,
    inputs: Sequence[str],
    **options: Any,
) -> SEMResult:
    """:func:`sem_select` from each named start (name -> initial terms, e.g. ``{"empty": (), "output_lags":
    ("y(k-1)", "y(k-2)")}``); with more than one, the search whose chosen model has the lowest criterion (ties: the
    first named), its message saying which and every start's criterion, its ``seconds`` every search's."""
    runs = {
        name: sem_select(terms, signals, output, inputs, initial=first, **options) for name, first in starts.items()
    }
    if len(runs) == 1:
        return next(iter(runs.values()))
    score = {name: r.history[r.chosen_step].criterion for name, r in runs.items()}
    best = min(score, key=lambda k: (score[k], list(runs).index(k)))
    others = "; ".join(f"from {k}: {v:.6g}" for k, v in score.items() if k != best)
    res = runs[best]
    note = f"started from {best} (criterion {score[best]:.6g}; {others})"
    return dataclasses.replace(res, message=f"{res.message}; {note}", seconds=sum(r.seconds for r in runs.values()))


def _choose(search: _Search, prob: _Problem, output: str, inputs: Sequence[str], message: str, t0: float) -> SEMResult:
    """The model of the history's lowest criterion, with its least-squares parameters."""
    history = search.history
    crits = np.array([s.criterion for s in history])
    started = bool(history[0].terms) and np.isfinite(crits[0])  # an initial model that runs bounded
    chosen = int(np.argmin(crits)) if started or np.any(np.isfinite(crits[1:])) else 0
    best = history[chosen]
    if not best.terms:
        raise ValueError("simulation-error selection found no bounded model with at least one term")
    return SEMResult(
        model=PolynomialNARX(output, inputs, best.terms, best.theta),
        success=True,
        message=message,
        history=tuple(history),
        chosen_step=chosen,
        criterion=search.crit,
        ranked=prob.ranked,
        n_evaluations=search.ev.count,
        n_samples=search.n_res,
        seconds=time.perf_counter() - t0,
        dedupe_removed=prob.removed,
    )
