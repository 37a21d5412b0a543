"""The fitted polynomial NARX model of the classical, cluster and sem pipelines (protocol ``Fitted``;
docs/design.md, "Contracts" and "Model files").

The model (:class:`~workbench.narx.model.PolynomialNARX`) uses the signals ``y, x1, x2, …`` in the
normalised units it was identified in; :class:`PolynomialFitted` adds the dataset's channel names, units
and scales (:class:`~workbench.core.scales.ChannelScales`), so that ``simulate``/``predict_one_step`` take
and return physical values and ``equation()`` prints in physical units.

File format (``to_dict``; ``version`` is the format version): ``kind``, ``version`` (2), ``pipeline``,
``channels`` (the input names, in order; the file's key), ``output_name``, ``multi_valued``, ``signals`` (model signal -> channel),
``scaling`` (:meth:`ChannelScales.to_dict`: kind, the scale of every input and of the output, units),
``contributions`` (RMS of each process term's contribution on the identification record, normalised units,
or null) and ``model`` (the ``PolynomialNARX`` document: lags and powers in its terms, ``theta``, the ELS
noise terms; what the model estimates about its parameters belongs there). Version 1 (no scales) is migrated
when the scales are given (``load_run`` takes them from the run's ``summary.json``), refused otherwise with
how to re-create the file.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.io import json_safe, run_metadata, write_checked_json
from workbench.core.results import ModelDescription, SimulationResult, TrainingReport
from workbench.core.scales import ChannelScales, model_units_inputs, model_units_output
from workbench.core.threads import blas_threads
from workbench.core.validation import check_bound
from workbench.narx.equation import LINE_WIDTH, format_equation, physical_terms, term_text
from workbench.narx.equilibria import Equilibrium, constant_input_rows, constant_inputs, equilibria_rescaled
from workbench.narx.model import PolynomialNARX
from workbench.narx.output_functions import derived, names_of
from workbench.narx.regressors import regressor_matrix
from workbench.narx.steps import SelectionSteps
from workbench.narx.uncertainty import Z95

FITTED_KIND = "PolynomialFitted"
FITTED_VERSION = 2


def rescaled(res: SimulationResult, factor: float) -> SimulationResult:
    """A free run with its output (and bound) multiplied by ``factor`` (model units -> physical)."""
    if factor == 1.0:
        return res
    return SimulationResult(res.y * factor, res.diverged, res.diverged_at, res.bound * factor, res.message)


def term_contributions(model: PolynomialNARX, channels: Sequence[str], train: Dataset) -> tuple[float, ...] | None:
    """RMS of each process term's contribution θ_i·p_i(k) on the identification record ``train`` (n_terms,), in
    the record's (normalised) units; ``channels`` are the dataset inputs behind the model's signals x1, x2, … in
    order. None for a record no longer than the model's largest lag or a model without terms."""
    sig = {a: np.asarray(train.inputs[c]) for a, c in zip(model.inputs, channels)}
    sig[model.output] = np.asarray(train.output)
    if len(train) <= model.max_lag or not model.terms:
        return None
    P = regressor_matrix(model.terms, sig, start=model.max_lag)
    return tuple(float(v) for v in np.sqrt(np.mean((P * model.theta) ** 2, axis=0)))


