"""``Scaling``: per-channel max-abs (or identity) scaling fitted on the identification set."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.core.dataset import Dataset

SCALING_KINDS = ("maxabs", "none")


def check_scaling_kind(kind: str) -> str:
    """``kind`` if it is one of :data:`SCALING_KINDS`, else ValueError listing them."""
    if kind not in SCALING_KINDS:
        raise ValueError(f"unknown scaling {kind!r}; allowed: {list(SCALING_KINDS)}")
    return kind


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
        check_scaling_kind(self.kind)
        scales = {}
        for k, v in dict(self.scales).items():
            fv = float(v)
            if not (fv > 0 and math.isfinite(fv)):
                raise ValueError(f"scale of channel {k!r} must be positive and finite, got {v!r}")
            scales[str(k)] = fv
        if self.kind == "none" and scales:
            raise ValueError("scaling 'none' takes no scales")
        object.__setattr__(self, "scales", MappingProxyType(scales))

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickled as its constructor's arguments (the read-only scales as a dict)."""
        return (Scaling, (self.kind, dict(self.scales)))

    @classmethod
    def fit(cls, ds: Dataset, kind: str = "maxabs") -> Scaling:
        """Max-abs of every channel of ``ds`` (or identity for ``"none"``).

        A channel that is identically zero has no max-abs scale: ``ValueError``.
        """
        check_scaling_kind(kind)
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
        """``{kind, scales: {channel: scale}}`` (JSON-safe; physical value = scale × scaled value)."""
        return {"kind": self.kind, "scales": dict(self.scales)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Scaling:
        """The scaling written by :meth:`to_dict` (ValueError naming a malformed entry)."""
        try:
            return cls(str(d["kind"]), dict(d.get("scales", {})))
        except KeyError:
            raise ValueError(f"scaling dict needs a 'kind' key, got keys {list(d)}") from None
