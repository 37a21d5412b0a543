"""The generated scalar step of a polynomial output recursion, shared by the free run
(``narx.model``) and the sensitivity kernel (``narx.sensitivity``).

y(k) = Σ_m c_m(k) · Π_lag y(k-lag)^p over monomial groups m of the lagged output; one step is emitted as
plain Python over floats (about 0.2 µs per sample), with the output history kept in locals y1..y_ny.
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
    parts = []
    for m, (key, _) in enumerate(groups):
        mono = "*".join(entry_code(e) for e in key)
        parts.append(coefficient(m) + (f"*{mono}" if mono else ""))
    lines = prelude_lines(key for key, _ in groups) + [
        "        v = " + (" + ".join(parts) if parts else "0.0"),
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
