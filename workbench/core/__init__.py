"""Result types, validation and I/O helpers that every layer shares (the bottom layer; imports nothing of
the workbench). See docs/design.md, "Layers"."""

from workbench.core.dataset import Dataset
from workbench.core.io import atomic_write, check_document, json_safe, read_json
from workbench.core.params import constructor_params
from workbench.core.results import ModelDescription, SimulationResult, TrainingReport
from workbench.core.validation import (
    as_generator,
    check_finite,
    divergence_bound,
    first_nonfinite,
    integer,
    number,
    positive,
    simulation_bound,
)

__all__ = [
    "Dataset",
    "ModelDescription",
    "SimulationResult",
    "TrainingReport",
    "as_generator",
    "atomic_write",
    "check_document",
    "check_finite",
    "constructor_params",
    "divergence_bound",
    "first_nonfinite",
    "integer",
    "json_safe",
    "number",
    "positive",
    "read_json",
    "simulation_bound",
]
