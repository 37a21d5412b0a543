"""The physical units of a fitted model (docs/design.md, "Model files"): channel names, units and the scale
of every input and of the output.

A model is identified on scaled data (``model value = physical value / scale``; max-abs scaling fitted on
the identification set, or the identity) and lives in those normalised units. :class:`ChannelScales`
travels with the fitted model and its file, so that the model takes and returns physical values:
``Fitted.simulate``/``predict_one_step`` convert with :meth:`ChannelScales.model_inputs` and
:meth:`ChannelScales.physical`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.validation import check_finite, input_array, numeric_array

#: how to re-create a model file this build cannot read (the messages of the model readers)
RECREATE = (
    "re-create it by re-running the experiment that wrote it (python experiments/compare.py with the same "
    "overrides), or load its run with workbench.load_run(<run directory>), which takes the scales from the "
    "run's summary.json"
)


def _scale(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"scale of {name!r} must be a positive finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ChannelScales:
    """Channel names, units and scales of a model: ``physical = scale × model value`` for every input
    (``input_scales`` (n_inputs,), in ``inputs`` order) and for the output (``output_scale``).

    ``kind`` is the scaling the model was identified with (``maxabs`` or ``none``: every scale 1);
    ``units`` maps channel names to units (``""`` or absent: dimensionless or unknown).
    """

    inputs: tuple[str, ...]
    output: str
    input_scales: tuple[float, ...]
    output_scale: float = 1.0
    kind: str = "none"
    units: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inputs", tuple(str(n) for n in self.inputs))
        if len(self.input_scales) != len(self.inputs):
            raise ValueError(f"{len(self.input_scales)} input scales for {len(self.inputs)} inputs {list(self.inputs)}")
        object.__setattr__(self, "input_scales", tuple(_scale(s, n) for s, n in zip(self.input_scales, self.inputs)))
        object.__setattr__(self, "output_scale", _scale(self.output_scale, self.output))
        object.__setattr__(self, "units", MappingProxyType({str(k): str(v) for k, v in dict(self.units).items()}))

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickled as its constructor's arguments (the read-only units as a dict)."""
        return (
            ChannelScales,
            (self.inputs, self.output, self.input_scales, self.output_scale, self.kind, dict(self.units)),
        )

    # -- construction ----------------------------------------------------------------------------
    @classmethod
    def identity(cls, inputs: Sequence[str], output: str, units: Mapping[str, str] | None = None) -> ChannelScales:
        """Every scale 1: a model identified on physical values."""
        return cls(tuple(inputs), output, (1.0,) * len(inputs), 1.0, "none", dict(units or {}))

    @classmethod
    def from_dataset(cls, ds: Dataset) -> ChannelScales:
        """The scales a scaled dataset declares (``metadata["scaling"]``, ``Scaling.to_dict``), identity for an
        unscaled one; units from ``ds.units`` (the model's channels only)."""
        names = (*ds.input_names, ds.output_name)
        units = {k: v for k, v in ds.units.items() if k in names}
        if not ds.metadata.get("scaled", False):
            return cls.identity(ds.input_names, ds.output_name, units)
        scaling = ds.metadata.get("scaling") or {}
        scales = scaling.get("scales") or {}
        missing = [n for n in names if n not in scales]
        if missing:
            raise ValueError(f"dataset {ds.name!r} is scaled but declares no scale for {missing}")
        return cls(
            ds.input_names, ds.output_name, tuple(scales[n] for n in ds.input_names), scales[ds.output_name],
            str(scaling.get("kind", "maxabs")), units,
        )  # fmt: skip

    # -- conversion --------------------------------------------------------------------------------
    def scale_of(self, channel: str) -> float:
        """The scale of one channel (an input or the output)."""
        if channel == self.output:
            return self.output_scale
        if channel not in self.inputs:
            raise ValueError(f"no channel {channel!r}; the model's channels: {[*self.inputs, self.output]}")
        return self.input_scales[self.inputs.index(channel)]

    def unit_of(self, channel: str) -> str:
        """The physical unit of ``channel`` (e.g. ``"N"``; ``""`` where unknown)."""
        return self.units.get(channel, "")

    def matches(self, ds: Dataset) -> bool:
        """Whether scaled ``ds`` uses these scales for the model's channels (relative 1e-12)."""
        other = ChannelScales.from_dataset(ds)
        mine = [self.scale_of(n) for n in (*self.inputs, self.output)]
        theirs = [
            other.scale_of(n) if n in (*other.inputs, other.output) else math.nan for n in (*self.inputs, self.output)
        ]
        return all(math.isclose(a, b, rel_tol=1e-12) for a, b in zip(mine, theirs))

    def in_model_units(self, data: Any, scaled: bool | None) -> bool:
        """Whether ``data`` is already in the model's normalised units: ``scaled`` when given; for a Dataset
        what its metadata declares (a dataset scaled with other scales is refused); arrays: physical."""
        if not isinstance(data, Dataset):
            return bool(scaled)
        declared = bool(data.metadata.get("scaled", False))
        if scaled is not None and bool(scaled) != declared:
            raise ValueError(
                f"scaled={scaled}: dataset {data.name!r} declares itself {'scaled' if declared else 'physical'} "
                "(metadata['scaled']); leave scaled unset for a Dataset"
            )
        if declared and self.kind != "none" and not self.matches(data):
            raise ValueError(
                f"dataset {data.name!r} is scaled with other scales than the model's; pass it in physical units "
                "(Scaling.invert or DataBundle.unscaled)"
            )
        return declared or self.kind == "none"

    def model_inputs(self, U: np.ndarray) -> np.ndarray:
        """Physical inputs (N, n_inputs) -> model units."""
        return U / np.asarray(self.input_scales) if self.kind != "none" else U

    def model_output(self, y: np.ndarray) -> np.ndarray:
        """Physical output values -> model units."""
        return np.asarray(y, dtype=float) / self.output_scale if self.kind != "none" else np.asarray(y, dtype=float)

    def physical(self, y: np.ndarray) -> np.ndarray:
        """Model output values -> physical."""
        return np.asarray(y, dtype=float) * self.output_scale if self.kind != "none" else np.asarray(y, dtype=float)

    # -- persistence ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The scales as JSON-ready values (``kind``, the scale of each input and of the output, the units),
        read back by :meth:`from_dict`.
        """
        return {
            "kind": self.kind,
            "inputs": {n: s for n, s in zip(self.inputs, self.input_scales)},
            "output": {self.output: self.output_scale},
            "units": dict(self.units),
        }

    @classmethod
    def from_dict(cls, d: Any, inputs: Sequence[str], output: str) -> ChannelScales:
        """Rebuild from :meth:`to_dict` for a model of channels ``inputs`` -> ``output`` (ValueError naming the
        missing or extra channel)."""
        if not isinstance(d, Mapping):
            raise ValueError(f"scaling must be a mapping, got {type(d).__name__}")
        ins, out = d.get("inputs"), d.get("output")
        if not isinstance(ins, Mapping) or list(ins) != list(inputs):
            raise ValueError(f"scaling.inputs must give the scale of each input {list(inputs)}, got {ins!r}")
        if not isinstance(out, Mapping) or list(out) != [output]:
            raise ValueError(f"scaling.output must give the scale of the output {output!r}, got {out!r}")
        units = d.get("units") or {}
        if not isinstance(units, Mapping):
            raise ValueError(f"scaling.units must map channels to units, got {units!r}")
        kind = d.get("kind")
        if kind not in ("maxabs", "none"):
            raise ValueError(f"scaling.kind must be 'maxabs' or 'none', got {kind!r}")
        if output in inputs:
            raise ValueError(f"the output {output!r} is named like an input {list(inputs)}")
        sc = cls(tuple(inputs), output, tuple(ins[n] for n in inputs), out[output], kind, units)
        off = {c: v for c, v in zip((*sc.inputs, output), (*sc.input_scales, sc.output_scale)) if v != 1.0}
        if kind == "none" and off:
            raise ValueError(f"scaling.kind is 'none' (every scale 1) but the scales of {off} are not 1: which holds?")
        return sc

    @classmethod
    def from_run_data(cls, data: Mapping[str, Any] | None, inputs: Sequence[str], output: str) -> ChannelScales:
        """The scales of a model file of format version 1 (which holds none) from its run's summary data block
        (``{"scaling": Scaling.to_dict(), "units": {...}}``): the versioned migration. Without it, ValueError
        saying how to re-create the file."""
        if data is None:
            raise ValueError(f"version 1 (written by an earlier workbench) holds no channel scales; {RECREATE}")
        scaling, units = data.get("scaling") or {}, data.get("units") or {}
        units = {k: v for k, v in units.items() if k in (*inputs, output)}
        if scaling.get("kind", "none") == "none":
            return cls.identity(inputs, output, units)
        sc = scaling.get("scales") or {}
        missing = [c for c in (*inputs, output) if c not in sc]
        if missing:
            raise ValueError(f"the run's scaling has no scale for {missing}; {RECREATE}")
        return cls(tuple(inputs), output, tuple(sc[c] for c in inputs), sc[output], str(scaling["kind"]), units)

    def __repr__(self) -> str:
        parts = [
            f"{n}: {s:.6g}{' ' + self.unit_of(n) if self.unit_of(n) else ''}"
            for n, s in zip(self.inputs, self.input_scales)
        ]
        o = self.unit_of(self.output)
        return f"ChannelScales({self.kind}; {', '.join(parts)} -> {self.output}: {self.output_scale:.6g}{' ' + o if o else ''})"


def model_units_inputs(scales: ChannelScales, data: Any, native: bool, n_inputs: int) -> np.ndarray:
    """The inputs of ``data`` (a Dataset, an (N, n_inputs) array or a mapping channel -> (N,)) in model units,
    (N, n_inputs) float64. ValueError naming ``u``, the channel or the dataset for bad input."""
    if isinstance(data, Dataset):
        missing = [c for c in scales.inputs if c not in data.inputs]
        if missing:
            raise ValueError(
                f"dataset {data.name!r} lacks input channel(s) {missing}; the model uses {list(scales.inputs)}"
            )
        U = np.column_stack([data.inputs[c] for c in scales.inputs]) if scales.inputs else np.empty((len(data), 0))
    elif isinstance(data, Mapping):
        unknown = sorted(set(data) - set(scales.inputs))
        missing = [c for c in scales.inputs if c not in data]
        if unknown or missing:
            raise ValueError(f"u: channels {sorted(data)} given, the model's inputs are {list(scales.inputs)}")
        columns = [numeric_array(data[c], f"u[{c!r}]") for c in scales.inputs]
        shapes = {c: a.shape for c, a in zip(scales.inputs, columns)}
        if any(len(sh) != 1 for sh in shapes.values()) or len({sh[0] for sh in shapes.values()}) > 1:
            raise ValueError(f"u: every channel must be one-dimensional (N,) of one length N, got shapes {shapes}")
        U = np.column_stack(columns)
    else:
        U = input_array(data, n_inputs, "u")
    check_finite(U, "u")
    return U if native else scales.model_inputs(U)


def model_units_output(scales: ChannelScales, y: Any, native: bool, name: str) -> np.ndarray:
    """An output vector ``y`` (initial conditions or a measured record) in model units; ValueError naming it."""
    v = numeric_array(y, name).reshape(-1) if np.ndim(y) <= 1 else None
    if v is None:
        raise ValueError(f"{name} must be one-dimensional, got shape {np.shape(y)}")
    check_finite(v, name)
    return v if native else scales.model_output(v)


def record_inputs(
    scales: ChannelScales, data: Any, scaled: bool | None, n_inputs: int, max_lag: int
) -> tuple[bool, np.ndarray]:
    """(whether ``data`` is in model units, its inputs (N, n_inputs) in model units) for a fitted model of
    ``max_lag``; ValueError for too few samples (N ≤ max_lag) or a missing channel."""
    native = scales.in_model_units(data, scaled)
    U = model_units_inputs(scales, data, native, n_inputs)
    if U.shape[0] <= max_lag:
        where = f"dataset {data.name!r}" if isinstance(data, Dataset) else "u"
        raise ValueError(f"{where} has {U.shape[0]} samples; the model needs more than {max_lag}")
    return native, U


def measured_output(scales: ChannelScales, data: Any, y: Any, native: bool, n: int, name: str = "y") -> np.ndarray:
    """The measured output (``y``, or a Dataset's own) in model units (n,) beside inputs of n samples;
    ValueError naming ``name``."""
    if y is None:
        if not isinstance(data, Dataset):
            raise ValueError(f"{name}: the measured output is needed when u is an array")
        y = data.output
    ym = model_units_output(scales, y, native, name)
    if ym.shape[0] != n:
        raise ValueError(f"{name} has {ym.shape[0]} samples but u has {n} (their lengths must match)")
    return ym
