"""A polynomial NARX model solved for its command, one step at a time (docs/design.md, "Control").

(About 300 lines: the expansion of every term into a polynomial in the unknown command, its generated
evaluation and the real-root choice are one algorithm.)

The model y(k) = Σ_i θ_i p_i(k) is read through its terms and parameters only. Let the command channel c
(the damper: ``E``) enter the terms at lags l ≥ d, d the smallest (the *delay*): the command c(k) chosen at
step k acts first on y(k + d). With every other factor known — past outputs, past commands c(k + d − l),
l > d, and the other inputs (x, v, sign(v)) — the model equation for y(k + d) is a polynomial in
w = c(k)::

    y(k + d) = Σ_p a_p(k + d) w^p,

solved for y(k + d) = y_d(k + d): in closed form when it is affine in w (p ≤ 1), else the real roots
(closed-form quadratic, ``numpy.roots`` above), the admissible root nearest the previous command. Derived
channels of the command (``diff(E)`` = E(k) − E(k−1), affine in the samples) are expanded into the same
polynomial; non-polynomial or non-causal ones (``sign(E)``, ``abs(E)``, ``ddt(E)``) are refused.

Units: the model may be identified in scaled units (each channel divided by its max-abs on the
identification set). Outputs, targets and commands here are *physical*; the scales are folded into the
generated coefficients, so the inverse works in the units the model's inputs are in and reports physical
commands.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from workbench.control.limits import REACHED, SATURATED, UNREACHABLE, channel_scales
from workbench.narx.model import PolynomialNARX
from workbench.narx.terms import Term

#: a polynomial in the unknown command w and past commands: (power of w, ((lag, power), ...)) -> coefficient
Poly = dict[tuple[int, tuple[tuple[int, int], ...]], float]


class PolynomialModelLike(Protocol):
    """What the inverse reads of a fitted polynomial model (``pipelines.polynomial.PolynomialFitted``)."""

    model: PolynomialNARX
    input_names: tuple[str, ...]
    output_name: str


def _mul(a: Poly, b: Poly) -> Poly:
    out: Poly = defaultdict(float)
    for (pa, ma), ca in a.items():
        for (pb, mb), cb in b.items():
            past: dict[int, int] = defaultdict(int)
            for lag, p in (*ma, *mb):
                past[lag] += p
            out[(pa + pb, tuple(sorted(past.items())))] += ca * cb
    return dict(out)


def _sample(lag: int, power: int, d: int) -> Poly:
    """c(k - lag)^power in the step's variables (w = c(k - d))."""
    return {(power, ()): 1.0} if lag == d else {(0, ((lag, power),)): 1.0}


def _factor_poly(kind: str, lag: int, power: int, d: int, scale: float) -> Poly:
    """(c(k-lag)/s)^p, or ((c(k-lag) - c(k-lag-1))/s)^p for ``diff``, expanded."""
    if kind == "plain":
        return {key: v / scale**power for key, v in _sample(lag, power, d).items()}
    out: Poly = {}
    for i in range(power + 1):  # binomial expansion of (c(k-lag) - c(k-lag-1))^p
        part = _mul(
            _sample(lag, i, d) if i else {(0, ()): 1.0}, _sample(lag + 1, power - i, d) if power - i else {(0, ()): 1.0}
        )
        coef = math.comb(power, i) * (-1.0) ** (power - i) / scale**power
        for key, v in part.items():
            out[key] = out.get(key, 0.0) + coef * v
    return out


def command_channels(channels: Sequence[str], command: str) -> dict[str, str]:
    """Channels that depend on the command: ``{channel: "plain" | "diff"}``; ValueError for any other
    dependence (``sign(E)``, ``abs(E)``: not polynomial; ``ddt(E)``: uses E(k+1), not causal)."""
    if command not in channels:
        raise ValueError(f"command channel {command!r} is not an input of the model; inputs: {list(channels)}")
    out = {command: "plain"}
    word = re.compile(rf"(?<![\w]){re.escape(command)}(?![\w])")
    for ch in channels:
        if ch == command or not word.search(ch):
            continue
        if re.fullmatch(rf"\s*diff\(\s*{re.escape(command)}\s*\)\s*", ch):
            out[ch] = "diff"
            continue
        raise ValueError(
            f"input channel {ch!r} is derived from the command {command!r} in a way the inverse cannot solve "
            f"for (only {command!r} itself and diff({command}) are polynomial and causal in the command)"
        )
    return out


