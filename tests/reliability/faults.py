"""Data builders and pipelines that fail on purpose: sweeps whose jobs raise or die (``data._target_=...``),\nworker processes that die."""

from __future__ import annotations

import logging
import os
from typing import Any

from workbench.data import MRDamperData
from workbench.pipelines import ClassicalPipeline


class DividingByZero(MRDamperData):
    """Takes the damper recipe's parameters; ``build`` raises ZeroDivisionError (not a ValueError: the
    kind of error a bug or an unguarded parameter set gives)."""

    def build(self, seed: Any) -> Any:
        return 1.0 / 0.0


class HardCrash(MRDamperData):
    """``build`` ends the process at once (``os._exit``), like a segfault or the OOM killer."""

    def build(self, seed: Any) -> Any:
        os._exit(70)


class DyingPipeline(ClassicalPipeline):
    """A classical pipeline whose ``fit`` ends its process at once (``os._exit``): a worker killed mid-fit."""

    def fit(self, train: Any) -> Any:
        os._exit(71)


class TalkingPipeline(ClassicalPipeline):
    """A classical pipeline whose ``fit`` logs one INFO line naming its process first."""

    def fit(self, train: Any) -> Any:
        logging.getLogger("workbench.pipelines.talking").info("fitting in process %d", os.getpid())
        return super().fit(train)
