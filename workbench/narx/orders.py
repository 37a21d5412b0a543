"""Orders of a linear ARX model chosen by free-run error on a selection record (docs/design.md, "Linear baselines").

For every order (na, nb) of a grid the model is the degree-1 polynomial NARX

    y(k) = c + Σ_{i=1..na} a_i y(k-i) + Σ_inputs Σ_{j=a..nb} b_{x,j} x(k-j)

(the constant c optional; ``a`` the smallest input lag, 0 for direct feedthrough), its parameters by least squares
(:func:`workbench.narx.estimation.fit_narx`) on the estimation record, judged by the RRSE of its compiled free run
(:meth:`workbench.narx.model.PolynomialNARX.simulate`) on the selection record. The smallest model whose RRSE is
within ``tol`` (relative) of the best is chosen; two exact fits (round-off RRSE below :data:`RRSE_FLOOR`) tie.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.core.metrics import rrse
from workbench.core.validation import divergence_bound
from workbench.narx.candidates import candidate_terms
from workbench.narx.estimation import fit_narx
from workbench.narx.model import PolynomialNARX
from workbench.narx.terms import Term

#: free-run RRSE below which two orders tie (the round-off of an exact fit)
RRSE_FLOOR = 1e-9
#: a free run beyond this multiple of max |y| of the estimation record counts as diverged (as the runs' default)
DIVERGENCE_FACTOR = 100.0


@dataclass(frozen=True)
class OrderSearch:
    """The record of an order search.

    ``orders`` (n,) of (na, nb); ``rrse`` (n,) free-run RRSE on the selection record (inf: diverged or
    rank-deficient, the reason in ``notes``); ``n_parameters`` (n,); ``chosen``: index of the chosen order;
    ``selection_on``: which record judged the orders, in words; ``tol``: the relative tolerance of the choice.
    """

    orders: tuple[tuple[int, int], ...]
    rrse: np.ndarray
    n_parameters: tuple[int, ...]
    chosen: int
    selection_on: str
    tol: float
    xlag_min: int
    notes: tuple[str, ...] = ()

    @property
    def chosen_orders(self) -> tuple[int, int]:
        """(na, nb) of the chosen model."""
        return self.orders[self.chosen]

    def summary(self) -> dict[str, Any]:
        """JSON-safe figures: the chosen orders, the selection record and every order's RRSE."""
        na, nb = self.chosen_orders
        return {
            "chosen": {"ylag": na, "xlag": {"min": self.xlag_min, "max": nb}},
            "selection_on": self.selection_on,
            "selection_rrse": float(self.rrse[self.chosen]),
            "tol": self.tol,
            "grid": [
                {"ylag": o[0], "xlag": o[1], "n_parameters": p, "rrse": float(r)}
                for o, p, r in zip(self.orders, self.n_parameters, self.rrse)
            ],
            "notes": list(self.notes),
        }


def order_grid(ylag: int, xlag_min: int, xlag_max: int) -> list[tuple[int, int]]:
    """Every (na, nb) with 1 <= na <= ``ylag`` and ``xlag_min`` <= nb <= ``xlag_max``, smallest first."""
    return [(na, nb) for na in range(1, ylag + 1) for nb in range(xlag_min, xlag_max + 1)]


def linear_terms(output: str, inputs: Sequence[str], na: int, nb: int, xlag_min: int, constant: bool) -> list[Term]:
    """The degree-1 terms of order (na, nb): y(k-1..k-na), every input at lags ``xlag_min``..nb (and ``1``)."""
    return candidate_terms(output, list(inputs), na, {"min": xlag_min, "max": nb}, 1, constant=constant)


def fit_linear(
    terms: Sequence[Term], signals: Mapping[str, np.ndarray], output: str, inputs: Sequence[str], start: int
) -> PolynomialNARX:
    """The least-squares model of ``terms`` on ``signals`` (name -> (N,)), residuals from sample ``start``."""
    return fit_narx(list(terms), signals, output, list(inputs), estimator="ls", start=start)[0]


def free_run_rrse(
    model: PolynomialNARX, signals: Mapping[str, np.ndarray], output: str, skip: int, bound: float
) -> float:
    """RRSE (dimensionless) of ``model``'s free run over ``signals`` from its measured first outputs, samples from
    ``skip``; inf when it leaves ``bound``."""
    U = np.column_stack([np.asarray(signals[x], dtype=float) for x in model.inputs])
    y = np.asarray(signals[output], dtype=float)
    run = model.simulate(U, y[: model.max_lag], bound=bound)
    return float("inf") if run.diverged else rrse(y, run.y, skip)


def choose(rrses: np.ndarray, n_parameters: Sequence[int], tol: float) -> int:
    """Index of the smallest model (fewest parameters, then lowest RRSE) within ``tol`` (relative) of the best finite
    RRSE; ValueError when none is finite."""
    finite = np.isfinite(rrses)
    if not finite.any():
        raise ValueError("no order gives a bounded free run on the selection record")
    limit = float(np.min(rrses[finite])) * (1.0 + tol) + RRSE_FLOOR
    ok = [i for i in range(len(rrses)) if finite[i] and rrses[i] <= limit]
    return min(ok, key=lambda i: (n_parameters[i], rrses[i], i))


def search_orders(
    estimation: Mapping[str, np.ndarray],
    selection: Mapping[str, np.ndarray],
    output: str,
    inputs: Sequence[str],
    grid: Sequence[tuple[int, int]],
    *,
    xlag_min: int,
    constant: bool,
    tol: float,
    selection_on: str,
) -> OrderSearch:
    """Fit every order of ``grid`` on the ``estimation`` signals (name -> (N_e,)), all from the grid's largest lag,
    and judge each by its free run on the ``selection`` signals (name -> (N_s,)) from that lag; see the module
    docstring. A rank-deficient order is recorded (inf) and skipped."""
    L = max(max(na, nb) for na, nb in grid)
    bound = divergence_bound(estimation[output], DIVERGENCE_FACTOR)
    errors, sizes, notes = [], [], []
    for na, nb in grid:
        terms = linear_terms(output, inputs, na, nb, xlag_min, constant)
        sizes.append(len(terms))
        try:
            model = fit_linear(terms, estimation, output, inputs, L)
        except ValueError as exc:
            errors.append(float("inf"))
            notes.append(f"ylag {na}, xlag {nb}: {exc}")
            continue
        errors.append(free_run_rrse(model, selection, output, L, bound))
    values = np.array(errors, dtype=float)
    return OrderSearch(
        tuple(grid), values, tuple(sizes), choose(values, sizes, tol), selection_on, float(tol), xlag_min, tuple(notes)
    )
