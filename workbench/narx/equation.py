"""The equation of a polynomial NARX model in physical units (docs/design.md, "Model files").

A model identified on scaled signals (``x_s = x / s_x``, ``y_s = y / s_y``) reads, back in physical units,

    y(k) = Σ_i θ_i · s_y / Π_f s_f^{p_f} · Π_f x_f(k - l_f)^{p_f}

so each coefficient is θ_i·s_y/Π s_f^{p_f}, with the unit [y]/Π [x_f]^{p_f} (a term of the output's own
lags is dimensionless). :func:`physical_terms` converts, :func:`format_equation` prints plain text or LaTeX,
one term per line when the equation is long, the terms ordered by a weight (largest first: the fitted
models use the RMS of each term's contribution over the identification record).
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from workbench.core.validation import integer
from workbench.narx.terms import Factor, Term

#: an equation longer than this (characters) is printed one term per line
LINE_WIDTH = 100


@dataclass(frozen=True)
class EquationTerm:
    """One term as printed: ``coefficient`` [``unit``] · Π name(k - lag)^power, and its ordering ``weight``."""

    factors: tuple[tuple[str, int, int], ...]
    coefficient: float
    unit: str = ""
    weight: float = 0.0
    #: the printed value is ``coefficient`` × 10^``exponent`` (nonzero only beyond the float range)
    exponent: int = 0


def coefficient_unit(output_unit: str, factor_units: Sequence[tuple[str, int]]) -> str:
    """The unit of a coefficient: ``output_unit`` / Π unit^power over ``factor_units`` ((unit, power) pairs),
    equal units cancelled, dimensionless ones (``""``, ``"1"``, ``"-"``) dropped; ``""`` when dimensionless.

    >>> coefficient_unit("N", [("V", 1), ("cm/s", 1)])
    'N/(V·(cm/s))'
    """
    exps: dict[str, int] = {}
    for unit, power in [(output_unit, -1), *factor_units]:
        if unit in ("", "1", "-"):
            continue
        exps[unit] = exps.get(unit, 0) - power
    pos = [(u, e) for u, e in exps.items() if e > 0]
    neg = [(u, -e) for u, e in exps.items() if e < 0]
    num = [_unit_power(u, e, len(pos) > 1) for u, e in pos]
    den = [_unit_power(u, e, len(neg) > 1) for u, e in neg]
    if not den:
        return "·".join(num)
    d = den[0] if len(den) == 1 and not _compound(den[0]) else f"({'·'.join(den)})"
    return f"{'·'.join(num) or '1'}/{d}"


def _compound(unit: str) -> bool:
    return bool(re.search(r"[/·* ]", unit))


def _unit_power(unit: str, e: int, in_product: bool = False) -> str:
    u = f"({unit})" if _compound(unit) and (e != 1 or in_product) else unit
    return u if e == 1 else f"{u}^{e}"


def physical_terms(
    terms: Sequence[Term],
    theta: np.ndarray,
    names: Mapping[str, str],
    scales: Mapping[str, float],
    units: Mapping[str, str],
    output: str,
    weights: Sequence[float] | None = None,
    factor_name: Callable[[Factor, Mapping[str, str]], str] | None = None,
) -> list[EquationTerm]:
    """The process terms in physical units, sorted by ``weights`` (descending; default |θ|).

    ``names``/``scales``/``units`` map the model's signals (``y``, ``x1``, …) to channel names, scales
    (physical = scale × model value) and units; ``output`` is the model's output signal. ``factor_name``
    gives a factor's printed signal name (default ``names[f.signal]``), for factors that are not a plain
    lagged channel.
    """
    name_of = factor_name or (lambda f, n: n.get(f.signal, f.signal))
    out = []
    s_y = scales.get(output, 1.0)
    w = np.abs(np.asarray(theta, dtype=float)) if weights is None else np.asarray(weights, dtype=float)
    for t, th, wt in zip(terms, np.asarray(theta, dtype=float), w):
        c, e = _physical_coefficient(float(th), s_y, [(scales.get(f.signal, 1.0), f.power) for f in t.factors])
        unit = coefficient_unit(units.get(output, ""), [(units.get(f.signal, ""), f.power) for f in t.factors])
        factors = tuple((name_of(f, names), f.lag, f.power) for f in t.factors)
        out.append(EquationTerm(factors, c, unit, float(wt), e))
    return sorted(out, key=lambda e: -e.weight)


def _physical_coefficient(theta: float, s_y: float, factors: Sequence[tuple[float, int]]) -> tuple[float, int]:
    """θ·s_y/Π s_f^{p_f} as (mantissa, decimal exponent): the float itself with exponent 0 where it is a
    normal float, else computed from logarithms (a model fitted on inputs of 1e299 has a coefficient of
    1e-598 for u², which no float holds: it is printed as such, not as 0 nor an OverflowError)."""
    try:
        c = theta * s_y
        for s, p in factors:
            c /= s**p
    except OverflowError:
        c = math.inf
    if theta == 0.0 or (math.isfinite(c) and abs(c) >= sys.float_info.min):
        return c, 0
    log10 = math.log10(abs(theta)) + math.log10(s_y) - sum(p * math.log10(s) for s, p in factors)
    e = math.floor(log10)
    return math.copysign(10.0 ** (log10 - e), theta), e


def _factor_text(name: str, lag: int, power: int, latex: bool) -> str:
    k = "k" if lag == 0 else f"k-{lag}"
    if not latex:
        return f"{name}({k})" + (f"^{power}" if power > 1 else "")
    base = name if re.fullmatch(r"[A-Za-z]", name) else r"\mathrm{" + _latex_escape(name) + "}"
    return f"{base}_{{{k}}}" + (f"^{{{power}}}" if power > 1 else "")


def term_text(factors: Sequence[tuple[str, int, int]]) -> str:
    """A term's printed form from its (name, lag, power) factors: ``E(k-1)·sign(v)(k-1)`` (``1``: the constant)."""
    return "·".join(_factor_text(n, lag, p, False) for n, lag, p in factors) or "1"