class PolynomialInverse:
    """The polynomial model ``fitted`` solved for its ``command`` channel.

    ``scales``: channel -> scale of the model's units (model value = physical / scale; the data's
    ``Scaling.scales``, empty or None for physical units). ``delay`` d: the command chosen at step k acts
    first on y(k + d); ``max_lag``: the model's initial-condition window. ``bind(inputs)`` takes the other
    input channels over a record (physical, (N,) each) before ``predict``/``solve``.
    """

    kind = "polynomial"

    def __init__(self, fitted: PolynomialModelLike, command: str, scales: Mapping[str, float] | None = None) -> None:
        self.model = fitted.model
        self.input_names = tuple(fitted.input_names)
        self.command = str(command)
        self.output_name = str(fitted.output_name)
        self.scale = channel_scales(scales, (*self.input_names, self.output_name))
        self.kinds = command_channels(self.input_names, self.command)
        alias = dict(zip(self.model.inputs, self.input_names))
        self._kind_of = {a: self.kinds[ch] for a, ch in alias.items() if ch in self.kinds}
        self._other = {a: ch for a, ch in alias.items() if ch not in self.kinds}
        lags = [f.lag for t in self.model.terms for f in t.factors if f.signal in self._kind_of]
        if not lags:
            raise ValueError(f"the model has no term of the command {self.command!r}: it cannot be inverted for it")
        self.delay = min(lags)
        # diff(E)(k-l) reads E(k-l-1): one more sample of history than the model's terms say
        extra = [f.lag + 1 for t in self.model.terms for f in t.factors if self._kind_of.get(f.signal) == "diff"]
        self.max_lag = max([self.model.max_lag, *extra])
        self.groups = self._groups()
        self.degree = max(pw for (_, pw, _) in self.groups)
        self.source = self._source()
        self._coeffs = None
        self.n = 0

    def _term_poly(self, t: Term) -> Poly:
        alias = dict(zip(self.model.inputs, self.input_names))
        poly: Poly = {(0, ()): 1.0}
        for f in t.factors:
            if f.signal in self._kind_of:
                s = self.scale[alias[f.signal]]
                poly = _mul(poly, _factor_poly(self._kind_of[f.signal], f.lag, f.power, self.delay, s))
        return poly

    def _groups(self) -> dict[tuple, list[tuple[Term, float]]]:
        """(output monomial, power of w, past-command monomial) -> [(other-input part, coefficient)]."""
        y = self.model.output
        groups: dict[tuple, list[tuple[Term, float]]] = defaultdict(list)
        for t, theta in zip(self.model.terms, self.model.theta):
            ymono = tuple((f.lag, f.power) for f in t.factors if f.signal == y)
            other = Term(tuple(f for f in t.factors if f.signal in self._other))
            for (pw, past), coef in self._term_poly(t).items():
                if coef != 0.0:
                    groups[(ymono, pw, past)].append((other, float(theta) * coef))
        return dict(sorted(groups.items()))

    def _time_varying(self) -> list[tuple]:
        return [key for key, parts in self.groups.items() if not all(o.is_constant for o, _ in parts)]

    def _source(self) -> str:
        """Python source of ``_make(G...)`` -> ``_coeffs(k, y, c)`` -> (a_0, ..., a_degree) in model units."""
        varying = self._time_varying()
        inv_sy = 1.0 / self.scale[self.output_name]
        ylags = sorted({lag for (ym, _, _) in self.groups for lag, _ in ym})
        clags = sorted({lag for (_, _, past) in self.groups for lag, _ in past})
        sums: dict[int, list[str]] = defaultdict(list)
        for key, parts in self.groups.items():
            ym, pw, past = key
            coef = f"G{varying.index(key)}[k]" if key in varying else f"({sum(c for _, c in parts)!r})"
            mono = [f"y{lag}" if p == 1 else f"y{lag}**{p}" for lag, p in ym]
            mono += [f"c{lag}" if p == 1 else f"c{lag}**{p}" for lag, p in past]
            sums[pw].append("*".join([coef, *mono]))
        names = [f"G{i}" for i in range(len(varying))]
        lines = [f"def _make({', '.join(names)}):", "    def _coeffs(k, y, c):"]
        lines += [f"        y{lag} = y[k - {lag}] * {inv_sy!r}" for lag in ylags]
        lines += [f"        c{lag} = c[k - {lag}]" for lag in clags]
        lines.append(
            "        return (" + ", ".join(" + ".join(sums[p]) or "0.0" for p in range(self.degree + 1)) + ",)"
        )
        lines.append("    return _coeffs")
        return "\n".join(lines)

    def bind(self, inputs: Mapping[str, Any], n: int | None = None) -> PolynomialInverse:
        """Take the other input channels over a record (physical units, (N,) each; ``n`` samples when the
        model has no other input); returns self."""
        missing = [ch for ch in self._other.values() if ch not in inputs]
        if missing:
            raise ValueError(f"inputs lack channel(s) {missing}; the model reads {list(self._other.values())}")
        sig = {}
        for a, ch in self._other.items():
            arr = np.asarray(inputs[ch], dtype=float)
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise ValueError(f"input channel {ch!r} must be a finite 1-D array, got shape {arr.shape}")
            sig[a] = arr / self.scale[ch]
        lengths = {a: s.shape[0] for a, s in sig.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"input channels have different lengths: {lengths}")
        if lengths:
            n = next(iter(lengths.values()))
        elif n is None:
            raise ValueError("the model has no input besides the command: give the record's length n")
        elif isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be the record's length, an integer >= 1, got {n!r}")
        arrays = [self._group_array(self.groups[key], sig, n).tolist() for key in self._time_varying()]
        namespace: dict[str, Any] = {}
        exec(compile(self.source, f"<narx-inverse {len(self.groups)} groups>", "exec"), namespace)
        self._coeffs = namespace["_make"](*arrays)
        self.n = n
        return self

    @staticmethod
    def _group_array(parts: list[tuple[Term, float]], sig: Mapping[str, np.ndarray], n: int) -> np.ndarray:
        """Σ coefficient · other-input part at every k (NaN before its largest lag), (N,)."""
        out = np.zeros(n)
        for other, coef in parts:
            col = np.full(n, coef)
            for f in other.factors:
                col[f.lag :] *= sig[f.signal][: n - f.lag] ** f.power
                col[: f.lag] = np.nan
            out += col
        return out

    @property
    def record_length(self) -> int | None:
        """The samples of the record bound by :meth:`bind` (None before): a target may be no longer."""
        return None if self._coeffs is None else int(self.n)

    def coefficients(self, k: int, y: Sequence[float], c: Sequence[float]) -> tuple[float, ...]:
        """(a_0, ..., a_P) of y(k) = Σ a_p w^p, w = c(k - d), in the model's output units."""
        if self._coeffs is None:
            raise ValueError("bind(inputs) the record's other input channels first")
        try:
            return self._coeffs(k, y, c)
        except OverflowError:  # a power of a huge value (a diverged run): not a number
            return (math.nan,) * (self.degree + 1)

    def predict(self, k: int, y: Sequence[float], c: Sequence[float]) -> float:
        """The model's y(k) [physical] from y(k-1), ... and commands c up to c(k - d) (physical)."""
        a = self.coefficients(k, y, c)
        w, v = c[k - self.delay], 0.0
        for ap in reversed(a):
            v = v * w + ap
        return v * self.scale[self.output_name]

    def solve(
        self, k: int, target: float, y: Sequence[float], c: Sequence[float], lo: float, hi: float, previous: float
    ) -> tuple[float, int]:
        """The command c(k - d) in [lo, hi] for y(k) = ``target`` (physical): (command, status)."""
        a = self.coefficients(k, y, c)
        return solve_polynomial(a, target / self.scale[self.output_name], lo, hi, previous)


