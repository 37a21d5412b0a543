"""Hydra callbacks of the workbench (the only Hydra-specific glue besides schema.py).

``SweepCallback``: before a multirun, moves results of an earlier sweep in the
same directory aside (``superseded/<time>/``) so old and new jobs never mix;
after it, aggregates the jobs into ``sweep.csv``, ``sweep.md`` and ``sweep.rrd``
(see :mod:`workbench.app.sweep_outputs`).

Hydra skips ``on_multirun_end`` when the sweep ends early (a job composition
error, a launcher error, a joblib worker killed, Ctrl-C): the sweep started is
remembered in this process, and :func:`finish_unfinished_sweep` (called by
``workbench.app.main`` on its way out, whatever happened) aggregates it then.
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


#: the sweep this process started and has not aggregated: {"dir", "recording"}
_PENDING: dict[str, Any] = {}
#: the directory of the last sweep this process started (its exit code is read from the jobs' summaries)
LAST_SWEEP: list[str] = []


def _aggregate(root: str, recording: bool) -> None:
    try:
        files = write_sweep_outputs(root, recording=recording)
        print(Path(files["sweep.md"]).read_text())  # the aggregate, after the jobs' one-line results
        log.info("sweep aggregated: %s", ", ".join(str(p) for p in files.values()))
    except Exception as exc:
        log.error("sweep aggregation failed (%s); re-run: python experiments/aggregate.py %s", exc, root)


def finish_unfinished_sweep() -> Path | None:
    """Aggregate the sweep this process started when Hydra never called ``on_multirun_end``."""
    pending = dict(_PENDING)
    _PENDING.clear()
    if not pending or not Path(pending["dir"]).is_dir():
        return None
    log.warning("the sweep in %s ended early; aggregating the jobs it ran", pending["dir"])
    _aggregate(pending["dir"], pending["recording"])
    return Path(pending["dir"])


class SweepCallback(Callback):
    def __init__(self, aggregate: bool = True, recording: bool = True) -> None:
        self.aggregate = aggregate
        self.recording = recording

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        moved = supersede(Path(config.hydra.sweep.dir))
        if moved is not None:
            log.warning("an earlier sweep's results in %s were moved to %s", config.hydra.sweep.dir, moved)
        LAST_SWEEP[:] = [str(config.hydra.sweep.dir)]
        if self.aggregate:
            _PENDING.update(dir=str(config.hydra.sweep.dir), recording=self._recording(config))

    def _recording(self, config: DictConfig) -> bool:
        return bool(self.recording and config.tracking.enabled)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        _PENDING.clear()
        if self.aggregate:
            _aggregate(str(config.hydra.sweep.dir), self._recording(config))
