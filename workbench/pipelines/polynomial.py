"""What the classical and cluster-based pipelines share: data -> NARX signals,
and the fitted polynomial model honouring the pipeline protocol (docs/design.md, contracts).

Dataset channels map to the paper's notation: output -> ``y``, inputs in
order -> ``x1, x2, …`` (for the damper: x1 = E, x2 = v, x3 = sign(v)).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from workbench.core.io import check_document
from workbench.core.params import constructor_params, set_constructor_params
from workbench.core.results import ModelDescription, SimulationResult, TrainingReport
from workbench.core.validation import integer, positive_number
from workbench.data import Dataset
from workbench.narx.candidates import candidate_terms, lagged_signals
from workbench.narx.equilibria import Equilibrium, constant_inputs
from workbench.narx.model import PolynomialNARX
from workbench.narx.pool import OUTPUT, CandidatePool, build_pool
from workbench.narx.steps import SelectionSteps
from workbench.narx.uncertainty import Z95, one_step_covariance
from workbench.pipelines.parts import OutputFunctions, Part

FITTED_KIND = "PolynomialFitted"
FITTED_VERSION = 1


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
    with the numbers and the setting to change); returns the candidate count."""
    limit = max_candidate_bytes
    positive_number(limit, f"{name}: max_candidate_bytes", finite=False)
    integer(degree, f"{name}: degree", 1)
    count, rows, nbytes = pool_size(train, ylag, xlag, degree, output)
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


class PolynomialPipeline:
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

    def _store(self, params: Mapping[str, Any]) -> None:
        for key, value in params.items():
            if key not in ("self", "__class__"):
                setattr(self, key, value)

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters in signature order; ``deep``: also ``part__field`` for every part's field."""
        params = constructor_params(self)
        if deep:
            for key, value in list(params.items()):
                if isinstance(value, Part):
                    params.update({f"{key}__{k}": v for k, v in value.get_params().items()})
        return params

    def set_params(self, **params: Any) -> PolynomialPipeline:
        """Set constructor parameters by name and part fields as ``part__field`` (unknown names and bad values
        -> ValueError naming them); returns ``self``."""
        nested: dict[str, dict[str, Any]] = {}
        flat = {}
        for key, value in params.items():
            part, sep, sub = key.partition("__")
            if sep:
                nested.setdefault(part, {})[sub] = value
            else:
                flat[key] = value
        allowed = list(self.get_params(deep=True))
        unknown = sorted(k for k in params if "__" in k and k not in allowed)
        if unknown:
            raise ValueError(f"{type(self).__name__}: unknown parameter(s) {unknown}; allowed: {allowed}")
        set_constructor_params(self, flat)
        for part, sub in nested.items():
            try:
                setattr(self, part, getattr(self, part).replace(**sub))
            except ValueError as exc:
                raise ValueError(f"{part}__{exc}") from None
        return self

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
        """The refined (``refinement``) model on the dataset's channels with every step's record; a model
        whose estimate carries no covariance (simulation-error selection's LS fits) gets the LS covariance at
        its parameters first (docs/design.md, "Model validation: uncertainty")."""
        if model.covariance is None:
            cov = one_step_covariance(model.terms, model.theta, narx_signals(train), OUTPUT, model.max_lag)
            model = model.with_covariance(cov)
        model, refinement = self.refinement.apply(model, train, multi_valued)
        return PolynomialFitted(
            self.name,
            model,
            train.input_names,
            train.output_name,
            multi_valued,
            SelectionSteps(**steps, refinement=refinement),
        )