def _value(a: Sequence[float], w: float) -> float:
    v = 0.0
    for ap in reversed(a):
        v = v * w + ap
    return v


def real_roots(a: Sequence[float]) -> list[float]:
    """Real roots of Σ a_p w^p (trailing zero coefficients dropped): closed form up to degree 2."""
    p = len(a) - 1
    while p > 0 and a[p] == 0.0:
        p -= 1
    if p == 0:
        return []
    if p == 1:
        return [-a[0] / a[1]]
    if p == 2:
        disc = a[1] * a[1] - 4.0 * a[2] * a[0]
        if disc < 0.0:
            return []
        q = -0.5 * (a[1] + math.copysign(math.sqrt(disc), a[1]))  # no cancellation (Numerical Recipes 5.6)
        roots = [q / a[2]]
        if q != 0.0:
            roots.append(a[0] / q)
        return roots
    r = np.roots(np.asarray(a[: p + 1], dtype=float)[::-1])
    return [float(x.real) for x in r if abs(x.imag) <= 1e-9 * max(1.0, abs(x.real))]


def solve_polynomial(a: Sequence[float], target: float, lo: float, hi: float, previous: float) -> tuple[float, int]:
    """w in [lo, hi] with Σ a_p w^p = target: the admissible real root nearest ``previous`` (status
    REACHED); without one, the admissible w nearest the target (the ends and the interior stationary
    points), SATURATED at an end, UNREACHABLE inside (ties: nearest ``previous``)."""
    b = list(a)
    b[0] -= target
    if not all(math.isfinite(v) for v in b):
        return math.nan, UNREACHABLE
    if len(b) == 2 and b[1] != 0.0:  # affine: the closed form, the common case
        w = -b[0] / b[1]
        if lo <= w <= hi:
            return w, REACHED
        return (lo, SATURATED) if w < lo else (hi, SATURATED)
    inside = [w for w in real_roots(b) if lo <= w <= hi]
    if inside:
        return min(inside, key=lambda w: abs(w - previous)), REACHED
    deriv = [p * b[p] for p in range(1, len(b))]
    cands = [lo, hi] + [w for w in real_roots(deriv) if lo < w < hi] if len(deriv) > 1 else [lo, hi]
    if all(v == 0.0 for v in b[1:]):  # the command has no effect at this step: hold it
        return min(max(previous, lo), hi), UNREACHABLE
    best = min(cands, key=lambda w: (abs(_value(b, w)), abs(w - previous)))
    return best, (SATURATED if best in (lo, hi) else UNREACHABLE)
