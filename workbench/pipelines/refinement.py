"""The optional last step of every polynomial pipeline: simulation-error refinement of the parameters
(``refine: none | simulation``; docs/design.md, "Simulation-error methods"), with the check of whether
the refined model's stability domain (constant inputs where it has a stable equilibrium) moved."""
from __future__ import annotations

import numpy as np

from workbench.core.dataset import Dataset
from workbench.narx.equilibria import stability_domain
from workbench.narx.model import PolynomialNARX
from workbench.narx.refine import refine_simulation
from workbench.narx.steps import RefinementRecord

REFINE_MODES = ("none", "simulation")
#: constant-input points (rows of the identification record) at which the stability domain is compared
STABILITY_POINTS = 40


def check_refine(name: str, refine: str, max_nfev: int, ridge: float) -> None:
    """ValueError naming the pipeline and the key for a bad refinement setting."""
    if refine not in REFINE_MODES:
        raise ValueError(f"{name}: unknown refine {refine!r}; allowed: {list(REFINE_MODES)}")
    if isinstance(max_nfev, bool) or not isinstance(max_nfev, int) or max_nfev < 1:
        raise ValueError(f"{name}: refine_max_nfev must be a positive integer, got {max_nfev!r}")
    if not (isinstance(ridge, (int, float)) and np.isfinite(ridge) and ridge >= 0):
        raise ValueError(f"{name}: refine_ridge must be a finite number >= 0, got {ridge!r}")


def stability_points(train: Dataset, multi_valued: tuple[str, ...], n: int = STABILITY_POINTS) -> np.ndarray:
    """(G, n_inputs) constant inputs: ``n`` rows spread over the record, multi-valued inputs at each value."""
    U = train.input_matrix
    rows = U[np.unique(np.linspace(0, len(train) - 1, min(n, len(train))).round().astype(int))]
    for j, name in enumerate(train.input_names):
        if name in multi_valued:
            values = [v for v in np.unique(U[:, j]) if v != 0.0] or [0.0]
            rows = np.concatenate([np.where(np.arange(U.shape[1]) == j, v, rows) for v in values])
    return rows


def refine_model(model: PolynomialNARX, train: Dataset, multi_valued: tuple[str, ...], *, max_nfev: int,
                 ridge: float) -> tuple[PolynomialNARX, RefinementRecord]:
    """Refine ``model`` on the identification record ``train`` by simulation-error minimisation."""
    res = refine_simulation(model, train.input_matrix, train.output, max_nfev=max_nfev, ridge=ridge)
    pts = stability_points(train, multi_valued)
    record = RefinementRecord(res, pts, stability_domain(model, pts), stability_domain(res.model, pts))
    return res.model, record
