"""The generated scalar step of a polynomial output recursion, shared by the free run
(``narx.model``) and the sensitivity kernel (``narx.sensitivity``).

y(k) = Σ_m c_m(k) · Π_lag y(k-lag)^p over monomial groups m of the lagged output; one step is emitted as
plain Python over floats (about 0.2 µs per sample), with the output history kept in locals y1..y_ny and the
polynomial nested by shared factors (:func:`horner`: a third fewer multiplications on the oscillator's models).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence


def step_lines(
    groups: Sequence[tuple[tuple[tuple[int, int], ...], object]],
    coefficient: Callable[[int], str],
    index: str,
    store: str,
    ny: int,
) -> list[str]:
    """The body of one recursion step (8-space indent): ``v`` = the polynomial, a divergence check that
    returns ``index`` when |v| > bound or v is not finite, ``store = v``, and the history shift.

    ``groups[m][0]``: the (lag, power) factors of monomial m; ``coefficient(m)``: its coefficient's
    expression (a literal, ``c3``, ``c3[k]``); ``index``: the loop variable; ``store``: where v goes.
    """
    factored = [([lag for lag, p in key for _ in range(p)], coefficient(m)) for m, (key, _) in enumerate(groups)]
    lines = [
        "        v = " + (horner(factored) if factored else "0.0"),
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


def horner(monomials: Sequence[tuple[list[int], str]]) -> str:
    """Σ coefficient·Π y_lag as a nested (Horner-like) expression: monomials sharing their first factor share
    its multiplication, e.g. c0 + y1*(c1 + c2*y2 + y1*(c3)) for c0 + c1 y1 + c2 y1 y2 + c3 y1²; each monomial is
    given by its factors' lags in ascending order (y1² -> [1, 1]) and its coefficient's expression."""
    const = [c for lags, c in monomials if not lags]
    groups: dict[int, list[tuple[list[int], str]]] = {}
    for lags, c in monomials:
        if lags:
            groups.setdefault(lags[0], []).append((lags[1:], c))
    parts = list(const)
    for lag, rest in sorted(groups.items()):
        inner = horner(rest)
        parts.append(f"y{lag}*{inner}" if len(rest) == 1 and rest[0][0] == [] else f"y{lag}*({inner})")
    return " + ".join(parts)
