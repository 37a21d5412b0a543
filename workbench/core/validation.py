"""Argument checks with messages that name the offending key, column or value."""

from __future__ import annotations

import dataclasses
import math
import sys
import typing
from collections.abc import Sequence
from typing import Any

import numpy as np

#: The largest lag a model file may declare (a term ``y(k-1001)``, an RBF ``ylag``/``xlag`` above it is
#: refused when the file is read; docs/reliability.md, "Reliability 4"). The workbench's models use lags of
#: at most a few tens of samples; a lag of 20000 makes ``equilibria()`` run for minutes and one of 10^9
#: asks for gigabytes, so such a file is damaged or hostile, never a model to evaluate.
MAX_MODEL_LAG = 1000


def check_model_lag(lag: int, what: str) -> None:
    """ValueError naming ``what`` (a term, ``ylag``) when ``lag`` exceeds :data:`MAX_MODEL_LAG`."""
    if lag > MAX_MODEL_LAG:
        raise ValueError(
            f"{what} reaches {lag} samples back, above the limit of {MAX_MODEL_LAG} for a model file "
            "(workbench.core.validation.MAX_MODEL_LAG): refused"
        )


def first_nonfinite(a: np.ndarray) -> int | None:
    """Flat index of the first NaN/inf of ``a``, or None; one pass when all values are finite."""
    if np.isfinite(a).all():
        return None
    return int(np.flatnonzero(~np.isfinite(a.ravel()))[0])


def check_finite(a: np.ndarray, what: str) -> None:
    """ValueError naming ``what``, the bad value and its row when ``a`` (N,) or (N, M) is not finite.

    ``what`` is a phrase such as ``"dataset 'random': channel 'F'"``; for 2-D arrays the column is
    given as ``[row, col]``.
    """
    i = first_nonfinite(np.asarray(a))
    if i is None:
        return
    a = np.asarray(a)
    where = f"row {i}" if a.ndim <= 1 else f"row {i // a.shape[1]}, column {i % a.shape[1]}"
    raise ValueError(f"{what} has a non-finite value {float(a.ravel()[i])!r} at {where}")


def signal_1d(a: Any, name: str, min_samples: int = 1) -> np.ndarray:
    """``a`` as a finite float64 signal (N,) with N >= ``min_samples``, else ValueError naming ``name``, the bad
    value and its sample."""
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if arr.shape[0] < min_samples:
        raise ValueError(f"{name} needs at least {min_samples} samples, got {arr.shape[0]}")
    i = first_nonfinite(arr)
    if i is not None:
        raise ValueError(f"{name} has a non-finite value {float(arr[i])!r} at sample {i}")
    return arr


def as_generator(rng: np.random.Generator | int | np.integer) -> np.random.Generator:
    """A ``Generator`` as is, or ``numpy.random.default_rng(seed)`` for an int seed."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        if rng < 0:
            raise ValueError(f"seed must be a non-negative integer, got {rng!r}")
        return np.random.default_rng(int(rng))
    raise ValueError(f"rng must be a numpy.random.Generator or an int seed, got {type(rng).__name__} {rng!r}")


def positive(value: Any, name: str) -> float:
    """``value`` as a positive finite float, else ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not (v > 0.0 and math.isfinite(v)):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def number(value: Any, name: str, *, positive: bool = True) -> float:
    """``value`` as a finite float (``positive``: > 0), else ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (positive and v <= 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def integer(value: Any, name: str, minimum: int) -> int:
    """``value`` as an int >= ``minimum`` (bools refused), else ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def divergence_bound(y_reference: np.ndarray, factor: float) -> float:
    """|y| beyond ``factor`` × max |y_reference| counts as a diverged free run (docs/design.md, decisions).

    ``factor`` must be positive; a zero reference gives a tiny positive bound rather than 0.
    """
    f = positive(factor, "divergence_factor")
    return f * max(1e-300, float(np.max(np.abs(np.asarray(y_reference, dtype=float)))))


def simulation_bound(y0: np.ndarray, bound: float | None) -> float:
    """The |y| limit of a free run: ``bound`` (must be positive; ``inf`` means none, capped at the largest
    float so that an infinite value still counts as a divergence), or 1e6 × max(1, max |y0|) when None."""
    if bound is None:
        b = 1e6 * max(1.0, float(np.max(np.abs(y0), initial=0.0)))
    else:
        b = check_bound(bound)
    return min(b, sys.float_info.max)


