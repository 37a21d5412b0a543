"""The ``Dataset``: a frozen record of named input channels and one output (docs/design.md, contracts)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np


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
