"""Data-generating systems: the Spencer et al. (1997) Bouc–Wen MR damper."""

from workbench.systems.mr_damper import (
    PARAMETER_SETS,
    DamperResponse,
    MRDamperParams,
    resolve_params,
    simulate,
    z_max,
)

__all__ = ["PARAMETER_SETS", "DamperResponse", "MRDamperParams", "resolve_params", "simulate", "z_max"]
