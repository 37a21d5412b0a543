"""First-order (sensitivity) estimates of the simulation error of the models one step from the current
one: the pre-screen of the simulation-error search (docs/design.md, "Simulation-error methods").

Along the current model's free run ŷ (parameters θ over the ranked candidates, zero for the terms not in
the model), the free run of a nearby model with parameters θ + Δ is, to first order,
ŷ(θ + Δ) ≈ ŷ(θ) + S Δ, S = ∂ŷ/∂θ (N, M) the sensitivities of *every* candidate: the columns of the
model's own terms and those of the terms it lacks (the sensitivity of adding a term at θ_j = 0),
all from one banded solve (:meth:`~workbench.narx.sensitivity.SensitivityKernel.jacobian`). With
r = y - ŷ, the squared simulation error of the neighbour is then

    ‖r - S Δ‖² = r'r - 2 Δ'(S'r) + Δ'(S'S)Δ,

O(M²) per neighbour once S'S and S'r are formed (O(N·M²) per step). Adding a term and re-estimating
every parameter by one-step least squares, or removing one, are such neighbours; the search simulates
exactly only the few the estimate ranks best, and every neighbour too far away for a first-order
estimate (:data:`TRUST`) (:func:`workbench.narx.sem.sem_select`, ``screen``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from workbench.narx.sensitivity import SensitivityKernel
from workbench.narx.terms import Term

#: largest relative first-order step ‖SΔ‖² / ‖r‖² whose estimate is trusted; a model further away is
#: always simulated (the estimate can be off by an order of magnitude there: a model ranked last by it
#: was the best addition on the damper data)
TRUST = 1.0


class FirstOrderScreen:
    """Sensitivity-based estimates of the simulation error of models over ``ranked`` (M terms).

    ``U`` (N, n_inputs) and ``y`` (N,) the identification record, residuals from sample ``start``.
    Call :meth:`linearise` at the current model, then :meth:`predict` for its neighbours.
    """

    def __init__(
        self,
        ranked: Sequence[Term],
        output: str,
        inputs: Sequence[str],
        U: np.ndarray,
        y: np.ndarray,
        start: int,
    ) -> None:
        self.kernel = SensitivityKernel(ranked, output, inputs)
        self.X = self.kernel.input_parts(U)
        self.work = self.kernel.workspace(np.shape(y)[0])  # every expansion's Jacobian is written here
        self.y, self.start = np.asarray(y, dtype=float), int(start)
        self.M = len(ranked)
        self.theta = np.zeros(self.M)
        self.gram = np.zeros((self.M, self.M))
        self.rhs = np.zeros(self.M)
        self.rr = 0.0
        #: S'S, S'r and r'r of every expansion point met, by (idx, theta bytes): 60 terms take 29 KB a point
        self.points: dict[tuple[tuple[int, ...], bytes], tuple[np.ndarray, np.ndarray, np.ndarray, float]] = {}

    def linearise(self, idx: Sequence[int], theta: np.ndarray, y_free: np.ndarray) -> None:
        """Expand around the model of candidates ``idx`` with parameters ``theta`` and free run ``y_free`` (N,).

        A point met before (the same ``idx`` and ``theta``; ``y_free`` is their free run on the same record)
        takes its S'S and S'r from :attr:`points`: the search expands at the same model again after every
        pruning attempt that removes nothing, and pruning can return to an earlier model (84 distinct points
        of 187 expansions on the oscillator).
        """
        at = (tuple(int(i) for i in idx), np.asarray(theta, dtype=float).tobytes())
        point = self.points.get(at)
        if point is None:
            th = np.zeros(self.M)
            th[list(idx)] = theta
            S = self.kernel.jacobian(th, self.X, y_free, work=self.work)[self.start :]
            r = self.y[self.start :] - y_free[self.start :]
            point = self.points[at] = (th, S.T @ S, S.T @ r, float(r @ r))  # S.T @ S: one syrk
        self.theta, self.gram, self.rhs, self.rr = point

    def predict(self, models: Sequence[tuple[Sequence[int], np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """For the models ``(idx, theta)`` (C of them): the estimated sum of squared simulation errors (C,) and
        the size of the first-order step relative to the current error, ‖SΔ‖² / ‖r‖² (C,) — the estimate is
        only trusted for a small step (:data:`TRUST`)."""
        D = np.zeros((self.M, len(models)))
        for c, (idx, theta) in enumerate(models):
            D[list(idx), c] = theta
        D -= self.theta[:, None]
        step = np.einsum("ic,ic->c", D, self.gram @ D)
        return self.rr - 2.0 * (self.rhs @ D) + step, step / max(self.rr, np.finfo(float).tiny)
