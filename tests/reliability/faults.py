"""Data builders that fail on purpose, for sweeps whose jobs raise or die (``data._target_=...``)."""

from __future__ import annotations

import os
from typing import Any

from workbench.data import MRDamperData


class DividingByZero(MRDamperData):
    """Takes the damper recipe's parameters; ``build`` raises ZeroDivisionError (not a ValueError: the
    kind of error a bug or an unguarded parameter set gives)."""

    def build(self, seed: Any) -> Any:
        return 1.0 / 0.0


class HardCrash(MRDamperData):
    """``build`` ends the process at once (``os._exit``), like a segfault or the OOM killer."""

    def build(self, seed: Any) -> Any:
        os._exit(70)
