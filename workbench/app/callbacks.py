"""Hydra callbacks of the workbench (the only Hydra-specific glue besides schema.py).

``SweepCallback``: before a multirun, moves results of an earlier sweep in the
same directory aside (``superseded/<time>/``) so old and new jobs never mix;
after it, aggregates the jobs into ``sweep.csv``, ``sweep.md`` and ``sweep.rrd``
(see :mod:`workbench.app.sweep_outputs`).
"""
from __future__ import annotations

import logging
import shutil
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from workbench.app.sweep_outputs import write_sweep_outputs

log = logging.getLogger("workbench.sweep")

_OUTPUTS = ("sweep.csv", "sweep.md", "sweep_runs.csv", "sweep.rrd")


def supersede(root: Path) -> Path | None:
    """Move numbered job directories and sweep outputs of ``root`` into ``root/superseded/<time>``."""
    if not root.is_dir():
        return None
    old = [p for p in root.iterdir() if (p.is_dir() and p.name.isdigit()) or p.name in _OUTPUTS]
    if not old:
        return None
    dest = root / "superseded" / time.strftime("%Y%m%d-%H%M%S")
    dest.mkdir(parents=True, exist_ok=True)
    for p in old:
        shutil.move(str(p), dest / p.name)
    return dest


class SweepCallback(Callback):
    def __init__(self, aggregate: bool = True, recording: bool = True) -> None:
        self.aggregate = aggregate
        self.recording = recording

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        moved = supersede(Path(config.hydra.sweep.dir))
        if moved is not None:
            log.warning("an earlier sweep's results in %s were moved to %s", config.hydra.sweep.dir, moved)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        if not self.aggregate:
            return
        try:
            files = write_sweep_outputs(config.hydra.sweep.dir, recording=self.recording and bool(config.tracking.enabled))
            log.info("sweep aggregated: %s", ", ".join(str(p) for p in files.values()))
        except Exception as exc:  # noqa: BLE001 - aggregation can be re-run with experiments/aggregate.py
            log.error("sweep aggregation failed (%s); re-run: python experiments/aggregate.py %s",
                      exc, config.hydra.sweep.dir)
