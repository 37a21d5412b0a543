"""The bounding-structure analyses of one fitted model (docs/design.md, "Bounding structure"): its equilibria
over a grid of the loop input and along the loop set, and how the simulated and measured loops lie in them."""

from __future__ import annotations

import numpy as np

from workbench.analysis.hysteresis import (
    bounding_structure,
    branch_distance,
    containment,
    operating_range,
    output_bounding_structure,
)
from workbench.data import DataBundle, Dataset
from workbench.pipelines.base import Fitted
from workbench.runs.results import EquilibriumAnalysis, PipelineRun
from workbench.runs.settings import AnalysisSettings
from workbench.runs.summary import bounding_structure_reason, output_driven

__all__ = ["analyse_equilibria", "analyse_output_branches", "analyse_sets"]


def path_indices(n: int, k: int) -> np.ndarray:
    """About ``k`` sample indices (at least 2, at most ``n``) spread evenly over 0..n-1, sorted, unique."""
    return np.unique(np.linspace(0, n - 1, max(2, min(k, n))).round().astype(int))


def analyse_equilibria(fitted: Fitted, bundle: DataBundle, analysis: AnalysisSettings) -> EquilibriumAnalysis | None:
    """Bounding structure over the grid input (the first declared loop x channel that is a model input,
    else the first input besides φ; others at the loop set's means), and along the loop set; None where the
    data declare no multi-valued input φ (``bundle.multi_valued``) or the model lacks it."""
    names = tuple(fitted.input_names)
    phi = bundle.multi_valued
    if bounding_structure_reason(names, phi, output_driven(fitted)) is not None:
        return None
    if phi is None:
        return analyse_output_branches(fitted, bundle, analysis)
    set_name = analysis.loop_set
    ds = bundle.validation.get(set_name) or bundle.identification
    loop_inputs = [x for x, _ in bundle.loops if x in names and x != phi]
    grid_input = loop_inputs[0] if loop_inputs else next(n for n in names if n != phi)
    fixed = {n: float(np.mean(ds.inputs[n])) for n in names if n not in (phi, grid_input)}
    G = analysis.grid_points
    lo, hi = float(np.min(ds.inputs[grid_input])), float(np.max(ds.inputs[grid_input]))
    path = {grid_input: np.linspace(lo, hi, G), **fixed}
    grid = bounding_structure(fitted, path, phi)
    idx = path_indices(len(ds), analysis.path_points)
    along = bounding_structure(fitted, {n: ds.inputs[n][idx] for n in names if n != phi}, phi)
    return EquilibriumAnalysis(grid, grid_input, along, idx, ds.name, fixed)


def analyse_output_branches(fitted: Fitted, bundle: DataBundle, analysis: AnalysisSettings) -> EquilibriumAnalysis:
    """H of a model driven by sign(Δy)/|Δy| (docs/design.md, "Output-driven hysteresis"): loading and unloading
    equilibria (sign(Δy) = ±1, |Δy| = 0) over the first declared loop's x input (else the first input), the
    other inputs at the loop set's means, and along the loop set."""
    names = tuple(fitted.input_names)
    ds = bundle.validation.get(analysis.loop_set) or bundle.identification
    loop_inputs = [x for x, _ in bundle.loops if x in names]
    grid_input = loop_inputs[0] if loop_inputs else names[0]
    fixed = {n: float(np.mean(ds.inputs[n])) for n in names if n != grid_input}
    lo, hi = float(np.min(ds.inputs[grid_input])), float(np.max(ds.inputs[grid_input]))
    grid = output_bounding_structure(fitted, {grid_input: np.linspace(lo, hi, analysis.grid_points), **fixed})
    idx = path_indices(len(ds), analysis.path_points)
    along = output_bounding_structure(fitted, {n: ds.inputs[n][idx] for n in names})
    return EquilibriumAnalysis(grid, grid_input, along, idx, ds.name, fixed)


def _branch_selector(eq: EquilibriumAnalysis, ds: Dataset, y: np.ndarray) -> np.ndarray:
    """φ at the path points: the declared multi-valued input, or sign(Δy) of ``y`` (N,) for an output-driven H."""
    if eq.path.phi_input in ds.inputs:
        return np.asarray(ds.inputs[eq.path.phi_input])[eq.path_index]
    return np.sign(np.diff(np.asarray(y, dtype=float), prepend=np.nan))[eq.path_index]


def analyse_sets(run: PipelineRun, bundle: DataBundle, analysis: AnalysisSettings) -> None:
    """Operating range per set; containment of the loop in the bounding structure and its distance from
    the branch that φ selects, for the simulated and the measured output."""
    fitted = run.fitted
    for name, sr in run.sets.items():
        ds = bundle.validation[name]
        idx = path_indices(len(ds), analysis.path_points)
        sr.operating_range = float(np.mean(operating_range(fitted, ds.input_matrix[idx])))
    eq = run.equilibria
    if eq is not None and eq.path_set in run.sets:
        lo, hi = eq.path.envelope()
        sim = run.sets[eq.path_set].simulation.y[eq.path_index]
        sr = run.sets[eq.path_set]
        sr.containment = containment(sim, lo, hi, tol=1e-6)
        ds = bundle.validation[eq.path_set]
        phi = _branch_selector(eq, ds, run.sets[eq.path_set].simulation.y)
        sr.branch_distance = branch_distance(sim, eq.path, phi)
        sr.measured_branch_distance = branch_distance(
            ds.output[eq.path_index], eq.path, _branch_selector(eq, ds, ds.output)
        )
