"""Data builders and pipelines that fail on purpose: sweeps whose jobs raise or die (``data._target_=...``),\nworker processes that die."""

from __future__ import annotations

import logging
import os
import sys
from typing import Any

from workbench.app.schema import register_target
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


# A config names only classes of the closed list (workbench.app.schema.TARGETS): these two are added from code,
# so that ``python -m tests.reliability.faults -m data._target_=tests.reliability.faults.DividingByZero`` builds
# them (a joblib worker imports this module through ``compare_task`` and registers them too).
register_target(DividingByZero)
register_target(HardCrash)


def compare_task(cfg: Any, status: Any) -> None:
    """The comparison's task (``workbench.app.main._compare``), by way of this module."""
    from workbench.app.main import _compare

    _compare(cfg, status)


def main() -> None:
    """``experiments/compare.py`` with this module's fault classes in the closed list."""
    from workbench.app import main as app
    from workbench.app.schema import register

    register()
    sys.exit(app._hydra_main("compare", compare_task))


if __name__ == "__main__":
    from tests.reliability import faults as _module  # registered under its importable name

    _module.main()
