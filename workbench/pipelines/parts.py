"""The parts a polynomial pipeline is composed of (docs/design.md, "Pipelines"), as PySINDy composes a model
from an optimizer, a feature library and a differentiation method:

- an **estimator** part, :class:`Estimator`: least squares or extended least squares of the chosen structure;
- a **selection** part: :class:`FROLSSelection` (ERR ordering + information criterion),
  :class:`ClusterSelection` (the term-cluster rule of Martins & Aguirre 2016, sec. 4.2) or
  :class:`SEMSelection` (simulation-error selection, Piroddi & Spinelli 2003); each does its work in
  ``select(pool, signals, spec)``, the same call in every pipeline, on the numerics of ``workbench.narx``;
- a **refinement** part, :class:`Refinement`: the optional simulation-error refinement of the final parameters
  with its extrapolation safeguard (``apply``; all of it in :mod:`workbench.narx.refine`);
- an **output-functions** part, :class:`OutputFunctions`: candidates of the output's own increments, sign(Δy)
  and |Δy| times monomials (docs/design.md, "Output-driven hysteresis"), added to the candidate pool.

Every part is a frozen dataclass checked when it is built (a Hydra config instantiates the parts when it is
composed, before any data is built or model fitted): a ``Literal`` field accepts only its listed values, and a
bad value raises ValueError whose message starts with the field's name (the application prefixes the config
path, e.g. ``catalog.cluster.refinement.mode``). The field names are the names of the numerical core's
arguments (:func:`workbench.narx.frols.frols`, :func:`workbench.narx.estimation.fit_narx`,
:func:`workbench.narx.sem.sem_select`, :func:`workbench.narx.clusters.cluster_selection`,
:func:`workbench.narx.refine.refine_model`), so a key is spelled
the same from the YAML file to the function that uses it. The base, :class:`Part`, lives in
:mod:`workbench.core.parts` (the RBF network's parts share it) and is imported here under its former name.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from workbench.core.parts import Part
from workbench.core.validation import fraction, integer, nonnegative, positive
from workbench.data import Dataset
from workbench.narx.candidates import output_function_lags, output_function_terms
from workbench.narx.choice import CHOICE_RTOL as DEFAULT_CHOICE_RTOL
from workbench.narx.clusters import ClusterSelectionResult, cluster_selection
from workbench.narx.estimation import ELSResult, fit_narx
from workbench.narx.frols import SelectionResult, err_ordering
from workbench.narx.model import PolynomialNARX
from workbench.narx.output_functions import check_functions
from workbench.narx.pool import OUTPUT, CandidatePool, PoolSpec
from workbench.narx.refine import STRESS_SCALE, RefinementRecord, refine_model
from workbench.narx.sem import SEMResult, sem_select_from
from workbench.narx.stability import AMPLIFICATION_LIMIT, KSTEP_HORIZON
from workbench.narx.terms import Term

#: information criteria of the ERR-based selections (``workbench.narx.criteria.CRITERIA``)
Criterion = Literal["aic", "aicc", "bic", "fpe", "lilc"]
#: information criteria on the simulation-error variance (``workbench.narx.sem.SEM_CRITERIA``)
SEMCriterion = Literal["aic", "bic", "aicc"]
#: how the size is read off the criterion curve (``workbench.narx.criteria.RULES``)
Rule = Literal["min", "first_rise"]
#: least squares, or extended least squares with moving-average noise terms
EstimatorMethod = Literal["ls", "els"]
#: which lags of the genuine clusters' signals form the final pool
Lags = Literal["unit", "all"]
#: no refinement, or simulation-error refinement of the final parameters
RefineMode = Literal["none", "simulation"]
#: the model simulation-error selection starts from: empty, or the linear output lags y(k-1..k-ylag)
SEMStart = Literal["empty", "output_lags", "best"]
#: how the model size is chosen: free-run error on a held-out record, or the information criterion alone
ChoiceMode = Literal["validation", "criterion"]
#: ``choice_rtol``'s default: the held-out choice's tolerance (``workbench.narx.choice``)
CHOICE_RTOL = DEFAULT_CHOICE_RTOL
#: the share of the identification record held out (its last samples) for ``choice: validation``
HOLDOUT = 0.2


def check_edge_limit(value: Any) -> None:
    """``edge_limit`` 0 (no edge test) or a number >= 1 (ValueError naming the field)."""
    if nonnegative(value, "edge_limit") != 0 and value < 1:
        raise ValueError(f"edge_limit must be 0 (no edge test) or >= 1, got {value!r}")


def check_choice(part: Any) -> None:
    """``holdout`` in (0, 1) where ``choice`` is ``validation`` (ValueError naming the field)."""
    fraction(part.holdout, "holdout")
    nonnegative(part.choice_rtol, "choice_rtol")
    check_edge_limit(part.edge_limit)
    if part.choice == "validation" and part.holdout <= 0:
        raise ValueError(f"holdout must be in (0, 1) with choice 'validation', got {part.holdout!r}")


@dataclass(frozen=True)
class Estimator(Part):
    """Parameter estimation of a selected structure (:func:`workbench.narx.estimation.fit_narx`).

    Parameters
    ----------
    method : {"els", "ls"}
        ``els``: extended least squares with moving-average noise terms e(k-j), dropped in simulation (paper
        sec. 4.1); ``ls``: ordinary least squares (``n_noise_terms`` is then ignored).
    n_noise_terms : int
        Noise terms chosen by ERR among the noise candidates (>= 0).
    noise_degree : int
        Largest degree of the noise candidates (monomials of e(k-1..noise_lag)).
    noise_lag : int
        Largest lag of the residual e in the noise candidates.
    max_iter : int
        ELS iterations at most.
    tol : float
        ELS stops when the relative change of the equilibrated process parameters falls below ``tol``.
    """

    method: EstimatorMethod = "els"
    n_noise_terms: int = 3
    noise_degree: int = 1
    noise_lag: int = 3
    max_iter: int = 20
    tol: float = 1e-6

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        integer(self.n_noise_terms, "n_noise_terms", 0)
        integer(self.noise_degree, "noise_degree", 1)
        integer(self.noise_lag, "noise_lag", 1)
        integer(self.max_iter, "max_iter", 1)
        positive(self.tol, "tol")

    def fit(
        self, terms: Sequence[Term], signals: dict, inputs: Sequence[str], start: int
    ) -> tuple[PolynomialNARX, ELSResult]:
        """The model of ``terms`` on the NARX ``signals`` (name -> (N,)), residuals from sample ``start``."""
        return fit_narx(
            list(terms),
            signals,
            OUTPUT,
            list(inputs),
            estimator=self.method,
            n_noise_terms=self.n_noise_terms,
            noise_degree=self.noise_degree,
            noise_lag=self.noise_lag,
            max_iter=self.max_iter,
            tol=self.tol,
            start=start,
        )


@dataclass(frozen=True)
class FROLSSelection(Part):
    """ERR ordering (forward orthogonal least squares) of the candidate pool, sized by an information criterion.

    Parameters
    ----------
    n_terms : int
        Terms ordered at most; the criterion picks the size among 1..n_terms.
    criterion : {"aic", "aicc", "bic", "fpe", "lilc"}
        Information criterion on the one-step residual variance (``workbench.narx.criteria``).
    rule : {"min", "first_rise"}
        ``min``: the criterion's minimum; ``first_rise``: the size before its first increase.
    choice : {"validation", "criterion"}
        ``validation``: the ERR ordering on the identification record without its last ``holdout`` share, the
        size by the nested models' free-run error on that held-out part (docs/design.md, "Choices on validation
        free-run error"; the criterion's size reported beside); ``criterion``: the size by the criterion alone.
    holdout : float
        Share of the identification record (its last samples) held out for ``choice: validation``, in (0, 1).
    choice_rtol : float
        ``choice: validation`` takes the smallest bounded candidate whose held-out free-run RRSE is at most
        (1 + choice_rtol) × the best one's (>= 0; 0: the best one).
    edge_limit : float
        ``choice: validation`` counts a candidate as bounded only where its edge amplification is at most this
        (the growth within the k-step horizon of a perturbation of a prediction's starting outputs, along its free
        run on the stress record, over that along the identification record:
        :func:`workbench.narx.stability.edge_amplification`; dimensionless, 0 or >= 1; 0: no edge test). Off by
        default here, ``AMPLIFICATION_LIMIT`` for the cluster and ``sem`` selections: the damper's classical
        models meet the k-step criterion without it and lose accuracy with it (docs/results.md).
    """

    n_terms: int = 40
    criterion: Criterion = "aic"
    rule: Rule = "min"
    choice: ChoiceMode = "validation"
    holdout: float = HOLDOUT
    choice_rtol: float = CHOICE_RTOL
    edge_limit: float = 0.0

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        integer(self.n_terms, "n_terms", 1)
        check_choice(self)

    def select(self, pool: CandidatePool, signals: Mapping[str, np.ndarray], spec: PoolSpec) -> SelectionResult:
        """The ERR ordering of ``pool`` with the criterion's size (:func:`workbench.narx.frols.err_ordering`;
        ``signals`` and ``spec``, which the other selections read, are not needed)."""
        return err_ordering(pool, self.n_terms, self.criterion, self.rule)


@dataclass(frozen=True)
class ClusterSelection(Part):
    """The term-cluster rule (Martins & Aguirre 2016, sec. 4.2; docs/design.md, "Term clusters").

    Parameters
    ----------
    n_order : int
        Length of the ERR ordering over which the cluster coefficients evolve.
    zero_rtol, sign_rtol : float
        A cluster is spurious when its coefficient tends to zero (relative to its largest value, ``zero_rtol``)
        or changes sign (beyond ``sign_rtol`` of it), both in [0, 1).
    zero_atol : float
        Absolute zero threshold of a coefficient scaled by its regressor's RMS over the output's RMS, in [0, 1).
    criterion : {"aic", "aicc", "bic", "fpe", "lilc"}
        Information criterion sizing the model on the genuine clusters' pool.
    rule : {"min", "first_rise"}
        How the size is read off the criterion.
    lags : {"unit", "all"}
        ``unit``: the unit-delayed regressors of the genuine clusters (the paper's choice); ``all``: every lag up
        to the pipeline's ylag/xlag (higher-order dynamics).
    choice : {"validation", "criterion"}
        ``validation``: every step on the identification record without its last ``holdout`` share, the size on
        the genuine clusters' pool by the nested models' free-run error on that part (the criterion's beside);
        ``criterion``: by the criterion alone.
    holdout : float
        Share of the identification record (its last samples) held out for ``choice: validation``, in (0, 1).
    choice_rtol : float
        ``choice: validation`` takes the smallest bounded candidate whose held-out free-run RRSE is at most
        (1 + choice_rtol) × the best one's (>= 0; 0: the best one).
    edge_limit : float
        ``choice: validation`` counts a candidate as bounded only where its edge amplification is at most this
        (the growth within the k-step horizon of a perturbation of a prediction's starting outputs, along its free
        run on the stress record, over that along the identification record:
        :func:`workbench.narx.stability.edge_amplification`; dimensionless, 0 or >= 1; 0: no edge test).
    """

    n_order: int = 30
    zero_rtol: float = 0.1
    sign_rtol: float = 0.05
    zero_atol: float = 0.02
    criterion: Criterion = "aic"
    rule: Rule = "min"
    lags: Lags = "unit"
    choice: ChoiceMode = "validation"
    holdout: float = HOLDOUT
    choice_rtol: float = CHOICE_RTOL
    edge_limit: float = AMPLIFICATION_LIMIT

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        integer(self.n_order, "n_order", 1)
        for key in ("zero_rtol", "sign_rtol", "zero_atol"):
            fraction(getattr(self, key), key)
        check_choice(self)

    def select(self, pool: CandidatePool, signals: Mapping[str, np.ndarray], spec: PoolSpec) -> ClusterSelectionResult:
        """The term-cluster rule on ``pool``, built on the NARX ``signals`` (name -> (N,)) as ``spec`` says
        (:func:`workbench.narx.clusters.cluster_selection`; no genuine cluster -> ``NoGenuineCluster``)."""
        return cluster_selection(
            pool,
            signals,
            spec,
            n_order=self.n_order,
            zero_rtol=self.zero_rtol,
            sign_rtol=self.sign_rtol,
            zero_atol=self.zero_atol,
            criterion=self.criterion,
            rule=self.rule,
            lags=self.lags,
        )


@dataclass(frozen=True)
class SEMSelection(Part):
    """Simulation-error selection (Piroddi & Spinelli 2003; :func:`workbench.narx.sem.sem_select`).

    Parameters
    ----------
    n_max : int
        Largest model size.
    prerank : int
        Candidates kept after the ERR (one-step) ranking.
    criterion : {"aic", "bic", "aicc"}
        Information criterion on the simulation-error variance.
    srr_tol : float
        Stop growing when the best addition lowers the simulation error by less than this share of the output
        power (>= 0; 0: grow to ``n_max`` and let the criterion size the model).
    choice : {"validation", "criterion"}
        ``validation``: the search on the identification record without its last ``holdout`` share, the model
        among the search's steps by free-run error on that part (the criterion's step reported beside);
        ``criterion``: the step of the lowest criterion.
    holdout : float
        Share of the identification record (its last samples) held out for ``choice: validation``, in (0, 1).
    choice_rtol : float
        ``choice: validation`` takes the smallest bounded candidate whose held-out free-run RRSE is at most
        (1 + choice_rtol) × the best one's (>= 0; 0: the best one).
    edge_limit : float
        ``choice: validation`` counts a candidate as bounded only where its edge amplification is at most this
        (the growth within the k-step horizon of a perturbation of a prediction's starting outputs, along its free
        run on the stress record, over that along the identification record:
        :func:`workbench.narx.stability.edge_amplification`; dimensionless, 0 or >= 1; 0: no edge test).
    initial : {"empty", "output_lags", "best"}
        The model the search starts from: ``empty`` (Piroddi & Spinelli), ``output_lags``, the linear terms
        y(k−1)..y(k−ylag) (pruned like any other term; ``sem_select(initial=…)``), or ``best``: both searches,
        the one whose chosen model has the lower criterion on the identification record (twice the time).
    """

    n_max: int = 10
    prerank: int = 30
    criterion: SEMCriterion = "aic"
    srr_tol: float = 0.0
    choice: ChoiceMode = "validation"
    holdout: float = HOLDOUT
    choice_rtol: float = CHOICE_RTOL
    edge_limit: float = AMPLIFICATION_LIMIT
    initial: SEMStart = "empty"

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        integer(self.n_max, "n_max", 1)
        integer(self.prerank, "prerank", 1)
        nonnegative(self.srr_tol, "srr_tol")
        check_choice(self)

    def select(self, pool: CandidatePool, signals: Mapping[str, np.ndarray], spec: PoolSpec) -> SEMResult:
        """The simulation-error search over ``pool``, built on the NARX ``signals`` (name -> (N,)), for the inputs
        ``spec.inputs`` (:func:`workbench.narx.sem.sem_select`): the chosen model with least-squares parameters."""
        lags = tuple(f"{OUTPUT}(k-{i})" for i in range(1, spec.ylag + 1))
        starts = {"empty": (), "output_lags": lags}
        if self.initial != "best":
            starts = {self.initial: starts[self.initial]}
        opts = {"n_max": self.n_max, "prerank": self.prerank, "criterion": self.criterion, "srr_tol": self.srr_tol}
        return sem_select_from(starts, pool, signals, OUTPUT, spec.inputs, **opts)


@dataclass(frozen=True)
class Refinement(Part):
    """Simulation-error refinement of the final parameters, safeguarded (docs/design.md, "Simulation-error methods").

    Parameters
    ----------
    mode : {"none", "simulation"}
        ``none``: keep the estimator's parameters; ``simulation``: minimise the free-run error on the
        identification record (:func:`workbench.narx.refine.refine_model`).
    max_nfev : int
        Residual evaluations per refinement at most (``scipy.optimize.least_squares``).
    ridge : float
        Ridge towards the start (dimensionless, >= 0); the safeguard raises it along ``RIDGE_LADDER``.
    stress : float
        The safeguard's factor on every continuous identification input: a refined model must stay bounded on
        that record (dimensionless, >= 0; 0 switches the safeguard off).
    shooting : int
        The multi-step objective: besides the free run over the record, the free runs of overlapping segments of
        ``shooting`` samples, each started from the measured outputs before it (multiple shooting; samples,
        >= 0; 0: the free run alone; docs/design.md, "Stability as a verdict").
    edge_limit : float
        The safeguard also requires the refined model's edge amplification on the stress record to stay within
        the larger of ``edge_limit`` and the start's (:func:`workbench.narx.stability.edge_amplification`;
        dimensionless, 0 or >= 1; 0: no edge test).
    """

    mode: RefineMode = "none"
    max_nfev: int = 100
    ridge: float = 0.0
    stress: float = STRESS_SCALE
    shooting: int = KSTEP_HORIZON
    edge_limit: float = AMPLIFICATION_LIMIT

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        integer(self.max_nfev, "max_nfev", 1)
        nonnegative(self.ridge, "ridge")
        nonnegative(self.stress, "stress")
        integer(self.shooting, "shooting", 0)
        check_edge_limit(self.edge_limit)

    def apply(
        self, model: PolynomialNARX, train: Dataset, multi_valued: tuple[str, ...]
    ) -> tuple[PolynomialNARX, RefinementRecord | None]:
        """``model`` refined on the identification record ``train`` (``multi_valued``: its channels the safeguard's
        stress record leaves as they are) with its record, or ``model`` and None for ``mode="none"``."""
        if self.mode == "none":
            return model, None
        return refine_model(
            model,
            train.input_matrix,
            train.output,
            [name in multi_valued for name in train.input_names],
            max_nfev=self.max_nfev,
            ridge=self.ridge,
            stress=self.stress,
            shooting=self.shooting,
            edge_limit=self.edge_limit,
        )


@dataclass(frozen=True)
class OutputFunctions(Part):
    """Candidates of the output's own increments (docs/design.md, "Output-driven hysteresis"), added to the pool:
    one factor ``sign_dy(k-i)`` = sign(y(k-i) - y(k-i-1)) or ``abs_dy(k-i)`` = |y(k-i) - y(k-i-1)| times every
    monomial of the pool's lagged signals (:func:`workbench.narx.candidates.output_function_terms`).

    Parameters
    ----------
    functions : list of {"sign_dy", "abs_dy"}
        Which functions (empty: none, the pool is the paper's).
    lags : int, list or {"min": a, "max": b}
        Lags i >= 1 of the derived factor (``1``: lag 1; ``2``: lags 1, 2); a factor at lag i reads y(k-i-1).
    degree : int
        Largest total degree of such a term, the derived factor included (``2``: sign_dy(k-1)*y(k-2), …).
    """

    functions: Sequence[str] = ()
    lags: Any = 1
    degree: int = 2

    def check(self) -> None:
        """ValueError naming the field for a bad value; ``functions`` is normalised to the checked tuple."""
        object.__setattr__(self, "functions", check_functions(self.functions, OUTPUT, "functions"))
        output_function_lags(self.lags, "lags")
        integer(self.degree, "degree", 1)

    @property
    def lag_list(self) -> list[int]:
        """The lags of the derived factors, ascending."""
        return output_function_lags(self.lags, "lags")

    def terms(self, inputs: Sequence[str], ylag: Any, xlag: Any) -> list[Term]:
        """The candidates for the NARX ``inputs`` with the pool's ``ylag``/``xlag`` (empty without functions)."""
        return output_function_terms(OUTPUT, list(inputs), ylag, xlag, self.functions, self.lags, self.degree)
