"""The fitted neural state-space model: free run, k-step and one-step prediction, equilibria, description and
persistence (Beintema, Schoukens & Tóth 2021; docs/design.md, "Neural state-space baseline").

In model units (the data's scaled units, :class:`~workbench.core.scales.ChannelScales`), with the model's own
standardisation ũ = (u − μ_u)/σ_u, ỹ = (y − μ_y)/σ_y (:class:`Standardisation`)::

    x(L)   = E(ỹ(L−n_a..L−1), ũ(L−n_b..L−1))              encoder, L = max(n_a, n_b) = ``max_lag``
    x(k+1) = A x(k) + B ũ(k) + f(x(k), ũ(k))
    ỹ(k)   = C x(k) + D ũ(k) + h(x(k), ũ(k)),  k ≥ L

so that, like a NARX model, a free run starts from the first ``max_lag`` measured outputs. The k-step-ahead
prediction of y(t) starts the encoder at t − k + 1 from the measured window before it (k = 1: the one-step
predictor). Everything runs in float64 on the CPU.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from workbench.core.dataset import Dataset
from workbench.core.io import document_checksum, read_json, run_metadata, write_checked_json
from workbench.core.results import ModelDescription, SimulationResult, TrainingReport
from workbench.core.scales import ChannelScales, measured_output, model_units_output, record_inputs
from workbench.core.threads import blas_threads
from workbench.core.validation import cut_at_divergence, simulation_bound
from workbench.narx.equilibria import Equilibrium, constant_input_rows, constant_inputs, equilibria_rescaled
from workbench.narx.prediction import check_steps
from workbench.narx.steps import SelectionSteps
from workbench.neural.equilibria import state_fixed_points
from workbench.neural.network import DTYPE, Encoder, StateSpaceNet
from workbench.neural.persistence import MODEL_KIND, MODEL_VERSION, from_document
from workbench.neural.standardisation import Standardisation

#: start points per block of the k-step prediction (memory: block × k × n_x floats)
START_BLOCK = 4096


class NeuralSSFitted:
    """A fitted neural state-space model honouring the ``Fitted`` protocol (docs/design.md, contracts).

    ``n_parameters`` counts the model (A, B, C, D, f, h); the encoder, used only to estimate initial states,
    is counted apart (``n_encoder_parameters``).
    """

    #: the model document's ``kind`` (what ``workbench.control.inverse.inverse_for`` dispatches on)
    kind = MODEL_KIND

    def __init__(
        self,
        *,
        net: StateSpaceNet,
        encoder: Encoder,
        scaler: Standardisation,
        input_names: Sequence[str],
        output_name: str,
        y_range: tuple[float, float],
        hyper: Mapping[str, Any] | None = None,
        name: str = "neural_ss",
        linear: Mapping[str, Any] | None = None,
        loss_history: Mapping[str, np.ndarray] | None = None,
        training: TrainingReport | None = None,
        scales: ChannelScales | None = None,
    ) -> None:
        self.name = str(name)
        self.net, self.encoder, self.scaler = net.cpu(), encoder.cpu(), scaler
        self.input_names: tuple[str, ...] = tuple(input_names)
        self.output_name = str(output_name)
        self.max_lag: int = encoder.window
        self.y_range = (float(y_range[0]), float(y_range[1]))
        self.hyper = dict(hyper or {})
        self.linear = dict(linear or {})
        self.loss_history_: dict[str, np.ndarray] = {k: np.asarray(v) for k, v in (loss_history or {}).items()}
        self.training_ = training
        self.steps = SelectionSteps()  # no structure selection
        self.scales = scales if scales is not None else ChannelScales.identity(self.input_names, self.output_name)

    def record_identification(self, train: Dataset) -> None:
        """Keep the identification record's channel units and scales (called by the pipeline's ``fit``)."""
        self.scales = ChannelScales.from_dataset(train)

    # -- sizes ---------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """The state order n_x (the linear part's, chosen on held-out data)."""
        return self.net.n_states

    @property
    def n_parameters(self) -> int:
        """Parameters of the model: A, B, C, D, the offsets and the residual networks f, h (the encoder apart)."""
        return int(sum(p.numel() for p in self.net.parameters()))

    @property
    def n_encoder_parameters(self) -> int:
        """Parameters of the encoder, used only to estimate initial states (reported apart from the model's)."""
        return int(sum(p.numel() for p in self.encoder.parameters()))

    @property
    def fit_time_s_(self) -> float | None:
        """Wall-clock seconds of the fit (None for a model without a training report)."""
        return None if self.training_ is None else self.training_.fit_time_s

    # -- units ---------------------------------------------------------------
    def _model_inputs(self, data: Any, scaled: bool | None) -> tuple[bool, np.ndarray]:
        """(whether ``data`` is in model units, its inputs in model units); ValueError for too few samples or a
        missing channel (:func:`~workbench.core.scales.record_inputs`)."""
        return record_inputs(self.scales, data, scaled, len(self.input_names), self.max_lag)

    def _measured(self, data: Any, y: Any, native: bool, n: int, name: str = "y") -> np.ndarray:
        """The measured output (``y``, or a Dataset's own) in model units (n,); ValueError naming ``name``."""
        return measured_output(self.scales, data, y, native, n, name)

    def _t(self, a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.array(a, dtype=float, copy=True), dtype=DTYPE)

    # -- free run ----------------------------------------------------------------
    def simulate_batch(
        self, u: np.ndarray, y0: np.ndarray, *, bound: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Free run of B records in model units: ``u`` (B, N, n_u), ``y0`` (B, L) = y(0..L−1) -> (y (B, N), NaN from
        the first sample non-finite or beyond ``bound`` (default 1e6·max(1, |y0|)); ``diverged_at`` (B,), −1 if
        bounded)."""
        u, y0 = np.asarray(u, dtype=float), np.asarray(y0, dtype=float)
        m, L = len(self.input_names), self.max_lag
        if u.ndim != 3 or u.shape[2] != m or y0.shape != (u.shape[0], L) or u.shape[1] <= L:
            raise ValueError(f"u must be (B, N > {L}, {m}) and y0 (B, {L}), got {u.shape} and {y0.shape}")
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y0))):
            raise ValueError("inputs and initial conditions must be finite")
        bnd = simulation_bound(y0, bound)
        ut, yt0 = self._t(self.scaler.inputs(u)), self._t(self.scaler.outputs(y0))
        with torch.no_grad(), np.errstate(over="ignore", invalid="ignore"):
            ys, _ = self.net.rollout(self.encoder(yt0, ut[:, :L]), ut[:, L:])
            y = np.concatenate([y0, self.scaler.output_values(ys.numpy())], axis=1)
        return y, cut_at_divergence(y, L, bnd)

    def simulate(
        self, data: Any, y0: Any = None, *, bound: float | None = None, scaled: bool | None = None
    ) -> SimulationResult:
        """Free run over the inputs of ``data`` (a Dataset, an (N, n_u) array or a mapping channel -> (N,)) from
        y(0..max_lag−1) = ``y0`` (a Dataset's first outputs by default); physical units unless ``scaled`` (a
        scaled Dataset: its own units); ``bound`` in the units of the data. Never raises on divergence."""
        native, U = self._model_inputs(data, scaled)
        if y0 is None:
            if not isinstance(data, Dataset):
                raise ValueError("y0: the initial outputs are needed when u is an array")
            y0 = data.output[: self.max_lag]
        y0m = model_units_output(self.scales, y0, native, "y0")
        if y0m.shape[0] < self.max_lag:
            raise ValueError(f"y0 has {y0m.shape[0]} values, the model needs {self.max_lag} initial conditions")
        s = 1.0 if native else self.scales.output_scale
        bnd = simulation_bound(y0m[: self.max_lag], None if bound is None else bound / s)
        with blas_threads():
            y, div = self.simulate_batch(U[None], y0m[None, : self.max_lag], bound=bnd)
        if div[0] >= 0:
            msg = f"free run diverged at sample {int(div[0])} (|y| > {bnd * s:.3g} or non-finite)"
            return SimulationResult(y[0] * s, True, int(div[0]), bnd * s, msg)
        return SimulationResult(y[0] * s if s != 1.0 else y[0], False, None, bnd * s)

    # -- k-step prediction ------------------------------------------------------
    def _runs(self, U: np.ndarray, ym: np.ndarray, k: int) -> np.ndarray:
        """Z (N − L, k): Z[i, j] = ŷ(L + i + j) (model units) of the run started by the encoder at s = L + i from the
        measured window before s (NaN where s + j ≥ N)."""
        L, N = self.max_lag, U.shape[0]
        ut, yt = self._t(self.scaler.inputs(U)), self._t(self.scaler.outputs(ym))
        pad = torch.cat([ut, ut[-1:].expand(k, -1)], dim=0)  # inputs past the end: never read into kept samples
        starts = np.arange(L, N)
        Z = np.empty((N - L, k))
        with torch.no_grad():
            for b in range(0, N - L, START_BLOCK):
                s = torch.as_tensor(starts[b : b + START_BLOCK])
                past = s[:, None] + torch.arange(-L, 0)[None, :]
                ahead = s[:, None] + torch.arange(0, k)[None, :]
                x0 = self.encoder(yt[past], ut[past])
                ys, _ = self.net.rollout(x0, pad[ahead])
                Z[b : b + len(s)] = self.scaler.output_values(ys.numpy())
        Z[starts[:, None] + np.arange(k)[None, :] >= N] = np.nan
        return Z

    def _horizons(self, U: np.ndarray, ym: np.ndarray, horizons: Sequence[int], bound: float | None) -> dict:
        """{k: ŷ_k (N,)} in model units from one batch of runs of max(k) steps (``workbench.narx.prediction``'s
        convention: samples L..L+k−2 from the run started at L, the first L samples measured)."""
        ks = sorted({int(k) for k in horizons})
        L, N = self.max_lag, U.shape[0]
        if not ks or ks[0] < 1 or ks[-1] > N - L:
            raise ValueError(f"horizons must be integers in 1..{N - L}, got {list(horizons)!r}")
        bnd = simulation_bound(ym[:L], bound)
        with blas_threads(), np.errstate(invalid="ignore"):
            Z = self._runs(U, ym, ks[-1])
            Z = np.where(np.abs(Z) <= bnd, Z, np.nan)
        out = {}
        for k in ks:
            yk = ym.copy()
            yk[L : L + k - 1] = Z[0, : k - 1]
            yk[L + k - 1 :] = Z[: N - L - k + 1, k - 1]
            out[k] = yk
        return out

    def predict_one_step(self, data: Any, y: Any = None, *, scaled: bool | None = None) -> np.ndarray:
        """One-step-ahead prediction (N,) from the inputs of ``data`` and the measured output ``y`` (a Dataset's own
        by default); the first ``max_lag`` samples are the measured output. Units as :meth:`simulate`."""
        native, U = self._model_inputs(data, scaled)
        ym = self._measured(data, y, native, U.shape[0])
        out = self._horizons(U, ym, (1,), None)[1]
        return out if native else self.scales.physical(out)

    def predict(
        self,
        data: Any,
        steps: int | float | None = 1,
        *,
        y: Any = None,
        bound: float | None = None,
        scaled: bool | None = None,
    ) -> np.ndarray:
        """k-step-ahead prediction (N,): 1 = one-step, None / inf / ≥ N − max_lag = :meth:`simulate`; ``data``, ``y``
        and units as :meth:`predict_one_step` (``bound`` in the units of the data)."""
        native, U = self._model_inputs(data, scaled)
        ym = self._measured(data, y, native, U.shape[0])
        s = 1.0 if native else self.scales.output_scale
        k = check_steps(steps, len(ym), self.max_lag)
        b = None if bound is None else bound / s
        if k is None:
            return self.simulate(U, ym[: self.max_lag], bound=b, scaled=True).y * s
        return self._horizons(U, ym, (k,), b)[k] * s

    def predict_horizons(
        self,
        data: Any,
        horizons: Sequence[int],
        *,
        y: Any = None,
        bound: float | None = None,
        scaled: bool | None = None,
    ) -> dict[int, np.ndarray]:
        """{k: k-step-ahead prediction (N,)} for several horizons 1 ≤ k < N − max_lag from one batch of runs."""
        native, U = self._model_inputs(data, scaled)
        ym = self._measured(data, y, native, U.shape[0])
        s = 1.0 if native else self.scales.output_scale
        out = self._horizons(U, ym, horizons, None if bound is None else bound / s)
        return {k: v * s for k, v in out.items()}

    def one_step_residuals(self, data: Any, y: Any = None, *, scaled: bool | None = None) -> dict[str, np.ndarray]:
        """{"one-step": y − ŷ (N − max_lag,)}: the residuals the correlation tests read (units of the data)."""
        native, U = self._model_inputs(data, scaled)
        ym = self._measured(data, y, native, U.shape[0])
        r = (ym - self._horizons(U, ym, (1,), None)[1])[self.max_lag :]
        return {"one-step": r if native else self.scales.physical(r)}

    def polynomial(self) -> None:
        """No polynomial form (the Fitted protocol's hook for parameter-covariance analyses)."""
        return None

    # -- equilibria ----------------------------------------------------------------
    def equilibria(self, u_bar: Mapping[str, float] | Sequence[float], *, scaled: bool = True) -> list[Equilibrium]:
        """Equilibria for constant inputs ``u_bar`` (by name or in input order): the fixed points x̄ = A x̄ + B ũ +
        f(x̄, ũ) with ȳ = C x̄ + D ũ + h(x̄, ũ), stable when every eigenvalue of the state Jacobian A + ∂f/∂x lies in
        the unit disc (:func:`workbench.neural.equilibria.state_fixed_points`). ``scaled``: ū and ȳ in model
        units (the analyses' units), else physical. One row of :meth:`equilibria_many`."""
        u = constant_inputs(self.input_names, u_bar)
        return self.equilibria_many(u[None], scaled=scaled)[0]

    def equilibria_many(self, U: np.ndarray, *, scaled: bool = True) -> list[list[Equilibrium]]:
        """:meth:`equilibria` at every row of ``U`` (G, n_u), one list per row (all rows' Newton iterations batched)."""
        U = constant_input_rows(self.input_names, U)
        for row in U:
            constant_inputs(self.input_names, row)
        if not scaled:
            s = self.scales
            rows = self.equilibria_many(s.model_inputs(U))
            return [equilibria_rescaled(eqs, s.output_scale, s.input_scales) for eqs in rows]
        with blas_threads():
            found = state_fixed_points(self.net, self.scaler.inputs(U))
        return [
            [Equilibrium(float(self.scaler.output_values(yt)), bool(st), ev, tuple(map(float, u))) for yt, st, ev in f]
            for f, u in zip(found, U)
        ]

    # -- presentation, persistence --------------------------------------------
    def describe(self) -> ModelDescription:
        """The printable form: the equations, the sizes (states, units, parameters, the encoder's window) and the
        channel scales, as text and Markdown (:class:`~workbench.core.results.ModelDescription`)."""
        nx, H, (act_f, act_h) = self.n_states, self.net.f.hidden, self.net.activations
        units = f"{H} {act_f} units in f and in h" if act_f == act_h else f"{H} {act_f} units in f and {H} {act_h} in h"
        states = f"{nx} state{'' if nx == 1 else 's'}"
        text = (
            f"neural state-space model: x(k+1) = A x + B u + f(x, u), {self.output_name}(k) = C x + D u + h(x, u); "
            f"{states}, {units}, {self.n_parameters} parameters (encoder {self.n_encoder_parameters}"
            f" from the past {self.encoder.na} outputs and {self.encoder.nb} inputs)"
        )
        period = self.hyper.get("training", {}).get("average_period", 0)
        if period:
            text += f"; trained on the mean of the training record's periods of {period} samples"
        md = "\n".join(
            [
                "### Neural state-space model (simulation-error training, encoder)",
                "",
                f"- state: {states}; linear part initialised by an output-error model of order {self.linear.get('order', nx)}",
                f"- residual networks f (→ {nx}) and h (→ 1): one layer each, on [x, ũ]: {units}",
                f"- inputs {', '.join('`' + n + '`' for n in self.input_names)} and output standardised inside the model",
                f"- encoder: x(k) from {self.output_name}(k−{self.encoder.na}..k−1) and the inputs (k−{self.encoder.nb}..k−1), "
                f"{self.encoder.residual.hidden} tanh units, {self.n_encoder_parameters} parameters (initial states only)",
                f"- parameters: {self.n_parameters} (model), channel scales {self.scales.kind}",
                "",
                "Reference: Beintema, Schoukens & Tóth (2021), nonlinear state-space identification using deep encoder networks.",
            ]
        )
        details: dict[str, Any] = {
            "n_states": nx,
            "hidden": H,
            "activation_f": act_f,
            "activation_h": act_h,
            "n_encoder_parameters": self.n_encoder_parameters,
            "linear": dict(self.linear),
            "hyper": dict(self.hyper),
        }
        if self.training_ is not None:
            details["training"] = dict(self.training_.__dict__)
        return ModelDescription(MODEL_KIND, self.n_parameters, None, text, md, details)

    def to_dict(self, *, include_parameters: bool = False) -> dict[str, Any]:
        """JSON-able description; with ``include_parameters`` the weights of both networks as nested lists."""
        act_f, act_h = self.net.activations
        d: dict[str, Any] = {
            "kind": MODEL_KIND,
            "version": MODEL_VERSION,
            "name": self.name,
            "input_names": list(self.input_names),
            "output_name": self.output_name,
            "n_states": self.n_states,
            "hidden": self.net.f.hidden,
            "activation_f": act_f,
            "activation_h": act_h,
            "encoder": {"na": self.encoder.na, "nb": self.encoder.nb, "hidden": self.encoder.residual.hidden},
            "n_parameters": self.n_parameters,
            "n_encoder_parameters": self.n_encoder_parameters,
            "standardisation": self.scaler.to_dict(),
            "y_range": list(self.y_range),
            "linear": dict(self.linear),
            "hyper": dict(self.hyper),
            "training": None if self.training_ is None else dict(self.training_.__dict__),
            "loss_history": {k: np.asarray(v).tolist() for k, v in self.loss_history_.items()},
            "scaling": self.scales.to_dict(),
        }
        if include_parameters:
            d["parameters"] = {
                part: {k: v.detach().cpu().numpy().tolist() for k, v in m.state_dict().items()}
                for part, m in (("model", self.net), ("encoder", self.encoder))
            }
        return d

    def document(self, metadata: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The whole model as one JSON document, weights included, ``run`` = ``metadata``, and the sha256
        ``checksum`` of everything else (:func:`~workbench.core.io.document_checksum`)."""
        d = self.to_dict(include_parameters=True)
        if metadata is not None:
            d["run"] = run_metadata(metadata)
        d["checksum"] = document_checksum(d)
        return d

    def save(self, path: str | Path, *, metadata: Mapping[str, Any] | None = None) -> tuple[Path]:
        """Write the model as ONE JSON file (``.json`` appended when missing), atomically; no pickle. Returns ``(path,)``."""
        p = Path(path)
        pj = p if p.suffix == ".json" else p.with_name(p.name + ".json")
        write_checked_json(pj, self.document(metadata), indent=1)
        return (pj,)

    @classmethod
    def load(cls, path: str | Path, **_: Any) -> NeuralSSFitted:
        """Read a model written by :meth:`save`; every error is a ValueError naming the file (FileNotFoundError
        for a missing one)."""
        p = Path(path)
        pj = p if p.suffix == ".json" else p.with_name(p.name + ".json")
        if not pj.is_file():
            raise FileNotFoundError(f"neural state-space model file {pj} does not exist")
        try:
            return from_document(read_json(pj), cls)
        except ValueError as exc:
            raise ValueError(f"{pj}: {exc}") from None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> NeuralSSFitted:
        """Rebuild from :meth:`document` (ValueError naming the bad field)."""
        return from_document(d, cls)

    def __repr__(self) -> str:
        return (
            f"NeuralSSFitted(states={self.n_states}, hidden={self.net.f.hidden}, parameters={self.n_parameters}, "
            f"encoder={self.n_encoder_parameters} from {self.encoder.na}/{self.encoder.nb} past outputs/inputs, "
            f"scaling {self.scales.kind})"
        )
