"""Polynomial NARX(MAX) identification: terms, candidate pools, FROLS/ERR,
information criteria, LS/ELS estimation, simulation, clusters and equilibria."""

from workbench.narx.candidates import candidate_terms, noise_candidate_terms
from workbench.narx.clusters import ClusterEvolution, cluster_coefficients, cluster_evolution, unit_delayed_terms
from workbench.narx.criteria import CRITERIA, choose_size
from workbench.narx.equilibria import Equilibrium, fixed_points, polynomial_equilibria, static_polynomial
from workbench.narx.estimation import ELSResult, extended_least_squares, fit_narx, least_squares
from workbench.narx.frols import SelectionResult, frols
from workbench.narx.model import PolynomialNARX, SimulationResult
from workbench.narx.regressors import DedupeReport, dedupe, regressor_matrix
from workbench.narx.terms import Cluster, Factor, Term, parse_terms

__all__ = [
    "CRITERIA",
    "Cluster",
    "ClusterEvolution",
    "DedupeReport",
    "ELSResult",
    "Equilibrium",
    "Factor",
    "PolynomialNARX",
    "SelectionResult",
    "SimulationResult",
    "Term",
    "candidate_terms",
    "choose_size",
    "cluster_coefficients",
    "cluster_evolution",
    "dedupe",
    "extended_least_squares",
    "fit_narx",
    "fixed_points",
    "frols",
    "least_squares",
    "noise_candidate_terms",
    "parse_terms",
    "polynomial_equilibria",
    "regressor_matrix",
    "static_polynomial",
    "unit_delayed_terms",
]
