"""What the classical and cluster-based pipelines share: data -> NARX signals,
and the fitted polynomial model honouring the pipeline protocol (docs/design.md, contracts).

Dataset channels map to the paper's notation: output -> ``y``, inputs in
order -> ``x1, x2, …`` (for the damper: x1 = E, x2 = v, x3 = sign(v)).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from workbench.core.parts import ComposedParams
from workbench.core.scales import ChannelScales
from workbench.core.validation import integer, positive_number
from workbench.data import Dataset
from workbench.narx.candidates import candidate_terms, lagged_signals
from workbench.narx.choice import CHOICE_RTOL, ValidationChoice, choose_on_record
from workbench.narx.frols import SelectionResult
from workbench.narx.model import PolynomialNARX
from workbench.narx.pool import OUTPUT, CandidatePool, PoolSpec, build_pool
from workbench.narx.refine import STRESS_BOUND, STRESS_SCALE, stress_inputs
from workbench.narx.stability import AMPLIFICATION_LIMIT
from workbench.narx.steps import SelectionSteps
from workbench.narx.uncertainty import one_step_covariance
from workbench.pipelines.arrays import ArrayPipeline
from workbench.pipelines.parts import OutputFunctions, Part
from workbench.pipelines.polynomial_fitted import (  # noqa: F401 (FITTED_KIND, FITTED_VERSION: their home)
    FITTED_KIND,
    FITTED_VERSION,
    PolynomialFitted,
    term_contributions,
)


def aliases(ds: Dataset) -> dict[str, str]:
    """Channel name -> NARX signal name (``x1``, ``x2``, …)."""
    return {name: f"x{i + 1}" for i, name in enumerate(ds.input_names)}


def narx_inputs(ds: Dataset) -> list[str]:
    """The NARX input signal names ``["x1", "x2", …]`` in the dataset's input order."""
    return [aliases(ds)[n] for n in ds.input_names]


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


def pool_size(
    train: Dataset, ylag: int, xlag: int | list, degree: int, output: OutputFunctions | None = None
) -> tuple[int, int, int]:
    """(candidates, rows, bytes) of the candidate matrix of :func:`full_pool`, without building it:
    rows = N - max reach (a sign(Δy)/|Δy| factor reads one sample further), bytes = 8 · rows · candidates."""
    base = lagged_signals(OUTPUT, narx_inputs(train), ylag, xlag)
    extra = output.terms(narx_inputs(train), ylag, xlag) if output is not None else []
    count = candidate_count(len(base), degree) + len(extra)
    rows = max(len(train) - max([f.lag for f in base] + [t.max_lag for t in extra] + [0]), 0)
    return count, rows, 8 * rows * count


def check_pool_size(
    train: Dataset,
    ylag: int,
    xlag: int | list,
    degree: int,
    max_candidate_bytes: float,
    name: str = "polynomial",
    output: OutputFunctions | None = None,
) -> int:
    """Refuse, before building anything, a candidate matrix above ``max_candidate_bytes`` (ValueError
    with the numbers and the parameter to change, prefixed ``name:``; the configuration path of the parameter
    is the application's to name); returns the candidate count."""
    limit = max_candidate_bytes
    positive_number(limit, f"{name}: max_candidate_bytes", finite=False)
    integer(degree, f"{name}: degree", 1)
    count, rows, nbytes = pool_size(train, ylag, xlag, degree, output)
    if nbytes > limit:
        raise ValueError(
            f"{name}: {count:,} candidate terms (degree {degree}, ylag {ylag}, xlag {xlag}) on {rows:,} rows need a "
            f"{nbytes / 1e9:.3g} GB candidate matrix, above max_candidate_bytes = {limit / 1e9:.3g} GB; lower "
            f"degree or the lags, or raise max_candidate_bytes"
        )
    return count


