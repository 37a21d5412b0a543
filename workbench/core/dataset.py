"""The ``Dataset``: a frozen record of named input channels and one output (docs/design.md, contracts)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.core.validation import check_finite, input_array, numeric_array, positive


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
                raise ValueError(f"input channel {key!r} has {arr.shape[0]} samples, time vector has {n}")
            inputs[key] = arr
        out = _frozen_array(self.output, self.output_name)
        if out.shape[0] != n:
            raise ValueError(f"output {self.output_name!r} has {out.shape[0]} samples, time vector has {n}")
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

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickled as its constructor's arguments (the read-only mappings as dicts; e.g. for a worker process)."""
        return (
            Dataset,
            (
                self.name,
                self.t,
                dict(self.inputs),
                self.output,
                self.output_name,
                dict(self.aux),
                dict(self.units),
                dict(self.metadata),
            ),
        )

    @property
    def input_names(self) -> tuple[str, ...]:
        """The input channels' names, in the order of ``inputs`` (the columns of :attr:`input_matrix`)."""
        return tuple(self.inputs)

    @property
    def input_matrix(self) -> np.ndarray:
        """Inputs stacked column-wise, shape (N, n_inputs), in ``input_names`` order."""
        return np.column_stack([self.inputs[k] for k in self.inputs]) if self.inputs else np.empty((len(self), 0))

    @property
    def dt(self) -> float:
        """The sampling step t[1] − t[0] in seconds (ValueError for a record of fewer than 2 samples)."""
        if self.t.shape[0] < 2:
            raise ValueError(f"dataset {self.name!r} has fewer than 2 samples: no sampling step")
        return float(self.t[1] - self.t[0])

    def __repr__(self) -> str:
        dt = f"{self.dt:g} s" if len(self) > 1 else "—"
        units = f", units={dict(self.units)}" if self.units else ""
        return (
            f"Dataset({self.name!r}, N={len(self)}, dt={dt}, inputs={list(self.input_names)} -> "
            f"{self.output_name!r}{units}, scaled={bool(self.metadata.get('scaled', False))})"
        )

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

    @classmethod
    def from_arrays(
        cls,
        u: Any,
        y: Any,
        *,
        dt: float,
        inputs: Sequence[str] | None = None,
        output: str = "y",
        units: Mapping[str, str] | None = None,
        name: str = "arrays",
    ) -> Dataset:
        """A record from NumPy arrays: inputs ``u`` (N, n_inputs) (or (N,) for one input), output ``y``
        (N,), sampling step ``dt`` (s; ``t = dt·arange(N)``).

        ``inputs`` names the columns of ``u`` (default ``u1, u2, …``; ``u`` for one), ``output`` the output;
        ``units`` maps channel names to units (e.g. ``{"F": "N", "v": "m/s"}``). Values are physical: the
        record is not scaled (``metadata["scaled"]`` is False). Bad input -> one ValueError naming the
        argument: a non-numeric dtype, a wrong shape or length, a NaN/inf (with its row), repeated or
        unknown channel names.
        """
        yv = numeric_array(y, "y")
        if yv.ndim != 1:
            raise ValueError(f"y must be one-dimensional (N,), got shape {yv.shape}")
        check_finite(yv, "y")
        u, inputs = _labelled_columns(u, inputs)
        uv = numeric_array(u, "u")
        if uv.ndim not in (1, 2):
            raise ValueError(f"u must be (N,) or (N, n_inputs), got shape {uv.shape}")
        U = input_array(uv, uv.shape[1] if uv.ndim == 2 else 1, "u")
        if U.shape[0] != yv.shape[0]:
            raise ValueError(f"u has {U.shape[0]} samples but y has {yv.shape[0]} (their lengths must match)")
        if yv.shape[0] == 0:  # else the first check to fail is a scaling's "max |value| = 0"
            raise ValueError("u and y hold no samples: a record needs at least one")
        names = _channel_names(inputs, U.shape[1], output)
        unit_map = dict(units or {})
        unknown = sorted(set(unit_map) - {*names, output})
        if unknown:
            raise ValueError(f"units: unknown channel(s) {unknown}; channels: {[*names, output]}")
        step = positive(dt, "dt")
        return cls(
            name=str(name),
            t=step * np.arange(yv.shape[0]),
            inputs={n: U[:, j] for j, n in enumerate(names)},
            output=yv,
            output_name=output,
            units={k: str(v) for k, v in unit_map.items()},
            metadata={"source": "arrays", "scaled": False},
        )

    def replace(self, **changes: Any) -> Dataset:
        """A copy with some fields replaced (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def slice(self, start: int | None = None, stop: int | None = None, *, name: str | None = None) -> Dataset:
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


def _labelled_columns(u: Any, inputs: Sequence[str] | None) -> tuple[Any, Sequence[str] | None]:
    """A data frame's columns by label: (``u``, ``inputs``) unchanged for an array or a frame whose labels
    are not all strings; else ``inputs`` defaults to the labels, and named ``inputs`` select and order the
    frame's columns by label (never by position). ValueError naming a label the frame lacks."""
    columns = getattr(u, "columns", None)
    if columns is None or isinstance(u, np.ndarray):
        return u, inputs
    labels = list(columns)
    if not labels or not all(isinstance(c, str) for c in labels):
        return u, inputs
    if inputs is None:
        return u, labels
    names = [inputs] if isinstance(inputs, str) else list(inputs)
    missing = [n for n in names if n not in labels]
    if missing:
        raise ValueError(f"inputs: column(s) {missing} not in the data frame's columns {labels}")
    return np.column_stack([numeric_array(u[n], f"u[{n!r}]") for n in names]), names


def _channel_names(inputs: Sequence[str] | None, n_inputs: int, output: str) -> list[str]:
    """The input channel names of :meth:`Dataset.from_arrays`, checked (ValueError naming ``inputs``)."""
    if not isinstance(output, str) or not output:
        raise ValueError(f"output must be a channel name, got {output!r}")
    if inputs is None:
        names = ["u"] if n_inputs == 1 else [f"u{j + 1}" for j in range(n_inputs)]
    elif isinstance(inputs, str):
        names = [inputs]
    else:
        names = list(inputs)
    if len(names) != n_inputs or not all(isinstance(n, str) and n for n in names):
        raise ValueError(f"inputs must name the {n_inputs} column(s) of u, got {inputs!r}")
    if len(set(names)) != len(names) or output in names:
        raise ValueError(f"inputs {names} and output {output!r} must be distinct channel names")
    return names
