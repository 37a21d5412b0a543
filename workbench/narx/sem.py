"""Simulation-error model selection for polynomial NARX models (Piroddi & Spinelli 2003).

docs/design.md, "Simulation-error methods". The candidates are pre-ranked by ERR on the
one-step problem (FROLS, :mod:`workbench.narx.frols`) and the top ``prerank`` kept. Starting
from the empty model, each step adds the candidate whose model (parameters by one-step least
squares, or a short simulation-error refinement) has the lowest free-run (simulation) MSE on the
identification data, then prunes, one at a time, terms whose removal does not raise it, or raises
it by less than the criterion's penalty of a term (or by an SRR below ``srr_tol``). Every
model reached is scored by an information criterion on the simulation error,
N·ln σ²_sim + penalty(n); the best one is chosen and its parameters refined by
:func:`workbench.narx.refine.refine_simulation`. A model whose free run diverges scores +inf.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.narx.frols import frols
from workbench.narx.model import PolynomialNARX
from workbench.narx.refine import RefineResult, refine_simulation
from workbench.narx.regressors import check_signals, dedupe, regressor_matrix
from workbench.narx.sensitivity import SensitivityKernel
from workbench.narx.terms import Term

SEM_CRITERIA = ("aic", "bic", "aicc")
ESTIMATES = ("ls", "refine")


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
class SEMResult:
    """Outcome of :func:`sem_select`.

    ``model``: the chosen structure with refined parameters (or the one-step LS ones when
    ``refine`` was off or did not improve); ``ls_model``: the same structure with its LS
    parameters; ``history``: every step; ``chosen_step``: index into ``history``;
    ``ranked``: the pre-ranked candidates (ERR order); ``refinement``: the final
    :class:`~workbench.narx.refine.RefineResult` (None if not refined); ``n_evaluations``:
    candidate models simulated; ``n_samples``: residual samples of the MSE; ``success`` is True
    whenever a result is returned (no bounded model raises ValueError), ``message`` says why the
    search stopped.
    """

    model: PolynomialNARX
    ls_model: PolynomialNARX
    success: bool
    message: str
    history: tuple[SEMStep, ...]
    chosen_step: int
    criterion: str
    ranked: tuple[Term, ...]
    refinement: RefineResult | None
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


class _Evaluator:
    """Scores a structure: one-step LS (or short refinement) parameters, free-run MSE from k >= start."""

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
        estimate: str,
        estimate_nfev: int,
    ) -> None:
        self.cand, self.U, self.y, self.output, self.inputs = list(cand), U, y, output, tuple(inputs)
        self.start, self.bound, self.estimate, self.estimate_nfev = start, bound, estimate, estimate_nfev
        self.norms = np.sqrt(np.einsum("ij,ij->j", P, P))
        Pn = P / self.norms
        self.G = Pn.T @ Pn
        self.b = Pn.T @ target
        self.count = 0
        self.cache: dict[tuple[int, ...], tuple[float, np.ndarray]] = {}

    def ls(self, idx: Sequence[int]) -> np.ndarray | None:
        """One-step LS parameters of candidates ``idx`` (normal equations on unit-norm columns)."""
        idx = list(idx)
        G = self.G[np.ix_(idx, idx)]
        try:
            c = np.linalg.cholesky(G)
        except np.linalg.LinAlgError:
            return None
        if np.min(np.diag(c)) ** 2 < 1e-10:  # nearly collinear with the other terms
            return None
        z = np.linalg.solve(c.T, np.linalg.solve(c, self.b[idx]))
        return z / self.norms[idx]

    def __call__(self, idx: Sequence[int]) -> tuple[float, np.ndarray]:
        key = tuple(sorted(idx))
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        self.count += 1
        terms = [self.cand[i] for i in key]
        if not key:
            e = self.y[self.start :]
            out = (float(e @ e) / e.size, np.zeros(0))
            self.cache[key] = out
            return out
        theta = self.ls(key)
        if theta is None:
            out = (float("inf"), np.zeros(len(key)))
            self.cache[key] = out
            return out
        if self.estimate == "refine":
            m = PolynomialNARX(self.output, self.inputs, terms, theta)
            r = refine_simulation(m, self.U, self.y, skip=self.start, max_nfev=self.estimate_nfev)
            theta = np.array(r.model.theta)
        kernel = SensitivityKernel(terms, self.output, self.inputs)
        fr = kernel.run(theta, kernel.input_parts(self.U), self.y[: kernel.max_lag], bound=self.bound, jacobian=False)
        if fr.diverged:
            mse = float("inf")
        else:
            e = fr.y[self.start :] - self.y[self.start :]
            mse = float(e @ e) / e.size
        out = (mse, theta)
        self.cache[key] = out
        return out


def sem_select(
    terms: Sequence[Term | str],
    signals: Mapping[str, np.ndarray],
    output: str,
    inputs: Sequence[str],
    *,
    n_max: int = 10,
    prerank: int = 30,
    criterion: str = "aic",
    estimate: str = "ls",
    estimate_nfev: int = 10,
    refine: bool = True,
    refine_options: Mapping[str, Any] | None = None,
    bound_factor: float = 100.0,
    max_steps: int | None = None,
    start: int | None = None,
    srr_tol: float = 0.0,
) -> SEMResult:
    """Select terms from the pool ``terms`` by simulation error on ``signals`` (name -> (N,)).

    ``n_max``: largest model size; ``prerank``: candidates kept after ERR ranking (one-step
    FROLS); ``criterion``: "aic" | "bic" | "aicc" on the simulation MSE; ``estimate``: candidate
    parameters by one-step "ls" or "refine" (``estimate_nfev`` simulation-error evaluations);
    ``refine``: refine the chosen model (``refine_options`` of
    :func:`~workbench.narx.refine.refine_simulation`); ``bound_factor``: divergence at
    ``bound_factor``·max|y|; ``max_steps``: add/prune actions at most (default 4·n_max);
    ``start``: first residual sample (default the pool's largest lag); ``srr_tol``: stop growing
    when the best addition's simulation error reduction ratio, SRR = (MSE_before - MSE_after) /
    mean(y²) (Piroddi & Spinelli 2003), is below it (0: grow to ``n_max``).

    Under equation-error noise the simulation error is coloured, so N ln σ²_sim over-rewards
    spurious terms (every information criterion keeps growing); ``srr_tol`` then does the sizing.
    """
    t0 = time.perf_counter()
    crit = str(criterion).lower()
    if crit not in SEM_CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; allowed: {list(SEM_CRITERIA)}")
    if not (np.isfinite(srr_tol) and srr_tol >= 0.0):
        raise ValueError(f"srr_tol must be a finite number >= 0, got {srr_tol!r}")
    if estimate not in ESTIMATES:
        raise ValueError(f"unknown estimate {estimate!r}; allowed: {list(ESTIMATES)}")
    for key, v in (("n_max", n_max), ("prerank", prerank), ("estimate_nfev", estimate_nfev)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{key} must be a positive integer, got {v!r}")
    pool = [t if isinstance(t, Term) else Term.parse(t) for t in terms]
    if not pool:
        raise ValueError("the candidate pool is empty")
    N = check_signals(signals)
    missing = [s for s in [output, *inputs] if s not in signals]
    if missing:
        raise ValueError(f"signals lack {missing}; given {sorted(signals)}")
    y = np.asarray(signals[output], dtype=float)
    U = np.column_stack([np.asarray(signals[s], dtype=float) for s in inputs]) if inputs else np.zeros((N, 0))
    L = max([1] + [t.max_lag for t in pool])
    start = L if start is None else int(start)
    if start < L:
        raise ValueError(f"start={start} is smaller than the pool's largest lag {L}")
    P = regressor_matrix(pool, signals, start=start, validate=False)
    target = y[start:]
    rep = dedupe(pool, P)
    kept = list(rep.kept)
    P, pool = P[:, kept], [pool[i] for i in kept]
    zero = np.flatnonzero(~np.any(P, axis=0))
    if zero.size:
        nz = [j for j in range(P.shape[1]) if j not in set(zero.tolist())]
        P, pool = P[:, nz], [pool[j] for j in nz]
    order = frols(P, target, pool, n_terms=min(int(prerank), len(pool)), criterion="aic", check_duplicates=False)
    cols = list(order.indices)
    ranked = tuple(pool[j] for j in cols)
    bound = float(bound_factor) * max(float(np.max(np.abs(y))), 1e-300)
    ev = _Evaluator(
        ranked, np.asfortranarray(P[:, cols]), target, U, y, output, inputs, start, bound, estimate, int(estimate_nfev)
    )
    n_res = target.size
    power = max(float(target @ target) / n_res, np.finfo(float).tiny)
    max_steps = 4 * int(n_max) if max_steps is None else int(max_steps)

    current: list[int] = []
    mse, th = ev(current)
    history = [SEMStep(0, "start", None, (), th, mse, sim_criterion(crit, mse, 0, n_res))]
    visited: set[tuple[int, ...]] = {()}
    message = f"reached n_max={n_max} terms"
    step = 0

    def record(action: str, term: int, idx: list[int], mse: float, theta: np.ndarray) -> None:
        key = tuple(sorted(idx))
        history.append(
            SEMStep(
                len(history),
                action,
                ranked[term],
                tuple(ranked[i] for i in key),
                theta,
                mse,
                sim_criterion(crit, mse, len(key), n_res),
            )
        )

    while True:
        if len(current) >= n_max:
            break
        if step >= max_steps:
            message = f"stopped after max_steps={max_steps} add/prune actions"
            break
        scores = []
        for j in range(len(ranked)):
            if j in current:
                continue
            trial = tuple(sorted(current + [j]))
            if trial in visited:
                continue
            scores.append((ev(list(trial))[0], j))
        finite = [s for s in scores if np.isfinite(s[0])]
        if not finite:
            message = "no candidate left whose model stays bounded in free run" if scores else "no candidate left"
            break
        new_mse, j = min(finite)
        srr = (mse - new_mse) / power
        if srr_tol > 0.0 and not srr >= srr_tol:
            message = f"best addition {str(ranked[j])!r} has SRR {srr:.3g} < srr_tol={srr_tol:g}"
            break
        mse = new_mse
        current = sorted(current + [j])
        visited.add(tuple(current))
        step += 1
        record("added", j, current, mse, ev(current)[1])
        while len(current) > 1 and step < max_steps:  # prune, never the term just added
            trials = []
            for i in current:
                if i == j:
                    continue
                rest = [c for c in current if c != i]
                trials.append((ev(rest)[0], i))
            if not trials:
                break
            m_rm, i_rm = min(trials)
            n_rm = len(current) - 1
            worse = (m_rm - mse) / power  # SRR of the term: how much its removal raises the MSE
            if not (
                m_rm <= mse
                or sim_criterion(crit, m_rm, n_rm, n_res) <= sim_criterion(crit, mse, n_rm + 1, n_res)
                or (srr_tol > 0.0 and worse < srr_tol)
            ):
                break
            current = [c for c in current if c != i_rm]
            mse = m_rm
            visited.add(tuple(current))
            step += 1
            record("pruned", i_rm, current, mse, ev(current)[1])

    crits = np.array([s.criterion for s in history])
    chosen = int(np.argmin(crits)) if np.any(np.isfinite(crits[1:])) else 0
    best = history[chosen]
    if not best.terms:
        raise ValueError("simulation-error selection found no bounded model with at least one term")
    ls_model = PolynomialNARX(output, inputs, best.terms, best.theta)
    model, refinement = ls_model, None
    if refine:
        opts = {"skip": start, "bound_factor": bound_factor, **dict(refine_options or {})}
        refinement = refine_simulation(ls_model, U, y, **opts)
        model = refinement.model
    return SEMResult(
        model,
        ls_model,
        True,
        message,
        tuple(history),
        chosen,
        crit,
        ranked,
        refinement,
        ev.count,
        n_res,
        time.perf_counter() - t0,
        rep.removed,
    )
