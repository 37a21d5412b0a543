"""Channel expressions: derived channels (``v`` = d/dt of ``x``, ``sign(v)``, ...), their units, and
``make_dataset`` from measured channels."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.validation import check_finite

#: Transforms usable in channel expressions: ``name(expr)``.
TRANSFORMS: Mapping[str, str] = MappingProxyType(
    {
        "sign": "sign with sign(0) = 0 (phi of Martins & Aguirre 2016, Definition 2.7)",
        "diff": "backward difference a[k] - a[k-1]; no previous sample at k = 0, so diff[0] = 0",
        "ddt": "time derivative, second-order central difference (numpy.gradient, edge_order=2)",
        "abs": "absolute value",
    }
)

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


def check_channel_lists(inputs: Sequence[str], output: str, aux: Sequence[str] = ()) -> None:
    """Inputs must be distinct and differ from the output (a repeated input would be dropped by the
    name-keyed dataset, silently changing the model): ValueError naming the repeated channel."""
    names = [str(k).strip() for k in inputs]
    if not names:
        raise ValueError("inputs: empty list; a NARX model needs at least one input channel")
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise ValueError(f"inputs: channel {n!r} appears more than once in {list(inputs)}; list each input once")
        seen.add(n)
    if str(output) in seen:
        raise ValueError(f"inputs: {output!r} is the output channel; it cannot also be an input")
    aux_names = [str(k).strip() for k in aux]
    if len(set(aux_names)) != len(aux_names):
        raise ValueError(f"aux: a channel appears more than once in {list(aux)}")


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
        check_finite(np.asarray(arr, dtype=float), f"dataset {name!r}: channel {key!r}")
    dt = float(t[1] - t[0]) if t.shape[0] >= 2 else 1.0
    units = dict(units or {})
    if output not in measured:
        raise ValueError(f"output {output!r} is not a measured channel; available: {list(measured)}")
    check_channel_lists(inputs, output, aux)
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
