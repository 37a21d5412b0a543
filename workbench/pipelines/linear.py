"""The linear baselines of every comparison (docs/design.md, "Linear baselines"): ``arx`` and ``oe``.

- ``arx``: the degree-1 polynomial NARX of the same NARX inputs as the other pipelines (y(k-i), every input x(k-j),
  sign(v) included where the data have it as an input, and a constant), parameters by least squares; the orders
  (ylag na, xlag nb) chosen on a grid by free-run error on a selection record (:mod:`workbench.narx.orders`), then
  refitted on the whole identification record.
- ``oe``: the linear output-error model, the ARX of the chosen orders refined by simulation-error minimisation (the
  ``refinement`` part in mode ``simulation``, with its safeguard; :mod:`workbench.narx.refine`).

The selection record: a pipeline is fitted on the identification record alone, so the last ``holdout`` share of it
(20 % by default) is held out: the orders are fitted on the part before it and judged by their free run on it. The
fitted model's record says so (``steps.orders.selection_on``, in the summary and ``summary.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from workbench.core.validation import integer, nonnegative
from workbench.data import Dataset
from workbench.narx.orders import OrderSearch, fit_linear, linear_terms, order_grid, search_orders
from workbench.narx.pool import OUTPUT
from workbench.pipelines.parts import Refinement
from workbench.pipelines.polynomial import (
    PolynomialFitted,
    PolynomialPipeline,
    multi_valued_channels,
    narx_inputs,
    narx_signals,
)


def input_lag_range(xlag: Any) -> tuple[int, int]:
    """(smallest, largest) input lag of ``xlag``: an int b (lags 1..b) or ``{"min": a, "max": b}``; else ValueError
    naming ``xlag`` (one range for every input: the grid searches one input order)."""
    if isinstance(xlag, Mapping):
        unknown = set(xlag) - {"min", "max"}
        if unknown or "max" not in xlag:
            raise ValueError(f"xlag: a lag range is {{'min': a, 'max': b}} ('min' optional, default 1), got {xlag!r}")
        lo = integer(xlag.get("min", 1), "xlag.min", 0)
        hi = integer(xlag["max"], "xlag.max", max(lo, 1))
        return lo, hi
    if isinstance(xlag, (list, tuple)):
        raise ValueError(f"xlag: one largest lag (an int) or {{'min': a, 'max': b}} for every input, got {xlag!r}")
    return 1, integer(xlag, "xlag", 1)


def holdout_split(
    signals: Mapping[str, np.ndarray], share: float, max_lag: int
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], str]:
    """(estimation signals, selection signals, description): the last ``share`` of every signal (N,) held out;
    ValueError naming ``holdout`` when either part is too short for the orders of lag ``max_lag``."""
    n = len(next(iter(signals.values())))
    n_sel = int(round(share * n))
    need = 4 * max_lag + 2
    if n_sel < need or n - n_sel < need:
        raise ValueError(
            f"holdout: {share:g} of {n} identification samples leaves {n - n_sel} for estimation and {n_sel} for the "
            f"order choice; both need at least {need} (4 × the largest lag {max_lag} + 2); change holdout or the lags"
        )
    est = {k: np.asarray(v)[: n - n_sel] for k, v in signals.items()}
    sel = {k: np.asarray(v)[n - n_sel :] for k, v in signals.items()}
    where = (
        f"the last {share:.0%} of the identification record (samples {n - n_sel}..{n - 1}, held out; the orders "
        f"fitted on samples 0..{n - n_sel - 1}, the chosen one refitted on all {n})"
    )
    return est, sel, where


class ARXPipeline(PolynomialPipeline):
    """Linear ARX by least squares, orders chosen by free-run error on the held-out end of the identification record.

    Parameters
    ----------
    name : str
        The run's name (the catalog key in a comparison).
    ylag : int
        Largest output lag searched (orders na = 1..ylag).
    xlag : int or dict
        Largest input lag searched, one for every input (orders nb = 1..xlag), or ``{"min": a, "max": b}``
        (lags a..nb for nb = a..b; ``min: 0``: direct feedthrough x(k)).
    constant : bool
        Whether the model has a constant term.
    holdout : float
        Share of the identification record held out to choose the orders by free run (in [0, 1)); the chosen order
        is refitted on the whole record.
    tol : float
        The smallest model whose held-out free-run RRSE is within ``tol`` (relative, >= 0) of the best is chosen.
    refinement : Refinement
        Simulation-error refinement of the chosen model (``none`` for ARX; the ``oe`` pipeline refines).
    """

    PARTS = {"refinement": Refinement}

    def __init__(
        self,
        name: str = "arx",
        ylag: int = 4,
        xlag: Any = 4,
        constant: bool = True,
        holdout: float = 0.2,
        tol: float = 0.01,
        refinement: Refinement = Refinement(),
    ) -> None:
        self.name = name
        self.ylag = ylag
        self.xlag = xlag
        self.constant = constant
        self.holdout = holdout
        self.tol = tol
        self.refinement = refinement

    def check_params(self) -> None:
        """ValueError naming the parameter for a bad value; runs first in ``fit`` and when a config is composed."""
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        integer(self.ylag, "ylag", 1)
        input_lag_range(self.xlag)
        if not isinstance(self.constant, bool):
            raise ValueError(f"constant must be true or false, got {self.constant!r}")
        share = nonnegative(self.holdout, "holdout")
        if not 0.0 < share < 1.0:
            raise ValueError(f"holdout must be in (0, 1), got {self.holdout!r}")
        nonnegative(self.tol, "tol")
        if not isinstance(self.refinement, Refinement):
            raise ValueError(f"refinement must be a {Refinement.__module__}.Refinement, got {self.refinement!r}")

    def _search(self, signals: Mapping[str, np.ndarray], inputs: list[str]) -> OrderSearch:
        """The order search on the held-out end of ``signals`` (module docstring)."""
        lo, hi = input_lag_range(self.xlag)
        grid = order_grid(self.ylag, lo, hi)
        est, sel, where = holdout_split(signals, float(self.holdout), max(self.ylag, hi))
        return search_orders(
            est, sel, OUTPUT, inputs, grid, xlag_min=lo, constant=self.constant, tol=float(self.tol), selection_on=where
        )

    def _fit_linear(self, train: Dataset) -> PolynomialFitted:
        """Orders chosen on the held-out part, the chosen ARX refitted on all of ``train``, then ``refinement``."""
        self._checked()
        signals, inputs = narx_signals(train), narx_inputs(train)
        search = self._search(signals, inputs)
        na, nb = search.chosen_orders
        lo, hi = input_lag_range(self.xlag)
        terms = linear_terms(OUTPUT, inputs, na, nb, lo, self.constant)
        model = fit_linear(terms, signals, OUTPUT, inputs, max(self.ylag, hi))
        return self._finish(model, train, multi_valued_channels(train), orders=search)

    def fit_dataset(self, train: Dataset) -> PolynomialFitted:
        """The least-squares ARX of the orders chosen by held-out free-run error, on the identification record ``train``."""
        return self._fit_linear(train)


class OEPipeline(ARXPipeline):
    """Linear output-error model: the ARX of :class:`ARXPipeline` (same orders) refined by simulation error.

    Parameters are those of :class:`ARXPipeline`; ``refinement`` must have mode ``simulation`` (mode ``none`` is
    the ``arx`` pipeline).
    """

    def __init__(
        self,
        name: str = "oe",
        ylag: int = 4,
        xlag: Any = 4,
        constant: bool = True,
        holdout: float = 0.2,
        tol: float = 0.01,
        refinement: Refinement = Refinement(mode="simulation"),
    ) -> None:
        self.name = name
        self.ylag = ylag
        self.xlag = xlag
        self.constant = constant
        self.holdout = holdout
        self.tol = tol
        self.refinement = refinement

    def check_params(self) -> None:
        """As :meth:`ARXPipeline.check_params`, and ``refinement.mode`` must be ``simulation``."""
        super().check_params()
        if self.refinement.mode != "simulation":
            raise ValueError(
                f"refinement.mode must be 'simulation' for the output-error pipeline (got {self.refinement.mode!r}; "
                "mode 'none' is the arx pipeline)"
            )

    def fit_dataset(self, train: Dataset) -> PolynomialFitted:
        """The ARX of the chosen orders refined by free-run (simulation) error on the identification record ``train``;
        a refinement the safeguard refuses keeps the ARX (recorded in ``steps.refinement``)."""
        return self._fit_linear(train)
