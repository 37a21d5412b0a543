"""Model choice by free-run error on a held-out record (docs/design.md, "Choices on validation free-run error").

A one-step criterion (AIC, BIC, …) judges a model by its one-step residual variance, which keeps falling as
terms are added; the cap on the size, not the criterion, then stops the growth, and the models are judged
afterwards by a free run. Here the candidates (the nested FROLS models 1..n, the cluster pipeline's nested
models on its genuine pool, the models along a simulation-error search) are each run once, freely, on a
record none of them was fitted on, from its first measured outputs. Among the *bounded* candidates the
smallest model whose free-run RRSE is within ``CHOICE_RTOL`` (5 %) of the best one's is chosen (parsimony: a
few hundred held-out samples do not resolve smaller differences). Bounded:

- the k-step predictions (every k = 1..H from every measured start of the held-out record,
  :mod:`workbench.narx.stability`) stay within the excursion limit;
- where a stress record is given (the identification inputs with the continuous ones scaled, as the
  refinement's safeguard builds it: :func:`workbench.narx.refine.stress_inputs`), the free run on it stays
  within ``stress_bound``·max|y|, and a perturbation of the outputs a prediction starts from grows at most
  ``AMPLIFICATION_LIMIT`` times more within the horizon along that free run than along the identification
  record's (the edge amplification, :func:`workbench.narx.stability.edge_amplification`): the stress record
  has no measured outputs to start k-step predictions from, and a model whose predictions blow up from
  measured starts just outside the identification range (the damper's F(k−1)·|v(k−1)| terms at large |v|) is
  refused there.

Without a bounded candidate the smallest free-run RRSE is taken.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.core.metrics import rrse
from workbench.narx.model import PolynomialNARX
from workbench.narx.refine import STRESS_BOUND, stress_peak
from workbench.narx.stability import AMPLIFICATION_LIMIT, EXCURSION_LIMIT, KSTEP_HORIZON, edge_amplification, excursion

#: the chosen model is the smallest whose held-out free-run RRSE is at most (1 + CHOICE_RTOL) × the best one's
CHOICE_RTOL = 0.05


@dataclass(frozen=True)
class ValidationChoice:
    """The candidates' scores on the held-out record and the choice.

    ``sizes`` (n,): each candidate's number of terms; ``free_run_rrse`` (n,): its free-run RRSE on the record
    (inf: diverged); ``excursion`` (n,): the span of its k-step predictions (k = 1..``horizon``) over the
    measured span; ``stress_peak`` (n,): max|ŷ|/max|y| of its free run on the stress record (inf beyond the
    bound; 0 without a stress record); ``amplification`` (n,): its edge amplification on the stress record (1
    without one), bounded at most ``amplification_limit`` (0: not tested); ``chosen``: the index chosen;
    ``criterion_index``: the index an information criterion chose (``criterion``), reported beside; ``record``: which record was held out, in words; ``rtol``: the
    chosen model is the smallest bounded one within (1 + rtol) × the best free-run RRSE.
    """

    sizes: np.ndarray
    free_run_rrse: np.ndarray
    excursion: np.ndarray
    stress_peak: np.ndarray
    chosen: int
    criterion: str
    criterion_index: int
    record: str
    horizon: int
    limit: float
    samples: tuple[int, int] = field(default=(0, 0))
    rtol: float = CHOICE_RTOL
    amplification: np.ndarray | None = None
    amplification_limit: float = AMPLIFICATION_LIMIT

    def __post_init__(self) -> None:
        if self.amplification is None:
            object.__setattr__(self, "amplification", np.ones(len(self.sizes)))

    @property
    def amplified(self) -> np.ndarray:
        """(n,) the candidate's edge amplification passes the limit (never without the edge test)."""
        return (self.amplification_limit > 0) & (np.asarray(self.amplification) > self.amplification_limit)

    @property
    def bounded(self) -> np.ndarray:
        """(n,) the candidate's free run and k-step predictions stay bounded on the record."""
        near = np.isfinite(self.free_run_rrse) & (self.excursion <= self.limit) & np.isfinite(self.stress_peak)
        return near & ~self.amplified

    @property
    def edge_refused(self) -> int:
        """Candidates the edge test alone counts as unbounded (bounded by every other test)."""
        near = np.isfinite(self.free_run_rrse) & (self.excursion <= self.limit) & np.isfinite(self.stress_peak)
        return int(np.sum(near & self.amplified))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe record (summary.json ``selection.choice``)."""
        return {
            "chosen_by": "validation free-run RRSE",
            "record": self.record,
            "samples": list(self.samples),
            "horizon": self.horizon,
            "excursion_limit": self.limit,
            "rtol": self.rtol,
            "chosen_size": int(self.sizes[self.chosen]),
            "chosen_free_run_rrse": float(self.free_run_rrse[self.chosen]),
            "criterion": self.criterion,
            "criterion_size": int(self.sizes[self.criterion_index]),
            "criterion_free_run_rrse": float(self.free_run_rrse[self.criterion_index]),
            "sizes": [int(s) for s in self.sizes],
            "free_run_rrse": [float(v) for v in self.free_run_rrse],
            "excursion": [float(v) for v in self.excursion],
            "stress_peak": [float(v) for v in self.stress_peak],
            "amplification": [float(v) for v in np.asarray(self.amplification)],
            "amplification_limit": self.amplification_limit,
            "edge_refused": self.edge_refused,
            "bounded": [bool(v) for v in self.bounded],
        }


def score(
    model: PolynomialNARX, U: np.ndarray, y: np.ndarray, skip: int, horizon: int, bound: float
) -> tuple[float, float]:
    """(free-run RRSE, k-step excursion) of ``model`` on inputs ``U`` (N, n_inputs), output ``y`` (N,), the RRSE
    from sample ``skip`` (≥ the model's max_lag); the free run starts from y(0..max_lag−1), the k-step
    predictions (k = 1..min(``horizon``, N − max_lag − 1)) from every measured start; |ŷ| > ``bound``: diverged."""
    run = model.simulate(U, y[: model.max_lag], bound=bound)
    if run.diverged:
        return float("inf"), float("inf")
    return rrse(y, run.y, skip), kstep_excursion(model, U, y, horizon, bound)


def kstep_excursion(model: PolynomialNARX, U: np.ndarray, y: np.ndarray, horizon: int, bound: float) -> float:
    """The excursion of ``model``'s k-step predictions (k = 1..min(``horizon``, N − max_lag − 1)) from every
    start of the output ``y`` (N,) on inputs ``U`` (N, n_inputs) (:func:`~workbench.narx.stability.excursion`)."""
    L = model.max_lag
    H = min(int(horizon), U.shape[0] - L - 1)
    if H < 1:
        return 1.0
    pred = model.predict_horizons(U, y, range(2, H + 1), bound=bound) if H > 1 else {}
    pred[1] = model.predict_one_step(U, y)
    return excursion(pred, y, L)


def choose_on_record(
    models: Sequence[PolynomialNARX],
    U: np.ndarray,
    y: np.ndarray,
    *,
    criterion: str,
    criterion_index: int,
    record: str,
    samples: tuple[int, int] = (0, 0),
    stress: tuple[np.ndarray, np.ndarray] | None = None,
    stress_reference: np.ndarray | None = None,
    stress_bound: float = STRESS_BOUND,
    horizon: int = KSTEP_HORIZON,
    limit: float = EXCURSION_LIMIT,
    rtol: float = CHOICE_RTOL,
    bound_factor: float = 100.0,
    amplification_limit: float = AMPLIFICATION_LIMIT,
) -> ValidationChoice:
    """The :class:`ValidationChoice` among ``models`` (n ≥ 1) on the held-out inputs ``U`` (N, n_inputs) and
    output ``y`` (N,) (module docstring); every candidate is scored from the same sample, the largest max_lag;
    a free run beyond ``bound_factor``·max|y| counts as diverged. ``stress``: (inputs (M, n_inputs), measured
    output (M,)) of the stress record, its initial conditions and max|y| from the output; ``stress_bound``
    its bound; ``stress_reference`` (M, n_inputs): the inputs it was made from (the identification inputs),
    needed with ``stress``; ``amplification_limit`` the largest edge amplification counted as bounded (0: no
    edge test). ``criterion``/``criterion_index``: the information criterion's choice among the same models,
    reported beside; ``record``/``samples``: which record (in words) and its samples in the identification
    record."""
    if not models:
        raise ValueError("no candidate model to choose from")
    if stress is not None and stress_reference is None:
        raise ValueError("a stress record needs stress_reference: the inputs it was made from")
    U = np.asarray(U, dtype=float)
    y = np.asarray(y, dtype=float)
    skip = max(m.max_lag for m in models)
    if y.shape[0] <= skip + 1:
        raise ValueError(f"the held-out record has {y.shape[0]} samples, not more than the largest lag {skip} + 1")
    bound = bound_factor * max(float(np.max(np.abs(y))), 1e-300)
    scores = np.array([score(m, U, y, skip, horizon, bound) for m in models])
    peaks, amplified = np.zeros(len(models)), np.ones(len(models))
    if stress is not None:
        Us, ys = stress
        edge = amplification_limit > 0
        y_max = max(float(np.max(np.abs(ys))), 1e-300)
        peaks = np.array([stress_peak(m, Us, ys, y_max, stress_bound) for m in models])
        Ui = np.asarray(stress_reference, dtype=float)
        amplified = np.array(
            [
                (edge_amplification(m, Ui, ys, Us, horizon, stress_bound * y_max) if edge else 1.0)
                if np.isfinite(p)
                else np.inf
                for m, p in zip(models, peaks)
            ]
        )
    sizes = np.array([len(m.terms) for m in models])
    out = ValidationChoice(
        sizes,
        scores[:, 0],
        scores[:, 1],
        peaks,
        0,
        criterion,
        int(criterion_index),
        record,
        int(horizon),
        float(limit),
        samples,
        float(rtol),
        amplified,
        float(amplification_limit),
    )
    ok = out.bounded
    pool = np.flatnonzero(ok) if ok.any() else np.arange(len(models))
    free = out.free_run_rrse[pool]
    best = float(np.min(free))
    if not np.isfinite(best):
        return dataclasses.replace(out, chosen=int(pool[0]))
    near = pool[free <= best * (1.0 + out.rtol)]
    return dataclasses.replace(out, chosen=int(near[np.argmin(sizes[near])]))  # the smallest; ties: the first