@dataclass
class PolynomialFitted:
    """A fitted polynomial NARX model on dataset channels (protocol ``Fitted``).

    ``model`` uses the signals y, x1, … in normalised units; ``input_names`` are the dataset input names in
    order; ``scales`` their units and scales (identity when None); ``steps`` holds every intermediate result
    of the pipeline; ``contributions`` the RMS of each term's contribution θ_i·p_i(k) on the identification
    record (normalised units; orders the printed equation).
    """

    pipeline: str
    model: PolynomialNARX
    input_names: tuple[str, ...]
    output_name: str
    multi_valued: tuple[str, ...] = ()
    steps: SelectionSteps = field(default_factory=SelectionSteps)
    training_: TrainingReport | None = None  # no iterative training: least squares
    loss_history_: Mapping[str, np.ndarray] = field(default_factory=dict)
    scales: ChannelScales | None = None
    contributions: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        self.input_names = tuple(self.input_names)
        if self.scales is None:
            self.scales = ChannelScales.identity(self.input_names, self.output_name)

    @property
    def max_lag(self) -> int:
        """The largest lag of any term of the model: the samples a simulation needs before its first prediction."""
        return self.model.max_lag

    # -- evaluation ------------------------------------------------------------------------------
    def simulate(
        self, data: Any, y0: Any = None, *, bound: float | None = None, scaled: bool | None = None
    ) -> SimulationResult:
        """Free run over the inputs of ``data`` from the initial outputs ``y0`` (the first ``max_lag`` values).

        ``data``: a Dataset (``y0`` defaults to its first outputs), an (N, n_inputs) array or a mapping
        channel -> (N,). Values are physical, the result too, unless ``scaled=True`` (normalised units); a
        scaled Dataset (``metadata["scaled"]``) is taken and answered in its normalised units. ``bound``
        (units of the data) as in :meth:`PolynomialNARX.simulate`.
        """
        native = self.scales.in_model_units(data, scaled)
        U = model_units_inputs(self.scales, data, native, len(self.input_names))
        if y0 is None:
            if not isinstance(data, Dataset):
                raise ValueError("y0: the initial outputs are needed when u is an array")
            y0 = data.output[: self.max_lag]
        y0m = model_units_output(self.scales, y0, native, "y0")
        s = 1.0 if native else self.scales.output_scale
        with blas_threads():
            res = self.model.simulate(U, y0m, bound=None if bound is None else check_bound(bound) / s)
        return rescaled(res, s)

    def _record(self, data: Any, y: Any, scaled: bool | None) -> tuple[bool, np.ndarray, np.ndarray]:
        """(whether ``data`` is in model units, its inputs (N, n_inputs) and measured output ``y`` (N,) in
        model units); ``y`` defaults to a Dataset's own output. ValueError naming the argument."""
        native = self.scales.in_model_units(data, scaled)
        U = model_units_inputs(self.scales, data, native, len(self.input_names))
        if y is None:
            if not isinstance(data, Dataset):
                raise ValueError("y: the measured output is needed when u is an array")
            y = data.output
        ym = model_units_output(self.scales, y, native, "y")
        if ym.shape[0] != U.shape[0]:
            raise ValueError(f"y has {ym.shape[0]} samples but u has {U.shape[0]} (their lengths must match)")
        return native, U, ym

    def _in_data_units(self, native: bool, values: np.ndarray) -> np.ndarray:
        return values if native else self.scales.physical(values)

    def predict_one_step(self, data: Any, y: Any = None, *, scaled: bool | None = None) -> np.ndarray:
        """One-step-ahead prediction (N,) from the inputs of ``data`` and the measured output ``y``
        (a Dataset's own output by default); units as in :meth:`simulate`."""
        native, U, ym = self._record(data, y, scaled)
        with blas_threads():
            return self._in_data_units(native, self.model.predict_one_step(U, ym))

    def predict(
        self,
        data: Any,
        steps: int | float | None = 1,
        *,
        y: Any = None,
        bound: float | None = None,
        scaled: bool | None = None,
    ) -> np.ndarray:
        """k-step-ahead prediction (:meth:`PolynomialNARX.predict`): 1 = one-step, None = free run; ``data``
        and ``y`` as in :meth:`predict_one_step`, units as in :meth:`simulate` (``bound`` too)."""
        native, U, ym = self._record(data, y, scaled)
        s = 1.0 if native else self.scales.output_scale
        with blas_threads():
            out = self.model.predict(U, ym, steps, bound=None if bound is None else check_bound(bound) / s)
        return self._in_data_units(native, out)

    def predict_horizons(
        self,
        data: Any,
        horizons: Sequence[int],
        *,
        y: Any = None,
        bound: float | None = None,
        scaled: bool | None = None,
    ) -> dict[int, np.ndarray]:
        """{k: k-step-ahead prediction (N,)} for several horizons 1 ≤ k < N − max_lag in one recursion
        (:meth:`PolynomialNARX.predict_horizons`); ``data``, ``y``, ``bound`` and units as :meth:`predict`."""
        native, U, ym = self._record(data, y, scaled)
        s = 1.0 if native else self.scales.output_scale
        with blas_threads():
            out = self.model.predict_horizons(U, ym, horizons, bound=None if bound is None else check_bound(bound) / s)
        return {k: self._in_data_units(native, v) for k, v in out.items()}

    def one_step_residuals(self, data: Any, y: Any = None, *, scaled: bool | None = None) -> dict[str, np.ndarray]:
        """One-step residuals (N − max_lag,) on ``data`` for the correlation tests: of the full NARMAX model
        (noise terms on the residuals computed recursively) where it has noise terms, and of its NARX part
        (units of the data)."""
        native, U, ym = self._record(data, y, scaled)
        L, out = self.max_lag, {}
        if self.model.noise_terms:
            out["NARMAX"] = (ym - self.model.predict_one_step(U, ym, with_noise=True))[L:]
        out["NARX part" if self.model.noise_terms else "NARX"] = (ym - self.model.predict_one_step(U, ym))[L:]
        return {k: self._in_data_units(native, v) for k, v in out.items()}

    def equilibria(
        self, u_bar: Mapping[str, float] | Sequence[float], direction: float = 0.0, *, scaled: bool = True
    ) -> list[Equilibrium]:
        """Equilibria for constant inputs ``u_bar`` (a mapping channel -> value, or values in ``input_names``
        order); ``direction``: the quasi-static branch of sign(Δy) for an output-driven model (+1 loading,
        -1 unloading, 0 at rest). ``scaled=True`` (the analyses' units): ``u_bar``, ȳ and ū normalised;
        ``scaled=False``: in physical units (the raw data's), converted with the model's scales."""
        u = constant_inputs(self.input_names, u_bar)
        if scaled:
            return self.model.equilibria(u, direction)
        s = self.scales
        eqs = self.model.equilibria(s.model_inputs(u[None])[0], direction)
        return equilibria_rescaled(eqs, s.output_scale, s.input_scales)

    def equilibria_many(self, U: np.ndarray, direction: float = 0.0, *, scaled: bool = True) -> list[list[Equilibrium]]:
        """:meth:`equilibria` at every row of ``U`` (G, n_channels), in ``input_names`` order, evaluated together
        (:meth:`PolynomialNARX.equilibria_many`); one list per row."""
        U = constant_input_rows(self.input_names, U)
        if scaled:
            return self.model.equilibria_many(U, direction)
        s = self.scales
        rows = self.model.equilibria_many(s.model_inputs(U), direction)
        return [equilibria_rescaled(eqs, s.output_scale, s.input_scales) for eqs in rows]

    def polynomial(self) -> PolynomialNARX:
        """The model on the signals y, x1, … (inputs in ``input_names`` order, normalised units), with its
        covariance."""
        return self.model

    # -- presentation ----------------------------------------------------------------------------
    def signal_names(self) -> dict[str, str]:
        """Model signal -> channel name (``{"y": "F", "x1": "E", …}``)."""
        return {**dict(zip(self.model.inputs, self.input_names)), self.model.output: self.output_name}

    def legend(self) -> str:
        """How the model's signals map to the dataset's channels (``x1 = E, ..., y = F``), and sign_dy/abs_dy."""
        text = ", ".join(f"{a} = {c}" for a, c in self.signal_names().items() if a != self.model.output) + (
            f", {self.model.output} = {self.output_name}"
        )
        if self.model.output_driven:  # docs/design.md, "Output-driven hysteresis"
            text += ", sign_dy(k-i) = sign(y(k-i) - y(k-i-1)), abs_dy(k-i) = |y(k-i) - y(k-i-1)|"
        return text

    def _printed_signals(self, scaled: bool) -> tuple[dict[str, str], dict[str, float], dict[str, str]]:
        """Printed name, scale and unit of every model signal, the output's increment functions included:
        sign(Δy) is dimensionless, |Δy| has the output's scale and unit."""
        names, sc = self.signal_names(), self.scales
        scales = {a: (1.0 if scaled else sc.scale_of(c)) for a, c in names.items()}
        units = {} if scaled else {a: sc.unit_of(c) for a, c in names.items()}
        out = self.model.output
        for fn in names_of(out):
            kind = derived(fn)[0]
            names[fn] = f"sign(Δ{self.output_name})" if kind == "sign" else f"|Δ{self.output_name}|"
            scales[fn] = 1.0 if kind == "sign" else scales[out]
            units[fn] = "" if kind == "sign" else units.get(out, "")
        return names, scales, units

    def _three_valued(self) -> set[str]:
        """Printed names of the signals that take only the values −1, 0, +1 (the multi-valued channels and
        sign(Δy)): an odd power of one is the signal itself, and is printed so."""
        names = self._printed_signals(scaled=True)[0]
        sign_dy = {names[fn] for fn in names_of(self.model.output) if derived(fn)[0] == "sign"}
        return {*self.multi_valued, *sign_dy}

    def _printed_factors(self, factors: Sequence[tuple[str, int, int]]) -> tuple[tuple[str, int, int], ...]:
        """``factors`` with odd powers of a three-valued signal reduced to 1 (sign(v)³ = sign(v))."""
        three = self._three_valued()
        return tuple((n, lag, 1 if n in three and p % 2 else p) for n, lag, p in factors)

    def term_labels(self) -> dict[str, str]:
        """Each model term (``x1(k-1)*x3(k-1)``) printed with the channel names of the equation
        (``E(k-1)·sign(v)(k-1)``), in the model's term order."""
        names = self._printed_signals(scaled=True)[0]
        return {
            str(t): term_text(
                self._printed_factors([(names.get(f.signal, f.signal), f.lag, f.power) for f in t.factors])
            )
            for t in self.model.terms
        }

    def equation(self, *, latex: bool = False, scaled: bool = False, digits: int = 4, width: int = LINE_WIDTH) -> str:
        """The model's equation with the channel names, in physical units (coefficients with their units)
        or, ``scaled=True``, in the normalised units it was identified in; terms ordered by the RMS of their
        contribution on the identification record (|θ| when unknown), one per line when long."""
        names, scales, units = self._printed_signals(scaled)
        terms = physical_terms(
            self.model.terms, self.model.theta, names, scales, units, self.model.output, self.contributions
        )
        terms = [dataclasses.replace(e, factors=self._printed_factors(e.factors)) for e in terms]
        return format_equation(self.output_name, terms, latex=latex, digits=digits, width=width)

    def _scales_table(self) -> str:
        sc = self.scales
        rows = [
            f"| {c} | {sc.unit_of(c) or '—'} | {sc.scale_of(c):.6g} |" for c in (*self.input_names, self.output_name)
        ]
        return (
            f"Scaling ({sc.kind}: value = scale × normalised value):\n\n| channel | unit | scale |\n|---|---|---|\n"
            + "\n".join(rows)
        )

    def describe(self) -> ModelDescription:
        """The model's description: its equation in physical and normalised units, the channel scales, and per
        term θ (normalised) with its standard error and 95 % interval, the cluster coefficients and the ELS noise
        terms (markdown for the summary and the recording).
        """
        m = self.model
        se = m.standard_errors
        labels = self.term_labels()
        rows = "\n".join(
            f"| `{labels[str(t)]}` | `{t}` | `Ω_{t.cluster}` | {v:+.6g} | "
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
            f"In physical units:\n\n```\n{self.equation()}\n```\n\n$${self.equation(latex=True)}$$\n\n"
            f"In normalised units:\n\n```\n{self.equation(scaled=True)}\n```\n\n{self._scales_table()}\n\n"
            f"| term | model term ({self.legend()}) | cluster | θ (normalised) | s.e. | 95 % interval |\n"
            f"|---|---|---|---|---|---|\n"
            f"{rows}\n\n{covariance_source(self)}\n\nCluster coefficients: {clusters}{noise}\n"
        )
        return ModelDescription(
            "polynomial NARX",
            m.n_parameters,
            len(m.terms),
            self.equation(width=10**9),
            md,
            {
                "clusters": {str(c): v for c, v in m.clusters().items()},
                "noise_terms": [str(t) for t in m.noise_terms],
                "standard_errors": None if se is None else dict(zip(map(str, m.terms), se.tolist())),
                "covariance_source": covariance_source(self),
            },
        )

    def __repr__(self) -> str:
        return (
            f"PolynomialFitted({self.pipeline!r}, {len(self.model.terms)} terms, {list(self.input_names)} -> "
            f"{self.output_name!r}, scaling {self.scales.kind}: {self.equation(width=10**9)!r})"
        )

    # -- persistence -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The model as a JSON-ready document of kind :data:`FITTED_KIND`: format version, pipeline, channels,
        scales, the terms' RMS contributions and the NARX model (terms and parameters), read back by
        :meth:`from_dict`.
        """
        return {
            "kind": FITTED_KIND,
            "version": FITTED_VERSION,
            "pipeline": self.pipeline,
            "channels": list(self.input_names),
            "output_name": self.output_name,
            "multi_valued": list(self.multi_valued),
            "signals": self.signal_names(),
            "scaling": self.scales.to_dict(),
            "contributions": None if self.contributions is None else list(self.contributions),
            "model": self.model.to_dict(),
        }

    def save(self, path: str | Path, *, metadata: Mapping[str, Any] | None = None) -> Path:
        """Write :meth:`to_dict` (with ``run`` = ``metadata`` when given) to ``path`` atomically, with the
        checksum :func:`workbench.load_model` requires (``core.io.write_checked_json``); returns the path.

        Parameters
        ----------
        path
            The file to write.
        metadata
            Written as the document's ``run`` block (:func:`workbench.core.io.run_metadata`: ValueError
            naming a key whose value is of no JSON type).

        Returns
        -------
        Path
            ``path``.
        """
        doc = {**self.to_dict(), **({"run": run_metadata(metadata)} if metadata is not None else {})}
        write_checked_json(Path(path), json.loads(json.dumps(doc, default=json_safe)), indent=2)
        return Path(path)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, scales: Mapping[str, Any] | None = None) -> PolynomialFitted:
        """Rebuild from :meth:`to_dict`. A version-1 document (no scales) is migrated with ``scales``, the data
        block of its run's summary (``{"scaling": Scaling.to_dict(), "units": {...}}``), and refused
        without. ValueError naming the field otherwise."""
        if not isinstance(d, Mapping) or d.get("kind") != FITTED_KIND:
            got = d.get("kind") if isinstance(d, Mapping) else type(d).__name__
            raise ValueError(f"not a {FITTED_KIND} document (kind={got!r})")
        version = d.get("version")
        if version not in (1, FITTED_VERSION):
            raise ValueError(f"unsupported {FITTED_KIND} version {version!r}; this build reads 1 and {FITTED_VERSION}")
        try:
            channels, output = _channels(d)
            model = PolynomialNARX.from_dict(d["model"])
            if len(channels) != len(model.inputs):
                raise ValueError(
                    f"{len(channels)} channels {list(channels)} for a model of {len(model.inputs)} inputs "
                    f"{list(model.inputs)}"
                )
            multi = d.get("multi_valued", ())
            if isinstance(multi, str) or not all(isinstance(c, str) and c in channels for c in multi):
                raise ValueError(f"multi_valued {multi!r} must list some of the channels {list(channels)}")
            sc = (
                ChannelScales.from_run_data(scales, channels, output)
                if version == 1
                else _v2_scales(d, channels, output)
            )
            contrib = _contributions(d.get("contributions"), len(model.terms))
            fitted = cls(d["pipeline"], model, channels, output, tuple(multi), scales=sc, contributions=contrib)
            _check_signals(d.get("signals"), fitted.signal_names())
            return fitted
        except KeyError as exc:
            raise ValueError(f"{FITTED_KIND} document lacks key {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise ValueError(f"malformed {FITTED_KIND} document: {exc}") from None


def _channels(d: Mapping[str, Any]) -> tuple[tuple[str, ...], str]:
    """(inputs, output) of a document, checked."""
    channels = d["channels"]
    if isinstance(channels, str) or not all(isinstance(c, str) for c in channels):
        raise TypeError(f"channels must be a list of names, got {channels!r}")
    if len(set(channels)) != len(channels):
        raise ValueError(f"channels {list(channels)} repeat a channel")
    for key in ("pipeline", "output_name"):
        if not isinstance(d[key], str) or not d[key]:
            raise TypeError(f"pipeline and output_name must be names (non-empty strings), got {key}={d[key]!r}")
    if d["output_name"] in channels:
        raise ValueError(f"output_name {d['output_name']!r} is named like an input channel {list(channels)}")
    return tuple(channels), d["output_name"]


def _check_signals(recorded: Any, actual: Mapping[str, str]) -> None:
    """A document's ``signals`` map (model signal -> channel; optional) must be the one its ``model`` and
    ``channels`` give: a file that says ``x1 = v`` over a model whose x1 is E would be printed and read
    with the wrong names. ValueError naming the signal."""
    if recorded is None:
        return
    if not isinstance(recorded, Mapping):
        raise ValueError(f"signals must map model signals to channels, got {recorded!r}")
    wrong = {k: v for k, v in recorded.items() if actual.get(k) != v}
    missing = sorted(set(actual) - set(recorded))
    if wrong or missing:
        raise ValueError(
            f"signals {dict(recorded)} contradict the model and its channels ({dict(actual)}): "
            f"wrong {wrong}, missing {missing}"
        )


def _v2_scales(d: Mapping[str, Any], channels: tuple[str, ...], output: str) -> ChannelScales:
    if "scaling" not in d:
        raise ValueError("the document has no 'scaling' (the channel scales)")
    return ChannelScales.from_dict(d["scaling"], channels, output)


def _contributions(value: Any, n_terms: int) -> tuple[float, ...] | None:
    """A document's ``contributions``: null, or one finite number per term (ValueError naming the key)."""
    if value is None:
        return None
    if not isinstance(value, list) or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in value):
        raise ValueError(f"contributions must be {n_terms} finite numbers (one per term), got {value!r}")
    v = np.asarray(value, dtype=float)
    if v.shape != (n_terms,) or not np.all(np.isfinite(v)):
        raise ValueError(f"contributions must be {n_terms} finite numbers (one per term), got {value!r}")
    return tuple(v.tolist())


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
