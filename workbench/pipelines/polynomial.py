"""What the classical and cluster-based pipelines share: data -> NARX signals,
and the fitted polynomial model honouring the pipeline protocol (docs/design.md, contracts).

Dataset channels map to the paper's notation: output -> ``y``, inputs in
order -> ``x1, x2, …`` (for the damper: x1 = E, x2 = v, x3 = sign(v)).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.core.params import ConstructorParams, constructor_params, set_constructor_params
from workbench.data import Dataset
from workbench.narx.candidates import candidate_terms, lagged_signals
from workbench.narx.criteria import CRITERIA, RULES
from workbench.narx.estimation import ELSResult, fit_narx
from workbench.narx.frols import SelectionResult, frols
from workbench.narx.model import PolynomialNARX
from workbench.narx.pool import OUTPUT, CandidatePool, build_pool
from workbench.narx.steps import RefinementRecord
from workbench.narx.terms import Term
from workbench.pipelines.polynomial_fitted import FITTED_KIND, FITTED_VERSION, PolynomialFitted  # noqa: F401 (its home)
from workbench.pipelines.refinement import check_refine, refine_model


def aliases(ds: Dataset) -> dict[str, str]:
    """Channel name -> NARX signal name (``x1``, ``x2``, …)."""
    return {name: f"x{i + 1}" for i, name in enumerate(ds.input_names)}


def narx_signals(ds: Dataset) -> dict[str, np.ndarray]:
    """``{"y": output, "x1": first input, ...}``, each (N,)."""
    sig = {alias: ds.inputs[name] for name, alias in aliases(ds).items()}
    sig[OUTPUT] = ds.output
    return sig


def multi_valued_channels(ds: Dataset, max_values: int = 3) -> tuple[str, ...]:
    """Input channels taking at most ``max_values`` distinct values (e.g. sign(v) ∈ {-1, 0, 1})."""
    return tuple(n for n in ds.input_names if np.unique(ds.inputs[n]).size <= max_values)


#: default limit on the candidate matrix of the polynomial pipelines (``max_candidate_bytes``): 2 GB
MAX_CANDIDATE_BYTES = 2_000_000_000


def candidate_count(n_signals: int, degree: int, constant: bool = True) -> int:
    """Number of monomials of degree 1..``degree`` in ``n_signals`` lagged signals, plus the constant:
    C(n + d, d) (stars and bars; 12 signals, degree 3 -> 455)."""
    return math.comb(n_signals + degree, degree) - (0 if constant else 1)


def pool_size(train: Dataset, ylag: int, xlag: int | list, degree: int) -> tuple[int, int, int]:
    """(candidates, rows, bytes) of the candidate matrix of :func:`full_pool`, without building it:
    rows = N - max lag, bytes = 8 · rows · candidates (float64)."""
    base = lagged_signals(OUTPUT, [aliases(train)[n] for n in train.input_names], ylag, xlag)
    count = candidate_count(len(base), degree)
    rows = max(len(train) - max((f.lag for f in base), default=0), 0)
    return count, rows, 8 * rows * count


def check_pool_size(
    train: Dataset, ylag: int, xlag: int | list, degree: int, max_candidate_bytes: float, name: str = "polynomial"
) -> int:
    """Refuse, before building anything, a candidate matrix above ``max_candidate_bytes`` (ValueError
    with the numbers and the setting to change); returns the candidate count."""
    limit = max_candidate_bytes
    if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit > 0:
        raise ValueError(f"{name}: max_candidate_bytes must be a positive number, got {limit!r}")
    if isinstance(degree, bool) or not isinstance(degree, int) or degree < 1:
        raise ValueError(f"{name}: degree must be a positive integer, got {degree!r}")
    count, rows, nbytes = pool_size(train, ylag, xlag, degree)
    if nbytes > limit:
        raise ValueError(
            f"{name}: {count:,} candidate terms (degree {degree}, ylag {ylag}, xlag {xlag}) on {rows:,} rows need a "
            f"{nbytes / 1e9:.3g} GB candidate matrix, above max_candidate_bytes = {limit / 1e9:.3g} GB; lower "
            f"degree or the lags, or raise catalog.{name}.max_candidate_bytes"
        )
    return count


def full_pool(
    train: Dataset,
    ylag: int,
    xlag: int | list,
    degree: int,
    max_candidate_bytes: float = MAX_CANDIDATE_BYTES,
    name: str = "polynomial",
) -> CandidatePool:
    """The paper's pool (455 terms for 3 inputs, lags 3, degree 3), deduplicated on ``train``; a pool whose
    matrix would exceed ``max_candidate_bytes`` is refused before it is built (:func:`check_pool_size`)."""
    check_pool_size(train, ylag, xlag, degree, max_candidate_bytes, name)
    sig = narx_signals(train)
    terms = candidate_terms(OUTPUT, [aliases(train)[n] for n in train.input_names], ylag, xlag, degree)
    return build_pool(terms, sig)


@dataclass(frozen=True)
class EstimatorOptions:
    """Parameter estimation of the selected structure (ELS options of :func:`fit_narx`)."""

    estimator: str = "els"
    n_noise_terms: int = 3
    noise_degree: int = 1
    noise_lag: int = 3
    max_iter: int = 20
    tol: float = 1e-6

    def fit(self, terms: Sequence[Term], train: Dataset, start: int) -> tuple[PolynomialNARX, ELSResult]:
        inputs = [aliases(train)[n] for n in train.input_names]
        return fit_narx(
            list(terms),
            narx_signals(train),
            OUTPUT,
            inputs,
            estimator=self.estimator,
            n_noise_terms=self.n_noise_terms,
            noise_degree=self.noise_degree,
            noise_lag=self.noise_lag,
            max_iter=self.max_iter,
            tol=self.tol,
            start=start,
        )


class PolynomialPipelineParams(ConstructorParams):
    """What the polynomial pipelines share: constructor parameters stored as given
    (scikit-learn style: ``__init__`` validates nothing), the ELS estimator built from them."""

    def _store(self, params: Mapping[str, Any]) -> None:
        for key, value in params.items():
            if key not in ("self", "__class__"):
                setattr(self, key, value)

    def _refined(self, model: PolynomialNARX, train: Dataset) -> tuple[PolynomialNARX, RefinementRecord | None]:
        """The final model after the optional simulation-error refinement (``refine``), with its record."""
        check_refine(self.name, self.refine, self.refine_max_nfev, self.refine_ridge)
        if self.refine == "none":
            return model, None
        return refine_model(
            model,
            train,
            multi_valued_channels(train),
            max_nfev=self.refine_max_nfev,
            ridge=self.refine_ridge,
            stress_scale=self.refine_stress,
        )

    def _estimator(self) -> EstimatorOptions:
        return EstimatorOptions(
            self.estimator, self.n_noise_terms, self.noise_degree, self.noise_lag, self.els_max_iter, self.els_tol
        )

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters (scikit-learn convention)."""
        return constructor_params(self)

    def set_params(self, **params: Any) -> PolynomialPipelineParams:
        """Set constructor parameters by name (unknown names -> ValueError listing the allowed ones)."""
        return set_constructor_params(self, params)


def select(pool: CandidatePool, n_terms: int, criterion: str, rule: str) -> SelectionResult:
    return frols(
        pool.matrix,
        pool.target,
        pool.terms,
        n_terms=n_terms,
        criterion=criterion,
        rule=rule,
        check_duplicates=False,
        columns=pool.columns,
    )


def validate_common(name: str, ylag: int, xlag: Any, degree: int, n_terms: int, criterion: str, rule: str) -> None:
    for key, v in (("ylag", ylag), ("degree", degree), ("n_terms", n_terms)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{name}: {key} must be a positive integer, got {v!r}")
    if criterion.lower() not in CRITERIA:
        raise ValueError(f"{name}: unknown criterion {criterion!r}; allowed: {sorted(CRITERIA)}")
    if rule not in RULES:
        raise ValueError(f"{name}: unknown rule {rule!r}; allowed: {list(RULES)}")