def full_pool(
    train: Dataset,
    ylag: int,
    xlag: int | list,
    degree: int,
    max_candidate_bytes: float = MAX_CANDIDATE_BYTES,
    name: str = "polynomial",
    signals: Mapping[str, np.ndarray] | None = None,
    output: OutputFunctions | None = None,
) -> CandidatePool:
    """The paper's pool (455 terms for 3 inputs, lags 3, degree 3), deduplicated on ``train``, plus the candidates
    of the ``output`` part (sign(Δy), |Δy| times monomials; none by default); a pool whose matrix would exceed
    ``max_candidate_bytes`` is refused before it is built (:func:`check_pool_size`).
    ``signals``: ``narx_signals(train)`` when the caller has them already."""
    check_pool_size(train, ylag, xlag, degree, max_candidate_bytes, name, output)
    sig = narx_signals(train) if signals is None else signals
    terms = candidate_terms(OUTPUT, narx_inputs(train), ylag, xlag, degree)
    if output is not None:
        terms += output.terms(narx_inputs(train), ylag, xlag)
    return build_pool(terms, sig)


@dataclass(frozen=True)
class HeldOut:
    """The identification record split for a choice by validation: ``estimation`` (its first samples, what the
    selection is fitted on), ``record`` (the held-out last samples), ``samples`` (first, stop) of the
    held-out part in the identification record and ``description`` (which part, in words)."""

    estimation: Dataset
    record: Dataset
    samples: tuple[int, int]
    description: str


def held_out(train: Dataset, holdout: float, min_samples: int, key: str) -> HeldOut:
    """The last ``holdout`` share of ``train`` held out (docs/design.md, "Choices on validation free-run error");
    a held-out part of at most ``min_samples`` samples (the largest lag + 1) -> ValueError naming ``key``."""
    N = len(train)
    n_val = int(round(float(holdout) * N))
    if n_val <= min_samples or N - n_val <= min_samples:
        raise ValueError(
            f"{key}={holdout:g} holds out {n_val} of the identification record's {N} samples and keeps "
            f"{N - n_val}; each part needs more than {min_samples} (the largest lag + 1): change {key} "
            f"or lengthen the record"
        )
    a = N - n_val
    text = f"the last {holdout:.0%} of the identification record (samples {a}..{N - 1})"
    return HeldOut(train.slice(0, a, name="estimation"), train.slice(a, N, name="held-out"), (a, N), text)


def validation_choice(
    models: list[PolynomialNARX],
    part: HeldOut,
    criterion: str,
    criterion_index: int,
    train: Dataset,
    rtol: float = CHOICE_RTOL,
    edge_limit: float = AMPLIFICATION_LIMIT,
) -> ValidationChoice:
    """:func:`~workbench.narx.choice.choose_on_record` of ``models`` on the held-out part ``part``, with the
    stress record of the identification record ``train`` (its continuous inputs × ``STRESS_SCALE``, as the
    refinement's safeguard; docs/design.md, "Choices on validation free-run error")."""
    multi = multi_valued_channels(train)
    flags = [name in multi for name in train.input_names]
    stress = (stress_inputs(train.input_matrix, flags, STRESS_SCALE), np.asarray(train.output))
    return choose_on_record(
        models,
        part.record.input_matrix,
        part.record.output,
        criterion=criterion,
        criterion_index=criterion_index,
        record=part.description,
        samples=part.samples,
        stress=stress,
        stress_reference=train.input_matrix,
        stress_bound=STRESS_BOUND,
        rtol=rtol,
        amplification_limit=edge_limit,
    )


