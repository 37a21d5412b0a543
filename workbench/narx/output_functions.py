"""Multi-valued functions of the output's own increments: ``sign(Δy)`` and ``|Δy|`` as NARX signals.

docs/design.md, "Output-driven hysteresis". With Δy(k) = y(k) - y(k-1), a term factor
``sign_dy(k-i)`` is sign(y(k-i) - y(k-i-1)) and ``abs_dy(k-i)`` is |y(k-i) - y(k-i-1)| (lags i >= 1),
so a factor at lag i reads the output back to k-i-1: a term's reach (:func:`reach`) is its lag plus one.
sign(0) = 0, as for the damper's measured sign(v) (Martins & Aguirre 2016, Definition 2.7), everywhere:
one-step regressors, the compiled free run, the sensitivity recursion and the equilibria.

In one-step prediction the derived columns come from the measured output; in free run the compiled
recursion computes them from its own past outputs. The sensitivity recursion differentiates |Δy|
(∂|Δy(k-i)|/∂y(k-i) = sign(Δy(k-i)) = -∂|Δy(k-i)|/∂y(k-i-1); 0 at Δy = 0) and treats sign(Δy) as
piecewise constant (derivative 0). Nothing here imports the rest of the package: ``narx.terms`` asks
:func:`derived` what a signal name means.

An *output key* is the output side of a term as a sorted tuple of entries ``(lag, power)`` for a factor
y(k-lag)^power and ``(lag, power, kind)`` for a derived factor (kind "sign" or "abs"); models without
derived factors have exactly the 2-tuples the polynomial recursion always had.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

#: function name prefix -> kind; a signal ``sign_dy`` is sign(Δy), ``abs_dy`` is |Δy|
KINDS = {"sign_d": "sign", "abs_d": "abs"}
_DERIVED_RE = re.compile(r"(sign|abs)_d([A-Za-z_][A-Za-z0-9_]*)")
#: the short names a config uses (``output_functions: [sign_dy, abs_dy]``) for the output ``y``
FUNCTIONS = ("sign_dy", "abs_dy")

Entry = tuple  # (lag, power) | (lag, power, kind)


def derived(signal: str) -> tuple[str, str] | None:
    """``"sign_dy"`` -> ("sign", "y"); ``"abs_dy"`` -> ("abs", "y"); any other name -> None."""
    m = _DERIVED_RE.fullmatch(signal)
    return None if m is None else (m.group(1), m.group(2))


def name(kind: str, base: str) -> str:
    """The signal name of ``kind`` ("sign" | "abs") of the increments of ``base``: ("sign", "y") -> "sign_dy"."""
    if kind not in ("sign", "abs"):
        raise ValueError(f"unknown output function kind {kind!r}; allowed: ['sign', 'abs']")
    return f"{kind}_d{base}"


def names_of(base: str) -> tuple[str, str]:
    """Both derived signal names of ``base``: ("sign_d<base>", "abs_d<base>")."""
    return name("sign", base), name("abs", base)


def reach(signal: str, lag: int) -> int:
    """How far back a factor at ``lag`` reads its base signal: lag + 1 for a derived signal, else lag."""
    return lag + 1 if derived(signal) is not None else lag


def check_functions(functions: Iterable[str], output: str = "y", what: str = "output_functions") -> tuple[str, ...]:
    """Validate configured function names (``sign_dy``, ``abs_dy`` for the output ``y``); returns them."""
    if isinstance(functions, str):
        raise ValueError(f"{what} must be a list of names, e.g. {list(names_of(output))}, got the string {functions!r}")
    out = []
    for f in functions:
        if not isinstance(f, str) or f not in names_of(output):
            raise ValueError(f"{what}: unknown output function {f!r}; allowed: {list(names_of(output))}")
        if f in out:
            raise ValueError(f"{what}: {f!r} is listed twice")
        out.append(f)
    return tuple(out)


# -- vectorised values (one-step regressors) ---------------------------------------------------


def derived_signal(kind: str, base: np.ndarray) -> np.ndarray:
    """sign(Δb) or |Δb| (N,) of a signal b (N,): element k is the function of b(k) - b(k-1); element 0
    (no predecessor) is 0 and never read by a regressor (its reach starts the rows at lag + 1)."""
    b = np.asarray(base, dtype=float)
    out = np.zeros(b.shape[0])
    d = np.diff(b)
    out[1:] = np.sign(d) if kind == "sign" else np.abs(d)
    return out


def with_derived(signals: Mapping[str, np.ndarray], wanted: Iterable[str]) -> dict[str, np.ndarray]:
    """``signals`` plus every derived signal of ``wanted`` that is missing and whose base is present."""
    out = dict(signals)
    for s in wanted:
        if s in out:
            continue
        d = derived(s)
        if d is not None and d[1] in out:
            out[s] = derived_signal(d[0], out[d[1]])
    return out


# -- output keys: the recursion's view of a term ------------------------------------------------


def output_key(factors: Iterable, output: str) -> tuple[Entry, ...]:
    """The output side of a term's ``factors`` (objects with signal, lag, power) as a sorted output key."""
    sd, ad = names_of(output)
    out: list[Entry] = []
    for f in factors:
        if f.signal == output:
            out.append((f.lag, f.power))
        elif f.signal == sd:
            out.append((f.lag, f.power, "sign"))
        elif f.signal == ad:
            out.append((f.lag, f.power, "abs"))
    return tuple(sorted(out))


