"""Datasets: a frozen record of named input channels and one output.

Contract shared by every pipeline (see DESIGN.md section 4). The data
recipe (scaling, noise, splits, CSV loading) lives in this module too:

- ``derive_channel``: named transforms, e.g. ``"v"`` (velocity of ``x``) and
  ``"sign(v)"``, so a config can say ``inputs: [E, v, sign(v)]``;
- ``Scaling``: max-abs per channel fitted on the identification set (or none);
- ``add_noise``: additive Gaussian noise, std a fraction of each signal's std;
- ``DataBundle``: identification set + ordered validation sets + scaling + fingerprint;
- builders with ``.build(seed) -> DataBundle``: ``MRDamperData`` (the recipe of
  Martins & Aguirre 2016, section 4, on the Spencer et al. 1997 damper) and
  ``CSVData`` (recorded data);
- ``save_bundle`` / ``load_bundle`` (npz + JSON, no pickle), ``save_csv``.

Order of operations (both builders): measured channels (simulated or read) ->
noise on the measured channels -> derived channels (so ``sign(v)`` is the sign
of the *noisy* velocity, exactly what a user of measured data would compute) ->
scaling fitted on the identification set and applied to every set.

Only ``save_bundle``, ``load_bundle``, ``save_csv``, ``read_csv`` and
``CSVData.build`` touch files; nothing prints.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np

from workbench.signals import (
    as_generator,
    filtered_noise,
    loading_unloading,
    loading_unloading_rate,
    lowpass_fir,
    sine,
    sine_rate,
)
from workbench.params import constructor_params
from workbench.systems.mr_damper import resolve_params
from workbench.systems.mr_damper import simulate as simulate_damper


def _frozen_array(a: Any, name: str) -> np.ndarray:
    arr = np.array(a, dtype=float, copy=True)
    if arr.ndim != 1:
        raise ValueError(f"channel {name!r} must be one-dimensional, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Dataset:
    """One record: time ``t`` (N,), ordered input channels (each (N,)), output (N,).

    ``inputs`` keeps the channel order; ``input_matrix`` stacks it as (N, n_inputs).
    ``aux`` holds recorded channels that are not model inputs (e.g. displacement
    ``x`` for force–displacement loops), each (N,).
    ``units`` maps channel names to units, ``metadata`` says how the record was made.
    """

    name: str
    t: np.ndarray
    inputs: Mapping[str, np.ndarray]
    output: np.ndarray
    output_name: str = "F"
    aux: Mapping[str, np.ndarray] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = _frozen_array(self.t, "t")
        n = t.shape[0]
        inputs = {}
        for key, value in dict(self.inputs).items():
            arr = _frozen_array(value, key)
            if arr.shape[0] != n:
                raise ValueError(
                    f"input channel {key!r} has {arr.shape[0]} samples, time vector has {n}"
                )
            inputs[key] = arr
        out = _frozen_array(self.output, self.output_name)
        if out.shape[0] != n:
            raise ValueError(
                f"output {self.output_name!r} has {out.shape[0]} samples, time vector has {n}"
            )
        aux = {}
        for key, value in dict(self.aux).items():
            arr = _frozen_array(value, key)
            if arr.shape[0] != n:
                raise ValueError(f"aux channel {key!r} has {arr.shape[0]} samples, time vector has {n}")
            aux[key] = arr
        object.__setattr__(self, "aux", MappingProxyType(aux))
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "inputs", MappingProxyType(inputs))
        object.__setattr__(self, "output", out)
        object.__setattr__(self, "units", MappingProxyType(dict(self.units)))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(self.inputs)

    @property
    def input_matrix(self) -> np.ndarray:
        """Inputs stacked column-wise, shape (N, n_inputs), in ``input_names`` order."""
        return np.column_stack([self.inputs[k] for k in self.inputs]) if self.inputs else np.empty((len(self), 0))

    @property
    def dt(self) -> float:
        if self.t.shape[0] < 2:
            raise ValueError(f"dataset {self.name!r} has fewer than 2 samples: no sampling step")
        return float(self.t[1] - self.t[0])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def channels(self) -> dict[str, np.ndarray]:
        """Every named channel: inputs, then the output, then aux (each (N,))."""
        out: dict[str, np.ndarray] = dict(self.inputs)
        out[self.output_name] = self.output
        for k, v in self.aux.items():
            out.setdefault(k, v)
        return out

    def channel(self, name: str) -> np.ndarray:
        """One channel by name (input, output or aux), shape (N,)."""
        chans = self.channels
        if name not in chans:
            raise ValueError(f"dataset {self.name!r} has no channel {name!r}; channels: {list(chans)}")
        return chans[name]

    def replace(self, **changes: Any) -> "Dataset":
        """A copy with some fields replaced (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def slice(self, start: int | None = None, stop: int | None = None, *, name: str | None = None) -> "Dataset":
        """Samples ``start:stop`` of every channel (time kept), optionally renamed."""
        sl = slice(start, stop)
        return Dataset(
            name=self.name if name is None else name,
            t=self.t[sl],
            inputs={k: v[sl] for k, v in self.inputs.items()},
            output=self.output[sl],
            output_name=self.output_name,
            aux={k: v[sl] for k, v in self.aux.items()},
            units=self.units,
            metadata=self.metadata,
        )


# ----------------------------------------------------------------------------
# derived channels
# ----------------------------------------------------------------------------

#: Transforms usable in channel expressions: ``name(expr)``.
TRANSFORMS: Mapping[str, str] = MappingProxyType({
    "sign": "sign with sign(0) = 0 (phi of Martins & Aguirre 2016, Definition 2.7)",
    "diff": "backward difference a[k] - a[k-1]; no previous sample at k = 0, so diff[0] = 0",
    "ddt": "time derivative, second-order central difference (numpy.gradient, edge_order=2)",
    "abs": "absolute value",
})

_CALL = re.compile(r"^\s*([A-Za-z_]\w*)\s*\((.*)\)\s*$")


def _is_call(expr: str) -> tuple[str, str] | None:
    m = _CALL.match(expr)
    return (m.group(1), m.group(2).strip()) if m else None


def derive_channel(expr: str, channels: Mapping[str, np.ndarray], dt: float) -> np.ndarray:
    """Evaluate a channel expression on measured channels; returns shape (N,).

    ``expr`` is a channel name, ``"v"`` (the velocity: channel ``v`` when recorded,
    else ``ddt(x)``) or ``f(expr)`` with ``f`` in ``TRANSFORMS`` (nestable, e.g.
    ``"sign(diff(x))"``, the paper's phi = sign(x_k - x_{k-1})). A channel named
    exactly like the expression wins. Unknown names raise ``ValueError``.
    """
    expr = str(expr).strip()
    if expr in channels:
        return np.asarray(channels[expr], dtype=float)
    if expr == "v" and "x" in channels:
        return derive_channel("ddt(x)", channels, dt)
    call = _is_call(expr)
    if call is not None and call[0] in TRANSFORMS:
        fn, arg = call
        a = derive_channel(arg, channels, dt)
        if fn == "sign":
            return np.sign(a)
        if fn == "abs":
            return np.abs(a)
        if fn == "diff":
            out = np.zeros_like(a)
            out[1:] = a[1:] - a[:-1]
            return out
        if a.shape[0] < 2:
            raise ValueError(f"ddt({arg}) needs at least 2 samples, got {a.shape[0]}")
        return np.gradient(a, float(dt), edge_order=2 if a.shape[0] >= 3 else 1)
    raise ValueError(
        f"unknown channel {expr!r}; available channels: {list(channels)}; "
        f"transforms: {', '.join(f + '(...)' for f in TRANSFORMS)}; 'v' = ddt(x) when v is not recorded"
    )


def channel_unit(expr: str, units: Mapping[str, str]) -> str:
    """Unit of a channel expression (``"v"`` from ``x``: ``cm/s``; ``sign``: ``1``)."""
    expr = str(expr).strip()
    if expr in units:
        return units[expr]
    if expr == "v" and "x" in units:
        return channel_unit("ddt(x)", units)
    call = _is_call(expr)
    if call is not None and call[0] in TRANSFORMS:
        fn, arg = call
        inner = channel_unit(arg, units)
        if fn == "sign":
            return "1"
        if fn == "ddt":
            return f"{inner}/s" if inner else "1/s"
        return inner
    return ""


def _check_finite(name: str, arr: np.ndarray, where: str) -> None:
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ValueError(f"{where}: channel {name!r} has a non-finite value {float(arr[bad[0]])!r} at row {int(bad[0])}")


def make_dataset(
    name: str,
    t: Any,
    measured: Mapping[str, np.ndarray],
    *,
    inputs: Sequence[str],
    output: str,
    aux: Sequence[str] = (),
    units: Mapping[str, str] | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> Dataset:
    """Dataset from measured channels (each (N,)) with inputs/aux given as expressions.

    The sampling step for derivatives is ``t[1] - t[0]``. Non-finite values raise
    ``ValueError`` naming the channel and the first bad row.
    """
    t = np.asarray(t, dtype=float)
    for key, arr in measured.items():
        _check_finite(key, np.asarray(arr, dtype=float), f"dataset {name!r}")
    dt = float(t[1] - t[0]) if t.shape[0] >= 2 else 1.0
    units = dict(units or {})
    if output not in measured:
        raise ValueError(f"output {output!r} is not a measured channel; available: {list(measured)}")
    ins = {str(k): derive_channel(k, measured, dt) for k in inputs}
    ax = {str(k): derive_channel(k, measured, dt) for k in aux}
    all_names = list(ins) + [output] + list(ax)
    return Dataset(
        name=name,
        t=t,
        inputs=ins,
        output=np.asarray(measured[output], dtype=float),
        output_name=output,
        aux=ax,
        units={k: channel_unit(k, units) for k in all_names},
        metadata=dict(metadata or {}),
    )


# ----------------------------------------------------------------------------
# noise
# ----------------------------------------------------------------------------

def add_noise(
    measured: Mapping[str, np.ndarray],
    fractions: Mapping[str, float],
    rng: np.random.Generator | int,
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Add zero-mean Gaussian noise, std = ``fractions[ch] * std(measured[ch])``.

    Every channel of ``measured`` (in its order) gets its own child generator
    (``Generator.spawn``), so the noise of one channel does not depend on the
    fractions of the others. Returns (noisy channels, absolute noise std per channel).
    """
    unknown = [k for k in fractions if k not in measured]
    if unknown:
        raise ValueError(f"noise given for unknown channel(s) {unknown}; measured channels: {list(measured)}")
    g = as_generator(rng)
    children = g.spawn(len(measured))
    out: dict[str, np.ndarray] = {}
    stds: dict[str, float] = {}
    for child, (key, arr) in zip(children, measured.items()):
        a = np.asarray(arr, dtype=float)
        frac = float(fractions.get(key, 0.0))
        if not (frac >= 0.0 and math.isfinite(frac)):
            raise ValueError(f"noise fraction for {key!r} must be >= 0 and finite, got {frac!r}")
        sd = frac * float(a.std())
        out[key] = a + sd * child.standard_normal(a.shape[0]) if sd > 0 else a.copy()
        stds[key] = sd
    return out, stds


def _noise_fractions(
    measured_names: Sequence[str], output: str, output_noise: float, input_noise: float | Mapping[str, float]
) -> dict[str, float]:
    """Fractions per measured channel: output gets ``output_noise``; a float ``input_noise``
    goes to every other measured channel, a mapping to the channels it names."""
    fr: dict[str, float] = {}
    if isinstance(input_noise, Mapping):
        unknown = [k for k in input_noise if k not in measured_names or k == output]
        if unknown:
            raise ValueError(
                f"input_noise names unknown channel(s) {unknown}; measured input-side channels: "
                f"{[k for k in measured_names if k != output]}"
            )
        fr.update({str(k): float(v) for k, v in input_noise.items()})
    else:
        fr.update({k: float(input_noise) for k in measured_names if k != output})
    fr[output] = float(output_noise)
    for k, v in fr.items():
        if not (v >= 0.0 and math.isfinite(v)):
            raise ValueError(f"noise fraction for {k!r} must be >= 0 and finite, got {v!r}")
    return fr


# ----------------------------------------------------------------------------
# scaling
# ----------------------------------------------------------------------------

SCALING_KINDS = ("maxabs", "none")


@dataclass(frozen=True)
class Scaling:
    """Per-channel scaling ``scaled = value / scales[channel]`` (``kind="none"``: identity).

    Fitted on the identification set (``Scaling.fit``) and applied unchanged to every
    other set; invertible; ``to_dict()`` / ``from_dict()`` give a plain dict.
    Scaled datasets keep their physical ``units`` and carry ``metadata["scaled"] = True``
    and ``metadata["scaling"]``.
    """

    kind: str = "none"
    scales: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in SCALING_KINDS:
            raise ValueError(f"unknown scaling {self.kind!r}; allowed: {list(SCALING_KINDS)}")
        scales = {}
        for k, v in dict(self.scales).items():
            fv = float(v)
            if not (fv > 0 and math.isfinite(fv)):
                raise ValueError(f"scale of channel {k!r} must be positive and finite, got {v!r}")
            scales[str(k)] = fv
        if self.kind == "none" and scales:
            raise ValueError("scaling 'none' takes no scales")
        object.__setattr__(self, "scales", MappingProxyType(scales))

    @classmethod
    def fit(cls, ds: Dataset, kind: str = "maxabs") -> "Scaling":
        """Max-abs of every channel of ``ds`` (or identity for ``"none"``).

        A channel that is identically zero has no max-abs scale: ``ValueError``.
        """
        if kind not in SCALING_KINDS:
            raise ValueError(f"unknown scaling {kind!r}; allowed: {list(SCALING_KINDS)}")
        if kind == "none":
            return cls("none", {})
        scales = {}
        for k, v in ds.channels.items():
            m = float(np.max(np.abs(v))) if v.size else 0.0
            if not (m > 0 and math.isfinite(m)):
                raise ValueError(
                    f"cannot fit max-abs scaling: channel {k!r} of dataset {ds.name!r} has max |value| = {m!r}"
                )
            scales[k] = m
        return cls("maxabs", scales)

    def scale(self, name: str) -> float:
        """Scale of one channel (1.0 for ``"none"``)."""
        if self.kind == "none":
            return 1.0
        if name not in self.scales:
            raise ValueError(f"scaling has no scale for channel {name!r}; scaled channels: {list(self.scales)}")
        return self.scales[name]

    def _map(self, ds: Dataset, forward: bool) -> Dataset:
        scaled = bool(ds.metadata.get("scaled", False))
        if self.kind == "none":
            if forward:  # identity, but the metadata says so
                return ds.replace(metadata={**ds.metadata, "scaled": False, "scaling": self.to_dict()})
            return ds
        if forward and scaled:
            raise ValueError(f"dataset {ds.name!r} is already scaled")
        if not forward and not scaled:
            raise ValueError(f"dataset {ds.name!r} is not scaled")
        f = (lambda k, v: v / self.scale(k)) if forward else (lambda k, v: v * self.scale(k))
        meta = dict(ds.metadata)
        meta["scaled"] = forward
        meta["scaling"] = self.to_dict()
        return Dataset(
            name=ds.name,
            t=ds.t,
            inputs={k: f(k, v) for k, v in ds.inputs.items()},
            output=f(ds.output_name, ds.output),
            output_name=ds.output_name,
            aux={k: f(k, v) for k, v in ds.aux.items()},
            units=ds.units,
            metadata=meta,
        )

    def apply(self, ds: Dataset) -> Dataset:
        """Scaled copy of ``ds`` (every channel divided by its scale)."""
        return self._map(ds, True)

    def invert(self, ds: Dataset) -> Dataset:
        """Physical-unit copy of a scaled ``ds``."""
        return self._map(ds, False)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "scales": dict(self.scales)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Scaling":
        try:
            return cls(str(d["kind"]), dict(d.get("scales", {})))
        except KeyError:
            raise ValueError(f"scaling dict needs a 'kind' key, got keys {list(d)}") from None


# ----------------------------------------------------------------------------
# bundle
# ----------------------------------------------------------------------------

def _hash_array(h: "hashlib._Hash", key: str, a: np.ndarray) -> None:
    h.update(key.encode("utf-8") + b"\0")
    h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())


def fingerprint(datasets: Sequence[Dataset], scaling: Scaling) -> str:
    """sha256 (hex) of every dataset's name, channel names and float64 little-endian
    arrays (t, inputs in order, output, aux in order) and of the scaling."""
    h = hashlib.sha256()
    for ds in datasets:
        h.update(b"dataset\0" + ds.name.encode("utf-8") + b"\0")
        _hash_array(h, "t", ds.t)
        for k, v in ds.inputs.items():
            _hash_array(h, "in:" + k, v)
        _hash_array(h, "out:" + ds.output_name, ds.output)
        for k, v in ds.aux.items():
            _hash_array(h, "aux:" + k, v)
    h.update(json.dumps(scaling.to_dict(), sort_keys=True).encode("utf-8"))
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class DataBundle:
    """Identification set, ordered validation sets, the scaling and a fingerprint.

    ``fingerprint`` is computed from the arrays when empty; a given one that does not
    match the arrays raises ``ValueError`` (e.g. a corrupted file). Two bundles are
    equal when their fingerprints are (same arrays, names and scaling).
    """

    identification: Dataset
    validation: Mapping[str, Dataset]
    scaling: Scaling
    fingerprint: str = ""
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        val = dict(self.validation)
        for k, ds in val.items():
            if not isinstance(ds, Dataset):
                raise ValueError(f"validation set {k!r} is not a Dataset")
        object.__setattr__(self, "validation", MappingProxyType(val))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))
        fp = fingerprint([self.identification, *val.values()], self.scaling)
        if self.fingerprint and self.fingerprint != fp:
            raise ValueError(f"fingerprint mismatch: given {self.fingerprint}, arrays give {fp}")
        object.__setattr__(self, "fingerprint", fp)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, DataBundle) and other.fingerprint == self.fingerprint

    def __hash__(self) -> int:
        return hash(self.fingerprint)

    @property
    def datasets(self) -> dict[str, Dataset]:
        """``{"identification": ..., **validation}`` in order."""
        return {"identification": self.identification, **self.validation}

    def unscaled(self, name: str) -> Dataset:
        """One set (``"identification"`` or a validation name) back in physical units."""
        sets = self.datasets
        if name not in sets:
            raise ValueError(f"no dataset {name!r}; available: {list(sets)}")
        ds = sets[name]
        return self.scaling.invert(ds) if ds.metadata.get("scaled", False) else ds

    def save(self, path: str | os.PathLike[str]) -> Path:
        return save_bundle(self, path)


def _split_point(n_total: int, n_identification: int, need_rest: bool, what: str) -> int:
    n_id = int(n_identification)
    if n_id < 1:
        raise ValueError(f"n_identification must be >= 1, got {n_identification!r}")
    if n_id > n_total or (need_rest and n_id >= n_total):
        raise ValueError(
            f"split longer than the record: n_identification={n_id} but {what} has {n_total} samples"
            + (" (the validation part would be empty)" if need_rest and n_id == n_total else "")
        )
    return n_id


def _finish(
    ident: Dataset, validation: dict[str, Dataset], scaling_kind: str, metadata: dict[str, Any]
) -> DataBundle:
    scaling = Scaling.fit(ident, scaling_kind)
    ident_s = scaling.apply(ident)
    val_s = {k: scaling.apply(v) for k, v in validation.items()}
    return DataBundle(ident_s, val_s, scaling, metadata=metadata)


def _plain(x: Any) -> Any:
    """JSON-friendly copy (mappings -> dict, sequences -> list, numpy scalars -> Python)."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_plain(v) for v in x.tolist()]
    if isinstance(x, np.generic):
        return x.item()
    if x is None or isinstance(x, (str, bool, int, float)):
        return x
    if isinstance(x, Sequence):
        return [_plain(v) for v in x]
    raise ValueError(f"value {x!r} of type {type(x).__name__} is not JSON-serialisable")


def _str_list(value: Any, name: str) -> list[str]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ValueError(f"{name} must be a list of names, got {value!r}")
    return [str(v) for v in value]


def _seed_info(seed: Any) -> Any:
    return int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) else "generator"


# ----------------------------------------------------------------------------
# MR damper recipe
# ----------------------------------------------------------------------------

VALIDATION_SETS = ("random", "sine_3hz", "sine_1hz", "loading_unloading")
DAMPER_UNITS: Mapping[str, str] = MappingProxyType({"x": "cm", "v": "cm/s", "E": "V", "F": "N", "t": "s"})


class MRDamperData:
    """The data recipe of Martins & Aguirre (2016), section 4, on the Spencer et al.
    (1997) MR damper (``workbench.systems.mr_damper``); ``build(seed) -> DataBundle``.

    Measured channels of every record: ``x`` [cm], ``v`` [cm/s], ``E`` [V], ``F`` [N].
    Random record: ``transient`` seconds (discarded) + ``n_samples`` of filtered
    Gaussian x (std ``x_std``) and E (mean ``e_mean``, std ``e_std``, clipped to
    ``e_clip``), both with cut-off ``cutoff_hz``; v = central difference of x. The
    first ``n_identification`` samples identify, the rest is validation set
    ``"random"``. Validation sets ``"sine_3hz"`` (x = sin(2 pi 3 t) cm,
    E = 0.5 sin(2 pi 0.5 t) + 1.6 V), ``"sine_1hz"`` (x = sin(2 pi t) cm,
    E = sin(2 pi t) + 1.5 V) and ``"loading_unloading"`` (x = quasi-static
    loading-unloading of ``loading_unloading_amplitude`` cm and period
    ``loading_unloading_period`` s, E constant) use analytic velocities and are
    simulated from ``transient`` seconds before t = 0 (the warm-up is discarded).
    Noise (``output_noise``, ``input_noise``: a fraction of each signal's std, on the
    measured channels, see ``add_noise``) goes on the identification set, and on the
    validation sets when ``noise_on_validation``. ``scaling``: ``"maxabs"`` or ``"none"``.
    Every dataset carries ``x`` in ``aux`` (plus ``aux`` extras).

    ``__init__`` only stores plain parameters (mirrored by the Hydra config
    ``_target_: workbench.data.MRDamperData``); ``build`` validates them.
    """

    def __init__(
        self,
        params: str | Mapping[str, float] = "leva_piroddi_2002",
        dt: float = 0.002,
        n_samples: int = 4000,
        n_identification: int = 1500,
        transient: float = 1.0,
        cutoff_hz: float = 6.0,
        numtaps: int | None = None,
        x_std: float = 0.35,
        e_mean: float = 1.1,
        e_std: float = 0.4,
        e_clip: Sequence[float] = (0.0, 2.25),
        inputs: Sequence[str] = ("E", "v", "sign(v)"),
        aux: Sequence[str] = ("x",),
        output_noise: float = 0.05,
        input_noise: float | Mapping[str, float] = 0.0,
        noise_on_validation: bool = False,
        scaling: str = "maxabs",
        validation: Sequence[str] = VALIDATION_SETS,
        sine_3hz_duration: float = 2.0,
        sine_1hz_duration: float = 3.0,
        loading_unloading_period: float = 10.0,
        loading_unloading_cycles: float = 2.0,
        loading_unloading_amplitude: float = 1.0,
        loading_unloading_voltage: float = 1.1,
        loading_unloading_shape: str = "cosine",
        substeps: int | None = None,
    ) -> None:
        self.params = params
        self.dt = dt
        self.n_samples = n_samples
        self.n_identification = n_identification
        self.transient = transient
        self.cutoff_hz = cutoff_hz
        self.numtaps = numtaps
        self.x_std = x_std
        self.e_mean = e_mean
        self.e_std = e_std
        self.e_clip = e_clip
        self.inputs = inputs
        self.aux = aux
        self.output_noise = output_noise
        self.input_noise = input_noise
        self.noise_on_validation = noise_on_validation
        self.scaling = scaling
        self.validation = validation
        self.sine_3hz_duration = sine_3hz_duration
        self.sine_1hz_duration = sine_1hz_duration
        self.loading_unloading_period = loading_unloading_period
        self.loading_unloading_cycles = loading_unloading_cycles
        self.loading_unloading_amplitude = loading_unloading_amplitude
        self.loading_unloading_voltage = loading_unloading_voltage
        self.loading_unloading_shape = loading_unloading_shape
        self.substeps = substeps

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters as a JSON-friendly dict."""
        return {k: _plain(v) for k, v in constructor_params(self).items()}

    def _n(self, seconds: float, name: str, dt: float) -> int:
        s = float(seconds)
        if not (s >= 0 and math.isfinite(s)):
            raise ValueError(f"{name} must be >= 0 seconds, got {seconds!r}")
        return int(round(s / dt))

    def build(self, seed: int | np.random.Generator) -> DataBundle:
        """Simulate every record and return the scaled ``DataBundle``.

        Same seed (and parameters) -> bit-identical arrays and fingerprint.
        """
        p = resolve_params(dict(self.params) if isinstance(self.params, Mapping) else self.params)
        dt = float(self.dt)
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be positive and finite, got {self.dt!r}")
        lowpass_fir(self.cutoff_hz, dt, self.numtaps)  # validates cut-off vs Nyquist
        validation = _str_list(self.validation, "validation")
        unknown = [v for v in validation if v not in VALIDATION_SETS]
        if unknown:
            raise ValueError(f"unknown validation set(s) {unknown}; allowed: {list(VALIDATION_SETS)}")
        if len(set(validation)) != len(validation):
            raise ValueError(f"validation sets repeated: {validation}")
        inputs = _str_list(self.inputs, "inputs")
        aux = _str_list(self.aux, "aux")
        if "x" not in aux:
            aux = ["x", *aux]
        if self.scaling not in SCALING_KINDS:
            raise ValueError(f"unknown scaling {self.scaling!r}; allowed: {list(SCALING_KINDS)}")
        if isinstance(self.n_samples, bool) or int(self.n_samples) != self.n_samples or int(self.n_samples) < 2:
            raise ValueError(f"n_samples must be an integer >= 2, got {self.n_samples!r}")
        n_samples = int(self.n_samples)
        n_id = _split_point(n_samples, self.n_identification, "random" in validation, "the random record")
        n_tr = self._n(self.transient, "transient", dt)
        measured_names = ["x", "v", "E", "F"]
        fractions = _noise_fractions(measured_names, "F", self.output_noise, self.input_noise)
        clip = None if self.e_clip is None else [float(c) for c in self.e_clip]

        g = as_generator(seed)
        g_x, g_e, g_noise = g.spawn(3)
        noise_gens = dict(zip(["identification", *VALIDATION_SETS], g_noise.spawn(1 + len(VALIDATION_SETS))))

        recipe = {"system": "mr_damper", "params_name": self.params if isinstance(self.params, str) else None,
                  "params": p.to_dict(), "builder": self.get_params()}
        base_meta = {"source": "MRDamperData", "seed": _seed_info(seed), "recipe": recipe}

        def simulate_record(x: np.ndarray, v: np.ndarray | None, e: np.ndarray, skip: int) -> dict[str, np.ndarray]:
            r = simulate_damper(x, e, dt=dt, params=p, velocity=v, substeps=self.substeps)
            return {"x": x[skip:], "v": r.velocity[skip:], "E": e[skip:], "F": r.force[skip:]}

        def dataset(name: str, t: np.ndarray, measured: dict[str, np.ndarray], how: dict[str, Any],
                    noisy: bool) -> Dataset:
            if noisy:
                measured, stds = add_noise(measured, fractions, noise_gens[name])
            else:
                stds = {k: 0.0 for k in measured}
            meta = dict(base_meta, set=name, how=how,
                        noise={"applied": noisy, "fractions": fractions, "std": stds,
                               "on_validation": bool(self.noise_on_validation)})
            return make_dataset(name, t, measured, inputs=inputs, output="F", aux=aux,
                                units=DAMPER_UNITS, metadata=meta)

        # random record
        n_rec = n_tr + n_samples
        x = filtered_noise(n_rec, dt=dt, rng=g_x, cutoff_hz=self.cutoff_hz, mean=0.0, std=self.x_std,
                           numtaps=self.numtaps, standardize_from=n_tr)
        e = filtered_noise(n_rec, dt=dt, rng=g_e, cutoff_hz=self.cutoff_hz, mean=self.e_mean, std=self.e_std,
                           clip=clip, numtaps=self.numtaps, standardize_from=n_tr)
        rec = simulate_record(x, np.gradient(x, dt, edge_order=2), e, n_tr)
        t_rec = dt * np.arange(n_samples, dtype=float)
        how_rand = {"kind": "filtered_noise", "cutoff_hz": float(self.cutoff_hz), "transient_samples": n_tr,
                    "x_std": float(self.x_std), "e_mean": float(self.e_mean), "e_std": float(self.e_std),
                    "e_clip": clip, "velocity": "central difference of x"}
        ident = dataset("identification", t_rec[:n_id], {k: v[:n_id] for k, v in rec.items()},
                        dict(how_rand, samples=[0, n_id]), True)
        sets: dict[str, Dataset] = {}
        nov = bool(self.noise_on_validation)
        for name in validation:
            if name == "random":
                sets[name] = dataset(name, t_rec[n_id:], {k: v[n_id:] for k, v in rec.items()},
                                     dict(how_rand, samples=[n_id, n_samples]), nov)
                continue
            if name == "sine_3hz":
                n = self._n(self.sine_3hz_duration, "sine_3hz_duration", dt)
                tt = dt * np.arange(-n_tr, n, dtype=float)
                xs, vs = sine(tt, frequency_hz=3.0), sine_rate(tt, frequency_hz=3.0)
                es = sine(tt, frequency_hz=0.5, amplitude=0.5, offset=1.6)
                how = {"kind": "sine", "x": "sin(2*pi*3*t) cm", "E": "0.5*sin(2*pi*0.5*t) + 1.6 V"}
            elif name == "sine_1hz":
                n = self._n(self.sine_1hz_duration, "sine_1hz_duration", dt)
                tt = dt * np.arange(-n_tr, n, dtype=float)
                xs, vs = sine(tt, frequency_hz=1.0), sine_rate(tt, frequency_hz=1.0)
                es = sine(tt, frequency_hz=1.0, offset=1.5)
                how = {"kind": "sine", "x": "sin(2*pi*t) cm", "E": "sin(2*pi*t) + 1.5 V"}
            else:
                period = float(self.loading_unloading_period)
                n = self._n(period * float(self.loading_unloading_cycles), "loading_unloading duration", dt)
                tt = dt * np.arange(-n_tr, n, dtype=float)
                kw = dict(period=period, amplitude=float(self.loading_unloading_amplitude),
                          shape=self.loading_unloading_shape)
                xs, vs = loading_unloading(tt, **kw), loading_unloading_rate(tt, **kw)
                es = np.full(tt.shape, float(self.loading_unloading_voltage))
                how = {"kind": "loading_unloading", **kw, "cycles": float(self.loading_unloading_cycles),
                       "E": float(self.loading_unloading_voltage)}
            if n < 2:
                raise ValueError(f"validation set {name!r} would have {n} samples; make its duration longer")
            how.update(transient_samples=n_tr, velocity="analytic")
            sets[name] = dataset(name, tt[n_tr:], simulate_record(xs, vs, es, n_tr), how, nov)
        meta = dict(base_meta, fingerprint_of="arrays of all sets and the scaling")
        return _finish(ident, sets, self.scaling, meta)


# ----------------------------------------------------------------------------
# CSV
# ----------------------------------------------------------------------------

class _Columns(Mapping):
    """Read-only mapping of CSV columns, converted to float on first access so that only
    the columns actually used are validated (bad values raise ``ValueError``)."""

    def __init__(self, header: list[str], rows: list[list[str]], path: str, first_line: int) -> None:
        self._index = {h: i for i, h in enumerate(header)}
        self._rows = rows
        self._path = path
        self._line0 = first_line
        self._cache: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        if key in self._cache:
            return self._cache[key]
        if key not in self._index:
            raise KeyError(key)
        j = self._index[key]
        out = np.empty(len(self._rows), dtype=float)
        for r, row in enumerate(self._rows):
            cell = row[j].strip()
            try:
                val = float(cell)
            except ValueError:
                raise ValueError(
                    f"{self._path}: column {key!r} has a non-numeric value {cell!r} at data row {r} "
                    f"(line {self._line0 + r})"
                ) from None
            if not math.isfinite(val):
                raise ValueError(
                    f"{self._path}: column {key!r} has a non-finite value {cell!r} at data row {r} "
                    f"(line {self._line0 + r})"
                )
            out[r] = val
        out.setflags(write=False)
        self._cache[key] = out
        return out

    def __iter__(self):
        return iter(self._index)

    @property
    def n_rows(self) -> int:
        return len(self._rows)

    def __len__(self) -> int:
        return len(self._index)


def read_csv(
    path: str | os.PathLike[str], *, columns: Mapping[str, str] | None = None, delimiter: str = ","
) -> "_Columns":
    """Read a CSV with a header row of column names; returns a lazy column mapping.

    ``columns`` renames ``{file name: channel name}``. Rows with a wrong number of
    fields, duplicate names and (on access) non-numeric or non-finite values raise
    ``ValueError`` with the column and row. Blank lines are not allowed inside the data.
    """
    path_s = os.fspath(path)
    try:  # utf-8-sig: a byte-order mark (spreadsheet exports) must not become part of the first name
        with open(path_s, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh, delimiter=delimiter))
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path_s}: not a UTF-8 text file ({exc})") from None
    except csv.Error as exc:  # e.g. a field longer than csv.field_size_limit()
        raise ValueError(f"{path_s}: malformed CSV ({exc})") from None
    if not rows:
        raise ValueError(f"{path_s}: empty file, expected a header row of column names")
    header = [h.strip() for h in rows[0]]
    data = rows[1:]
    while data and not any(c.strip() for c in data[-1]):
        data.pop()  # trailing newline(s) at the end of the file
    for r, row in enumerate(data):
        if len(row) != len(header):
            raise ValueError(
                f"{path_s}: data row {r} (line {r + 2}) has {len(row)} fields, the header has {len(header)}"
            )
    if columns:
        missing = [k for k in columns if k not in header]
        if missing:
            raise ValueError(f"{path_s}: columns to rename {missing} not in the header {header}")
        header = [str(columns.get(h, h)) for h in header]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise ValueError(f"{path_s}: duplicate column name(s) {dup}")
    return _Columns(header, data, path_s, 2)


def save_csv(path: str | os.PathLike[str], columns: Mapping[str, Any], *, delimiter: str = ",") -> Path:
    """Write equal-length columns (header + rows, ``repr`` floats: exact round trip)."""
    names = [str(k) for k in columns]
    arrays = [np.asarray(columns[k], dtype=float) for k in columns]
    n = {a.shape for a in arrays}
    if len(n) != 1 or any(a.ndim != 1 for a in arrays):
        raise ValueError(f"columns must be one-dimensional of equal length, got shapes {[a.shape for a in arrays]}")
    p = Path(path)
    with open(p, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, delimiter=delimiter)
        w.writerow(names)
        for row in zip(*(a.tolist() for a in arrays)):
            w.writerow([repr(v) for v in row])
    return p


class CSVData:
    """Recorded data from a CSV file; ``build(seed) -> DataBundle``.

    The record is split into the identification set (first ``n_identification``
    samples, or ``1 - validation_fraction`` of the record when ``n_identification`` is
    None) and one validation set named ``"recorded"`` (the rest). The sampling step comes
    from ``time_column`` (uniform steps required) or ``dt`` (both given: they must agree).
    ``inputs``/``aux`` are channel expressions (``derive_channel``); noise and scaling as
    in ``MRDamperData`` (noise fractions apply to the columns used, ``seed`` drives it).
    """

    def __init__(
        self,
        path: str,
        time_column: str | None = None,
        dt: float | None = None,
        columns: Mapping[str, str] | None = None,
        inputs: Sequence[str] = ("E", "v", "sign(v)"),
        output: str = "F",
        aux: Sequence[str] = ("x",),
        n_identification: int | None = None,
        validation_fraction: float = 0.5,
        scaling: str = "maxabs",
        output_noise: float = 0.0,
        input_noise: float | Mapping[str, float] = 0.0,
        noise_on_validation: bool = False,
        units: Mapping[str, str] | None = None,
        delimiter: str = ",",
    ) -> None:
        self.path = path
        self.time_column = time_column
        self.dt = dt
        self.columns = columns
        self.inputs = inputs
        self.output = output
        self.aux = aux
        self.n_identification = n_identification
        self.validation_fraction = validation_fraction
        self.scaling = scaling
        self.output_noise = output_noise
        self.input_noise = input_noise
        self.noise_on_validation = noise_on_validation
        self.units = units
        self.delimiter = delimiter

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters as a JSON-friendly dict."""
        return {k: _plain(v) for k, v in constructor_params(self).items()}

    def build(self, seed: int | np.random.Generator = 0) -> DataBundle:
        """Read, validate, split, add noise, derive channels and scale."""
        inputs = _str_list(self.inputs, "inputs")
        aux = _str_list(self.aux, "aux")
        if self.scaling not in SCALING_KINDS:
            raise ValueError(f"unknown scaling {self.scaling!r}; allowed: {list(SCALING_KINDS)}")
        cols = read_csv(self.path, columns=dict(self.columns) if self.columns else None, delimiter=self.delimiter)
        n = cols.n_rows
        if n < 2:
            raise ValueError(f"{self.path}: the record has {n} data rows, need at least 2")
        names = list(cols)
        needed = [self.output, *inputs, *aux]
        if self.time_column is not None and self.time_column not in names:
            raise ValueError(f"{self.path}: missing time column {self.time_column!r}; columns: {names}")
        # measured channels: every column except time; resolve expressions against them
        used: list[str] = []
        _collect_columns(needed, [k for k in names if k != self.time_column], used, self.path)
        measured = {k: np.asarray(cols[k]) for k in used}
        # sampling
        if self.time_column is not None:
            t = np.array(cols[self.time_column], dtype=float)
            steps = np.diff(t)
            h = (t[-1] - t[0]) / (n - 1)
            if not h > 0:
                raise ValueError(f"{self.path}: time column {self.time_column!r} is not increasing")
            bad = np.flatnonzero(np.abs(steps - h) > 1e-6 * h)
            if bad.size:
                r = int(bad[0])
                raise ValueError(
                    f"{self.path}: non-uniform time steps in column {self.time_column!r}: step {steps[r]!r} "
                    f"between data rows {r} and {r + 1}, mean step {h!r}"
                )
            if self.dt is not None:
                dt = float(self.dt)
                if not (dt > 0 and math.isfinite(dt)):
                    raise ValueError(f"dt must be positive and finite, got {self.dt!r}")
                if abs(dt - h) > 1e-6 * h:
                    raise ValueError(f"dt={self.dt!r} disagrees with the time column step {h!r}")
        else:
            if self.dt is None:
                raise ValueError("give time_column or dt: the sampling step is unknown")
            dt = float(self.dt)
            if not (dt > 0 and math.isfinite(dt)):
                raise ValueError(f"dt must be positive and finite, got {self.dt!r}")
            t = dt * np.arange(n, dtype=float)
        # split
        if self.n_identification is not None:
            n_id = _split_point(n, self.n_identification, True, f"{self.path}")
        else:
            frac = float(self.validation_fraction)
            if not 0.0 < frac < 1.0:
                raise ValueError(f"validation_fraction must be in (0, 1), got {self.validation_fraction!r}")
            n_id = _split_point(n, n - int(round(frac * n)), True, f"{self.path}")
        fractions = _noise_fractions(list(measured), self.output, self.output_noise, self.input_noise)
        g = as_generator(seed)
        g_id, g_val = g.spawn(2)
        units = dict(self.units or {})
        base_meta = {"source": "CSVData", "seed": _seed_info(seed), "recipe": {"builder": self.get_params()}}

        def dataset(name: str, sl: slice, gen: np.random.Generator, noisy: bool) -> Dataset:
            part = {k: v[sl] for k, v in measured.items()}
            if noisy:
                part, stds = add_noise(part, fractions, gen)
            else:
                stds = {k: 0.0 for k in part}
            meta = dict(base_meta, set=name, how={"kind": "recorded", "samples": [sl.start, sl.stop]},
                        noise={"applied": noisy, "fractions": fractions, "std": stds,
                               "on_validation": bool(self.noise_on_validation)})
            return make_dataset(name, t[sl], part, inputs=inputs, output=self.output, aux=aux,
                                units=units, metadata=meta)

        ident = dataset("identification", slice(0, n_id), g_id, True)
        rec = dataset("recorded", slice(n_id, n), g_val, bool(self.noise_on_validation))
        return _finish(ident, {"recorded": rec}, self.scaling, dict(base_meta))


def _collect_columns(exprs: Sequence[str], available: Sequence[str], used: list[str], where: str) -> None:
    """Columns that the expressions need (in first-use order); missing ones -> ValueError."""
    for expr in exprs:
        e = str(expr).strip()
        if e in available:
            if e not in used:
                used.append(e)
            continue
        if e == "v" and "x" in available:
            _collect_columns(["x"], available, used, where)
            continue
        call = _is_call(e)
        if call is not None and call[0] in TRANSFORMS:
            _collect_columns([call[1]], available, used, where)
            continue
        raise ValueError(
            f"{where}: missing column {e!r} (needed for channel {expr!r}); columns: {list(available)}; "
            f"transforms: {', '.join(f + '(...)' for f in TRANSFORMS)}"
        )


# ----------------------------------------------------------------------------
# save / load
# ----------------------------------------------------------------------------

BUNDLE_KIND = "workbench.DataBundle"
BUNDLE_VERSION = 1


def save_bundle(bundle: DataBundle, path: str | os.PathLike[str]) -> Path:
    """Write ``bundle`` as an ``.npz`` of float64 arrays plus a JSON header (no pickle)."""
    header: dict[str, Any] = {
        "kind": BUNDLE_KIND, "version": BUNDLE_VERSION, "fingerprint": bundle.fingerprint,
        "scaling": bundle.scaling.to_dict(), "metadata": _plain(bundle.metadata), "datasets": [],
    }
    arrays: dict[str, np.ndarray] = {}
    for i, ds in enumerate(bundle.datasets.values()):
        header["datasets"].append({
            "name": ds.name, "output_name": ds.output_name, "inputs": list(ds.inputs), "aux": list(ds.aux),
            "units": dict(ds.units), "metadata": _plain(ds.metadata),
        })
        arrays[f"d{i}_t"] = ds.t
        arrays[f"d{i}_out"] = ds.output
        for j, v in enumerate(ds.inputs.values()):
            arrays[f"d{i}_in{j}"] = v
        for j, v in enumerate(ds.aux.values()):
            arrays[f"d{i}_aux{j}"] = v
    arrays["header"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    p = Path(path)
    with open(p, "wb") as fh:
        np.savez(fh, **arrays)
    return p


def load_bundle(path: str | os.PathLike[str]) -> DataBundle:
    """Read a file written by ``save_bundle``; wrong kind/version or a fingerprint that
    does not match the arrays -> ``ValueError``."""
    p = os.fspath(path)
    try:
        npz = np.load(p, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{p}: not a data bundle file ({exc})") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise ValueError(f"{p}: not a data bundle file (expected an .npz archive)")
    with npz:
        if "header" not in npz.files:
            raise ValueError(f"{p}: not a data bundle file (no header)")
        try:
            header = json.loads(npz["header"].tobytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{p}: unreadable bundle header ({exc})") from None
        if not isinstance(header, dict) or header.get("kind") != BUNDLE_KIND:
            kind = header.get("kind") if isinstance(header, dict) else None
            raise ValueError(f"{p}: file kind {kind!r} is not {BUNDLE_KIND!r}")
        if header.get("version") != BUNDLE_VERSION:
            raise ValueError(f"{p}: bundle version {header.get('version')!r} is not supported (expected {BUNDLE_VERSION})")
        sets = []
        try:  # a truncated or hand-edited archive: missing arrays/keys, wrong types
            for i, d in enumerate(header["datasets"]):
                sets.append(Dataset(
                    name=d["name"], t=npz[f"d{i}_t"],
                    inputs={k: npz[f"d{i}_in{j}"] for j, k in enumerate(d["inputs"])},
                    output=npz[f"d{i}_out"], output_name=d["output_name"],
                    aux={k: npz[f"d{i}_aux{j}"] for j, k in enumerate(d["aux"])},
                    units=d["units"], metadata=d["metadata"],
                ))
            if not sets:
                raise ValueError(f"{p}: bundle has no datasets")
            scaling = Scaling.from_dict(header["scaling"])
            fp = header["fingerprint"]
        except (KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"{p}: corrupted data bundle ({type(exc).__name__}: {exc})") from None
    return DataBundle(
        identification=sets[0], validation={ds.name: ds for ds in sets[1:]},
        scaling=scaling, fingerprint=fp, metadata=header.get("metadata", {}),
    )