class PolynomialPipeline(ArrayPipeline, ComposedParams):
    """What the polynomial pipelines share: constructor parameters stored as given (scikit-learn style), parts
    (:mod:`workbench.pipelines.parts`) as nested parameters, one check of every parameter before a fit.

    Parameters every polynomial pipeline takes
    -------------------------------------------
    name : str
        The run's name (the catalog key in a comparison).
    ylag : int
        Largest output lag of the candidate pool.
    xlag : int, list or dict
        Largest input lag: one for every input, one per input in the data's input order, or
        ``{"min": a, "max": b}`` (``min: 0``: direct feedthrough x(k)).
    degree : int
        Largest polynomial degree of a candidate term.

    ``get_params(deep=True)`` lists the parts' fields as ``part__field`` beside the parts;
    ``set_params(part__field=value)`` replaces the part by a checked copy; ``type(p)(**p.get_params(deep=False))``
    is an equal pipeline (scikit-learn's ``clone``).
    """

    #: the part parameters and the class each must be an instance of
    PARTS: ClassVar[dict[str, type[Part]]] = {}

    def _full_pool(self, train: Dataset, signals: Mapping[str, np.ndarray]) -> CandidatePool:
        """The full candidate pool of this pipeline's ``ylag``, ``xlag``, ``degree``, ``max_candidate_bytes`` and
        ``output_functions`` on ``train`` (its NARX ``signals`` computed once by the caller)."""
        return full_pool(
            train,
            self.ylag,
            self.xlag,
            self.degree,
            self.max_candidate_bytes,
            self.name,
            signals,
            self.output_functions,
        )

    def _pool_spec(self, train: Dataset) -> PoolSpec:
        """How this pipeline's candidate pool on ``train`` is generated (its NARX inputs, ``ylag``, ``xlag``, the
        ``output_functions`` part's lags) and ``train``'s multi-valued inputs: the selection part's ``spec``."""
        multi = multi_valued_channels(train)
        return PoolSpec(
            tuple(narx_inputs(train)),
            self.ylag,
            self.xlag,
            tuple(self.output_functions.lag_list),
            tuple(alias for name, alias in aliases(train).items() if name in multi),
        )

    def _split(self, train: Dataset) -> HeldOut | None:
        """The held-out split of ``train`` for ``selection.choice: validation`` (None for ``criterion``); the
        parts must each be longer than the pool's largest lag + 1 (ValueError naming ``selection.holdout``)."""
        sel = self.selection
        if sel.choice != "validation":
            return None
        lag = len(train) - pool_size(train, self.ylag, self.xlag, 1, self.output_functions)[1]
        return held_out(train, sel.holdout, lag + 1, f"{self.name}: selection.holdout")

    def _nested_choice(
        self, selection: SelectionResult, split: HeldOut | None, train: Dataset
    ) -> tuple[SelectionResult, ValidationChoice | None]:
        """``selection`` (an ERR ordering fitted on ``split.estimation``) resized to the nested model of the best
        held-out free run (:func:`validation_choice`, with the choice beside); unchanged, None without ``split``."""
        if split is None:
            return selection, None
        models = selection.nested_models(OUTPUT, narx_inputs(train))
        choice = validation_choice(
            models,
            split,
            selection.criterion,
            selection.chosen_size - 1,
            train,
            self.selection.choice_rtol,
            self.selection.edge_limit,
        )
        return selection.with_size(int(choice.sizes[choice.chosen])), choice

    def check_params(self) -> None:
        """ValueError naming the parameter (``ylag``, ``selection``, …) for a bad value; runs first in ``fit``
        and when a config is composed."""
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        integer(self.ylag, "ylag", 1)
        integer(self.degree, "degree", 1)
        for key, cls in self.PARTS.items():
            value = getattr(self, key)
            if not isinstance(value, cls):
                raise ValueError(f"{key} must be a {cls.__module__}.{cls.__name__}, got {value!r}")
        positive_number(getattr(self, "max_candidate_bytes", MAX_CANDIDATE_BYTES), "max_candidate_bytes", finite=False)

    def _checked(self) -> None:
        """:meth:`check_params` with the pipeline's name in the message."""
        try:
            self.check_params()
        except ValueError as exc:
            raise ValueError(f"{self.name}: {exc}") from None

    def _finish(
        self, model: PolynomialNARX, train: Dataset, multi_valued: tuple[str, ...], **steps: Any
    ) -> PolynomialFitted:
        """The refined (``refinement``) model on the dataset's channels with every step's record, the channels'
        units and scales and the terms' contributions on ``train``; a model whose estimate carries no covariance
        (simulation-error selection's LS fits) gets the LS covariance at its parameters first (docs/design.md,
        "Model validation: uncertainty")."""
        if model.covariance is None:
            cov = one_step_covariance(model.terms, model.theta, narx_signals(train), OUTPUT, model.max_lag)
            model = model.with_covariance(cov)
        model, refinement = self.refinement.apply(model, train, multi_valued)
        return PolynomialFitted(
            pipeline=self.name,
            model=model,
            input_names=train.input_names,
            output_name=train.output_name,
            multi_valued=multi_valued,
            steps=SelectionSteps(**steps, refinement=refinement),
            scales=ChannelScales.from_dataset(train),
            contributions=term_contributions(model, train.input_names, train),
        )
