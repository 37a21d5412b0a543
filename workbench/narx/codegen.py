"""The generated scalar step of a polynomial output recursion, shared by the free run
(``narx.model``) and the sensitivity kernel (``narx.sensitivity``).

y(k) = Σ_m c_m(k) · Π_lag y(k-lag)^p over monomial groups m of the lagged output; one step is emitted as
plain Python over floats (about 0.2 µs per sample), with the output history kept in locals y1..y_ny and the
polynomial nested by shared factors (:func:`horner`: a third fewer multiplications on the oscillator's models).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from workbench.narx.output_functions import entry_code, prelude_lines


def step_lines(
    groups: Sequence[tuple[tuple[tuple[int, int], ...], object]],
    coefficient: Callable[[int], str],
    index: str,
    store: str,
    ny: int,
) -> list[str]:
    """The body of one recursion step (8-space indent): ``v`` = the polynomial, a divergence check that
    returns ``index`` when |v| > bound or v is not finite, ``store = v``, and the history shift.

    ``groups[m][0]``: the output key of monomial m, its (lag, power) factors of y and (lag, power, kind)
    factors of sign(Δy) / |Δy| (:mod:`workbench.narx.output_functions`, which also writes the lines that
    compute those from y1, y2, …); ``coefficient(m)``: its coefficient's expression (a literal, ``c3``,
    ``c3[k]``); ``index``: the loop variable; ``store``: where v goes.
    """
    factored = [(_factor_names(key), coefficient(m)) for m, (key, _) in enumerate(groups)]
    nested = max((len(names) for names, _ in factored), default=0) <= MAX_NESTING
    lines = prelude_lines(key for key, _ in groups) + [
        "        v = " + ((horner(factored) if nested else _flat(factored)) if factored else "0.0"),
        "        if not (-bound <= v <= bound):",
        f"            return {index}",
        f"        {store} = v",
    ]
    if ny > 1:
        lines.append(
            "        "
            + ", ".join(f"y{lag}" for lag in range(ny, 0, -1))
            + " = "
            + ", ".join(f"y{lag}" for lag in range(ny - 1, 0, -1))
            + ", v"
        )
    else:
        lines.append("        y1 = v")
    return lines


#: a power up to this is written as repeated factors (y1*y1, not y1**2: a third of the cost); above, as **p
MAX_REPEATED_POWER = 4
#: monomials with more factors than this are summed flat, not nested (Python's parser allows 200 nested
#: parentheses; a pathological y(k-1)^201 would not compile)
MAX_NESTING = 64


def _factor_names(key: Sequence[tuple]) -> list[str]:
    """A monomial's factors as local names: a power p ≤ MAX_REPEATED_POWER as p factors, above as one ``**p``."""
    names: list[str] = []
    for e in key:
        base = entry_code((e[0], 1, *e[2:]))
        names += [base] * e[1] if e[1] <= MAX_REPEATED_POWER else [f"{base}**{int(e[1])}"]
    return names


def _flat(monomials: Sequence[tuple[list[str], str]]) -> str:
    """Σ coefficient·Π factors with no nesting (the fallback for monomials too long to nest)."""
    return " + ".join("*".join([f"({c})", *names]) for names, c in monomials)


def horner(monomials: Sequence[tuple[list[str], str]]) -> str:
    """Σ coefficient·Π factors as a nested (Horner-like) expression: monomials sharing their first factor share
    its multiplication, e.g. c0 + y1*(c1 + y2*c2 + y1*c3) for c0 + c1 y1 + c2 y1 y2 + c3 y1²; each monomial is
    given by its factors' local names (y1² -> ["y1", "y1"]) and its coefficient's expression."""
    const = [c for names, c in monomials if not names]
    groups: dict[str, list[tuple[list[str], str]]] = {}
    for names, c in monomials:
        if names:
            groups.setdefault(names[0], []).append((names[1:], c))
    parts = list(const)
    for name, rest in groups.items():
        inner = horner(rest)
        parts.append(f"{name}*{inner}" if len(rest) == 1 and not rest[0][0] else f"{name}*({inner})")
    return " + ".join(parts)