def _latex_escape(text: str) -> str:
    return re.sub(r"([_%&#$])", r"\\\1", text)


def _term_text(e: EquationTerm, digits: int, latex: bool, first: bool) -> str:
    sign = "-" if e.coefficient < 0 else "+"
    coef = f"{abs(e.coefficient):.{digits}g}" + (f"e{e.exponent:+03d}" if e.exponent else "")
    if latex:
        coef = re.sub(
            r"e([+-])0*(\d+)", lambda m: rf"\times 10^{{{'-' if m.group(1) == '-' else ''}{m.group(2)}}}", coef
        )
        unit = r"\,\mathrm{[" + _latex_escape(e.unit).replace("·", r"\cdot ") + "]}" if e.unit else ""
        body = r"\,".join(_factor_text(n, lag, p, True) for n, lag, p in e.factors)
        text = coef + unit + (r"\," + body if body else "")
    else:
        unit = f" [{e.unit}]" if e.unit else ""
        body = term_text(e.factors) if e.factors else ""
        text = coef + unit + (" " + body if body else "")
    if first:
        return text if sign == "+" else f"-{text}" if latex else f"- {text}"
    return f"{sign} {text}"


def format_equation(
    output_name: str,
    terms: Sequence[EquationTerm],
    *,
    latex: bool = False,
    digits: int = 4,
    width: int = LINE_WIDTH,
) -> str:
    """``output(k) = c_1 [unit] term_1 + …`` in the order given; one term per line (aligned under the
    first) when the one-line form is longer than ``width``. LaTeX: ``aligned`` for the multi-line form.
    ``digits``: significant digits of each coefficient, an integer >= 1 (ValueError naming ``digits``)."""
    digits = integer(digits, "digits", 1)
    lhs = _factor_text(output_name, 0, 1, latex)
    parts = [_term_text(e, digits, latex, i == 0) for i, e in enumerate(terms)] or ["0"]
    line = f"{lhs} = {' '.join(parts)}"
    if len(line) <= width or len(parts) == 1:
        return line
    if latex:
        rows = [rf"{lhs} ={{}}& {parts[0]}"] + [f"&{p}" for p in parts[1:]]
        return r"\begin{aligned}" + r" \\ ".join(rows) + r"\end{aligned}"
    pad = " " * (len(lhs) + 3)
    first = parts[0] if parts[0].startswith("- ") else f"  {parts[0]}"
    return "\n".join([f"{lhs} = {first}"] + [f"{pad}{p}" for p in parts[1:]])
