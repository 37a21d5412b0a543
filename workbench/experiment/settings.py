"""Typed settings of a comparison run (the Hydra schemas are these dataclasses; docs/design.md, "Config")."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass
class AnalysisSettings:
    """Post-fit analysis: bounding structures, loops, operating range, local memory, divergence.

    ``loop_set``: validation set whose loop is analysed against the bounding structure;
    ``grid_points``/``path_points``: equilibria over a grid of the velocity input / along the loop record;
    ``phi_input``/``velocity_input``: the multi-valued input φ and the input the grid runs over;
    ``local_memory_window``: samples after a reversal of x counted as "near" (local memory);
    ``equilibria``: run the equilibrium analysis at all;
    ``divergence_factor``: |y| > factor × max |identification output| counts as a diverged free run.
    """

    loop_set: str = "sine_1hz"
    grid_points: int = 41
    path_points: int = 150
    phi_input: str = "sign(v)"
    velocity_input: str = "v"
    local_memory_window: int = 25
    equilibria: bool = True
    divergence_factor: float = 100.0