def is_output_side(signal: str, output: str) -> bool:
    """The output or one of its derived signals."""
    return signal == output or signal in names_of(output)


def key_reach(key: Sequence[Entry]) -> int:
    """Output history an output key needs: the largest lag, plus one for a derived entry."""
    return max([0] + [e[0] + (1 if len(e) == 3 else 0) for e in key])


def has_derived(keys: Iterable[Sequence[Entry]]) -> bool:
    """Whether any of the output keys has a derived entry (a sign(Δy) or |Δy| factor)."""
    return any(len(e) == 3 for key in keys for e in key)


def static_value(key: Sequence[Entry], y_bar: float, direction: float) -> float:
    """The key's monomial at a quasi-static state: y = ȳ, sign(Δy) = ``direction``, |Δy| = 0."""
    v = 1.0
    for e in key:
        if len(e) == 2:
            v *= y_bar ** e[1]
        elif e[2] == "sign":
            v *= direction ** e[1]
        else:
            v *= 0.0
    return v


def static_factor(signal: str, power: int, direction: float) -> float:
    """A derived factor's quasi-static value: sign(Δy)^p = direction^p, |Δy|^p = 0."""
    kind = derived(signal)
    if kind is None:
        raise ValueError(f"{signal!r} is not a function of a signal's increments")
    return float(direction**power) if kind[0] == "sign" else 0.0


def static_gradient(key: Sequence[Entry], y_bar: float, direction: float, n_lags: int) -> np.ndarray:
    """∂(monomial)/∂y(k-l), l = 1..n_lags, at the quasi-static state (ȳ, sign = ``direction``, |Δy| = 0).

    |Δy(k-i)| is differentiated one-sidedly along the branch: ∂/∂y(k-i) = direction = -∂/∂y(k-i-1).
    """
    grad = np.zeros(n_lags)
    for j, e in enumerate(key):
        rest = static_value([x for jj, x in enumerate(key) if jj != j], y_bar, direction)
        if rest == 0.0:
            continue
        for lag, d in entry_partials_static(e, y_bar, direction):
            grad[lag - 1] += rest * d
    return grad


def entry_partials_static(e: Entry, y_bar: float, direction: float) -> list[tuple[int, float]]:
    """The partial derivatives of one output-key entry at a quasi-static state (y = ȳ, sign(Δy) =
    ``direction``, |Δy| = 0), as (lag, ∂/∂y(k − lag)) pairs: a power p of y gives p·ȳ^(p−1) at its lag;
    |Δy(k − lag)| = |y(k − lag) − y(k − lag − 1)| gives +``direction`` at its lag and −``direction`` at the
    next; sign(Δy) and higher powers of |Δy| give none (piecewise constant, or a zero derivative at |Δy| = 0).
    """
    lag, p = e[0], e[1]
    if len(e) == 2:
        return [(lag, p * y_bar ** (p - 1))]
    if e[2] == "sign" or p > 1:  # sign: piecewise constant; |Δy|^p, p > 1: derivative p|Δy|^(p-1)·… = 0
        return []
    return [(lag, direction), (lag + 1, -direction)]


# -- arrays along a free run (sensitivity recursion) -------------------------------------------


def entry_value(e: Entry, lagged: Mapping[int, np.ndarray]) -> np.ndarray:
    """The factor of entry ``e`` along a run: ``lagged[l]`` is y(k-l) over the rows."""
    lag, p = e[0], e[1]
    if len(e) == 2:
        v = lagged[lag]
    else:
        d = lagged[lag] - lagged[lag + 1]
        v = np.sign(d) if e[2] == "sign" else np.abs(d)
    return v if p == 1 else v**p


def entry_partials(e: Entry, lagged: Mapping[int, np.ndarray]) -> list[tuple[int, np.ndarray]]:
    """(l, ∂factor/∂y(k-l)) pairs of entry ``e`` along a run; none for sign(Δy) (piecewise constant)."""
    lag, p = e[0], e[1]
    if len(e) == 2:
        if p == 1:
            return [(lag, np.ones_like(lagged[lag]))]
        return [(lag, p * (lagged[lag] if p == 2 else lagged[lag] ** (p - 1)))]
    if e[2] == "sign":
        return []
    d = lagged[lag] - lagged[lag + 1]
    g = np.sign(d) if p == 1 else p * np.abs(d) ** (p - 1) * np.sign(d)
    return [(lag, g), (lag + 1, -g)]
