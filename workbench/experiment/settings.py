"""Typed settings of a comparison run (the Hydra schemas are these dataclasses; docs/design.md, "Config")."""

from __future__ import annotations

from dataclasses import dataclass

from workbench.core.validation import boolean, integer, positive_number


def _positive_int(name: str, value: object, minimum: int) -> None:
    """ValueError naming ``analysis.<name>`` unless ``value`` is an int >= ``minimum``."""
    integer(value, f"analysis.{name}", minimum)


@dataclass
class AnalysisSettings:
    """Post-fit analysis: bounding structures, loops, operating range, local memory, divergence.

    ``loop_set``: validation set whose loop is analysed against the bounding structure;
    ``grid_points``/``path_points``: equilibria over a grid of the velocity input / along the loop record;
    ``phi_input``/``velocity_input``: the multi-valued input φ and the input the grid runs over;
    ``local_memory_window``: samples after a reversal of x counted as "near" (local memory);
    ``equilibria``: run the equilibrium analysis at all;
    ``divergence_factor``: |y| > factor × max |identification output| counts as a diverged free run;
    ``residual_max_lag``: lags −L..L of the residual correlation tests (docs/design.md, "Model validation").

    Validated on construction (``ValueError`` naming ``analysis.<key>``): a grid of fewer than 2 points
    would silently drop the analysis.
    """

    loop_set: str = "sine_1hz"
    grid_points: int = 41
    path_points: int = 150
    phi_input: str = "sign(v)"
    velocity_input: str = "v"
    local_memory_window: int = 25
    equilibria: bool = True
    divergence_factor: float = 100.0
    residual_max_lag: int = 20

    def __post_init__(self) -> None:
        _positive_int("grid_points", self.grid_points, 2)
        _positive_int("path_points", self.path_points, 2)
        _positive_int("local_memory_window", self.local_memory_window, 1)
        _positive_int("residual_max_lag", self.residual_max_lag, 1)
        for key in ("loop_set", "phi_input", "velocity_input"):
            v = getattr(self, key)
            if not isinstance(v, str) or not v.strip():
                raise ValueError(f"analysis.{key} must be a non-empty name, got {v!r}")
        boolean(self.equilibria, "analysis.equilibria")
        positive_number(self.divergence_factor, "analysis.divergence_factor")