@dataclass
class PolynomialFitted:
    """A fitted polynomial NARX model on dataset channels (protocol ``Fitted``).

    ``model`` uses the signals y, x1, …; ``channels`` are the dataset input
    names in order; ``steps`` holds every intermediate result of the pipeline.
    """

    pipeline: str
    model: PolynomialNARX
    channels: tuple[str, ...]
    output_name: str
    multi_valued: tuple[str, ...] = ()
    steps: SelectionSteps = field(default_factory=SelectionSteps)
    training_: TrainingReport | None = None  # no iterative training: least squares
    loss_history_: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The dataset input channels the model reads, in order."""
        return self.channels

    @property
    def max_lag(self) -> int:
        """Largest lag of the model (samples the free run starts from)."""
        return self.model.max_lag

    def _check(self, ds: Dataset) -> None:
        if ds.input_names != self.channels:
            raise ValueError(
                f"dataset {ds.name!r} has inputs {list(ds.input_names)}, model expects {list(self.channels)}"
            )

    def simulate(self, ds: Dataset, *, bound: float | None = None) -> SimulationResult:
        """Free run on ``ds`` from its first ``max_lag`` outputs; |y| > ``bound`` counts as divergence."""
        self._check(ds)
        return self.model.simulate(ds.input_matrix, ds.output[: self.max_lag], bound=bound)

    def predict_one_step(self, ds: Dataset) -> np.ndarray:
        """One-step-ahead prediction on ``ds`` (N,; the first ``max_lag`` samples as measured)."""
        self._check(ds)
        return self.model.predict_one_step(ds.input_matrix, ds.output)

    def predict(self, ds: Dataset, steps: int | float | None = 1, *, bound: float | None = None) -> np.ndarray:
        """k-step-ahead prediction on ``ds`` (:meth:`PolynomialNARX.predict`): 1 = one-step, None = free run."""
        self._check(ds)
        return self.model.predict(ds.input_matrix, ds.output, steps, bound=bound)

    def one_step_residuals(self, ds: Dataset) -> dict[str, np.ndarray]:
        """One-step residuals (N − max_lag,) on ``ds`` for the correlation tests: of the full NARMAX model
        (noise terms on the residuals computed recursively) where it has noise terms, and of its NARX part."""
        self._check(ds)
        U, y, L = ds.input_matrix, ds.output, self.max_lag
        out = {}
        if self.model.noise_terms:
            out["NARMAX"] = (y - self.model.predict_one_step(U, y, with_noise=True))[L:]
        out["NARX part" if self.model.noise_terms else "NARX"] = (y - self.model.predict_one_step(U, y))[L:]
        return out

    def equilibria(self, u_bar: Mapping[str, float] | Sequence[float], direction: float = 0.0) -> list[Equilibrium]:
        """Equilibria for constant inputs ``u_bar`` (by channel name or in input order); ``direction``: the
        quasi-static branch of sign(Δy) for an output-driven model (+1 loading, -1 unloading, 0 at rest)."""
        return self.model.equilibria(constant_inputs(self.channels, u_bar), direction)

    def polynomial(self) -> PolynomialNARX:
        """The model on the signals y, x1, … (inputs in ``channels`` order), with its covariance."""
        return self.model

    def legend(self) -> str:
        """How the model's signals map to the dataset's channels (``x1 = E, ..., y = F``), and sign_dy/abs_dy."""
        text = ", ".join(f"x{i + 1} = {c}" for i, c in enumerate(self.channels)) + f", y = {self.output_name}"
        if self.model.output_driven:  # docs/design.md, "Output-driven hysteresis"
            text += ", sign_dy(k-i) = sign(y(k-i) - y(k-i-1)), abs_dy(k-i) = |y(k-i) - y(k-i-1)|"
        return text

    def describe(self) -> ModelDescription:
        """The equation, its terms with clusters and parameters, and the noise terms."""
        m = self.model
        se = m.standard_errors
        rows = "\n".join(
            f"| `{t}` | `Ω_{t.cluster}` | {v:+.6g} | "
            + ("— | —" if se is None else f"{se[i]:.3g} | [{v - Z95 * se[i]:+.4g}, {v + Z95 * se[i]:+.4g}]")
            + " |"
            for i, (t, v) in enumerate(zip(m.terms, m.theta))
        )
        noise = ""
        if m.noise_terms:
            noise = "\n\nNoise terms (ELS, dropped in simulation): " + ", ".join(
                f"`{t}` ({v:+.4g})" for t, v in zip(m.noise_terms, m.noise_theta)
            )
        clusters = ", ".join(f"`Σ_{c} = {v:+.4g}`" for c, v in m.clusters().items())
        md = (
            f"### {self.pipeline}: polynomial NARX, {m.n_parameters} terms\n\n"
            f"```\n{m.equation()}\n```\n\n$${m.equation(latex=True)}$$\n\n{self.legend()}\n\n"
            f"| term | cluster | θ | s.e. | 95 % interval |\n|---|---|---|---|---|\n{rows}\n\n"
            f"{covariance_source(self)}\n\nCluster coefficients: {clusters}{noise}\n"
        )
        return ModelDescription(
            "polynomial NARX",
            m.n_parameters,
            len(m.terms),
            f"{m.equation()}   [{self.legend()}]",
            md,
            {
                "clusters": {str(c): v for c, v in m.clusters().items()},
                "noise_terms": [str(t) for t in m.noise_terms],
                "standard_errors": None if se is None else dict(zip(map(str, m.terms), se.tolist())),
                "covariance_source": covariance_source(self),
            },
        )

    def to_dict(self) -> dict[str, Any]:
        """The model file document (``kind``, ``version``, channels, model)."""
        return {
            "kind": FITTED_KIND,
            "version": FITTED_VERSION,
            "pipeline": self.pipeline,
            "channels": list(self.channels),
            "output_name": self.output_name,
            "multi_valued": list(self.multi_valued),
            "model": self.model.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PolynomialFitted:
        """The fitted model of a :meth:`to_dict` document (ValueError naming a malformed entry)."""
        check_document(d, FITTED_KIND, FITTED_VERSION)
        try:
            channels = d["channels"]
            if isinstance(channels, str) or not all(isinstance(c, str) for c in channels):
                raise TypeError(f"channels must be a list of names, got {channels!r}")
            if len(set(channels)) != len(channels):
                raise ValueError(f"channels {list(channels)} repeat a channel")
            model = PolynomialNARX.from_dict(d["model"])
            if len(channels) != len(model.inputs):
                raise ValueError(
                    f"{len(channels)} channels {list(channels)} for a model of "
                    f"{len(model.inputs)} inputs {list(model.inputs)}"
                )
            multi = d.get("multi_valued", ())
            if isinstance(multi, str) or not all(isinstance(c, str) and c in channels for c in multi):
                raise ValueError(f"multi_valued {multi!r} must list some of the channels {list(channels)}")
            if not isinstance(d["output_name"], str) or not isinstance(d["pipeline"], str):
                raise TypeError("pipeline and output_name must be names")
            return cls(d["pipeline"], model, tuple(channels), d["output_name"], tuple(multi))
        except KeyError as exc:
            raise ValueError(f"{FITTED_KIND} document lacks key {exc.args[0]!r}") from None
        except TypeError as exc:
            raise ValueError(f"malformed {FITTED_KIND} document: {exc}") from None
        except ValueError as exc:
            raise ValueError(f"malformed {FITTED_KIND} document: {exc}") from None


def covariance_source(fitted: PolynomialFitted) -> str:
    """Which estimate the parameter covariance belongs to (docs/design.md, "Model validation: uncertainty")."""
    m, steps = fitted.model, fitted.steps
    if m.covariance is None:
        return "No parameter covariance (rank-deficient Jacobian or diverged free run)."
    ref = steps.refinement
    if ref is not None and ref.result.improved:
        return "Standard errors: Gauss–Newton σ̂²(JᵀJ)⁻¹ with J the free-run sensitivities (simulation-error fit)."
    if steps.els is not None and steps.els.noise_terms:
        return "Standard errors: σ̂²(PᵀP)⁻¹ of the final extended-least-squares iteration (process block)."
    return "Standard errors: least squares σ̂²(PᵀP)⁻¹."