def cut_at_divergence(y: np.ndarray, start: int, bound: float) -> np.ndarray:
    """Mark the free runs ``y`` (B, N) as diverged from their first sample at or after ``start`` whose magnitude
    exceeds ``bound`` or is not finite: that sample and the rest of the row become NaN, in place.

    Returns
    -------
    numpy.ndarray
        (B,) the index of that first sample per row, -1 where the run stayed bounded.
    """
    bad = ~(np.abs(y[:, start:]) <= bound)
    div = np.where(bad.any(axis=1), start + np.argmax(bad, axis=1), -1)
    for i in np.flatnonzero(div >= 0):
        y[i, div[i] :] = np.nan
    return div


def check_bound(bound: Any) -> float:
    """A free run's ``bound`` as given by the user (units of the data): a number > 0 (``inf`` for none), else
    ValueError quoting the value as given -- checked before any conversion to the model's units, so that the
    message shows the user's value, not the value divided by the output scale."""
    if isinstance(bound, bool) or not isinstance(bound, (int, float, np.integer, np.floating)):
        raise ValueError(f"bound must be a number > 0 (inf for none, None for the default), got {bound!r}")
    b = float(bound)
    if not b > 0.0:
        raise ValueError(f"bound must be a number > 0 (inf for none, None for the default), got {bound!r}")
    return b


def numeric_array(value: Any, name: str) -> np.ndarray:
    """``value`` as a float64 array when it holds real numbers (ints or floats), else ValueError naming
    ``name`` and the dtype (strings, objects, complex and booleans are refused, not coerced)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must hold real numbers, got an array of dtype {arr.dtype} ({arr.dtype.kind!r})")
    return arr.astype(float, copy=False)


def input_array(u: Any, n_inputs: int, name: str = "u") -> np.ndarray:
    """Inputs as a finite float64 (N, n_inputs) array: a (N,) vector is one input. ValueError naming
    ``name`` for a wrong dtype, shape or a non-finite value (with its row and column)."""
    arr = numeric_array(u, name)
    if arr.ndim == 1 and n_inputs == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != n_inputs:
        raise ValueError(f"{name} must have shape (N, {n_inputs}) (one column per input), got {arr.shape}")
    check_finite(arr, name)
    return arr


def nonnegative(value: Any, name: str) -> float:
    """``value`` as a finite float >= 0 (bools refused), else ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def fraction(value: Any, name: str) -> float:
    """``value`` as a float in [0, 1) (bools refused), else ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be in [0, 1), got {value!r}")
    v = float(value)
    if not 0.0 <= v < 1.0:
        raise ValueError(f"{name} must be in [0, 1), got {value!r}")
    return v


def choice(value: Any, name: str, allowed: Sequence[Any]) -> Any:
    """``value`` when it is one of ``allowed``, else ValueError naming ``name``, the value and the choices."""
    if isinstance(value, bool) or value not in tuple(allowed):
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return value


def literal_fields(obj: Any) -> None:
    """Check every dataclass field of ``obj`` annotated ``typing.Literal[...]`` with :func:`choice`."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        hint = hints.get(f.name)
        if typing.get_origin(hint) is typing.Literal:
            choice(getattr(obj, f.name), f.name, typing.get_args(hint))


def positive_number(value: Any, name: str, *, finite: bool = True) -> float:
    """``value`` as a float > 0 (``finite``: and finite), refusing bools and non-numbers (``"3"``), else
    ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a positive{' finite' if finite else ''} number, got {value!r}")
    v = float(value)
    if not (v > 0.0 and (math.isfinite(v) or not finite)):
        raise ValueError(f"{name} must be a positive{' finite' if finite else ''} number, got {value!r}")
    return v


def finite_number(value: Any, name: str) -> float:
    """``value`` as a finite float, refusing bools and non-numbers, else ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def boolean(value: Any, name: str) -> bool:
    """``value`` when it is True or False (not 0/1 or "yes"), else ValueError naming ``name``."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def json_numbers(value: Any, name: str) -> Any:
    """``value`` as read from a JSON document, checked to be a number or a (nested) list of numbers: a
    string (``"0.5"``), a bool (``true``, read as 1.0) or an object among them is refused, not converted.

    Parameters
    ----------
    value
        The document's entry.
    name
        Its key, for the message.

    Returns
    -------
    Any
        ``value`` unchanged.

    Raises
    ------
    ValueError
        Naming ``name`` and the first entry that is not a number.
    """
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, (list, tuple)):
            stack.extend(v)
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{name} must hold JSON numbers, got {v!r} (of type {type(v).__name__})")
    return value
