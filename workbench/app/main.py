"""The application: a composed Hydra config in, outputs on disk (the ``experiments/*.py`` entry points).

- :func:`run`: the comparison (``conf/compare.yaml``): config -> objects -> ``workbench.experiment.run``
  -> ``summary.json``, ``summary.md``, ``models/``, ``recording.rrd`` in the run's output directory;
- :func:`compare_main`, :func:`bounding_structure_main`, :func:`aggregate_main`: the command lines.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from workbench.app import reproduction
from workbench.app.config import to_run_spec, tracking_options
from workbench.app.outputs import write_outputs
from workbench.app.schema import register
from workbench.app.sweep_outputs import write_sweep_outputs
from workbench.experiment import Report
from workbench.experiment import run as run_experiment

CONF = str(Path(__file__).resolve().parents[2] / "conf")


def hydra_output_dir() -> str | None:
    """Hydra's run directory when called under ``@hydra.main``, else None."""
    try:
        return HydraConfig.get().runtime.output_dir if HydraConfig.initialized() else None
    except ValueError:
        return None


def run(cfg: Any, output_dir: str | os.PathLike[str] | None = None) -> Report:
    """Run the comparison described by ``cfg`` (the composed ``conf/compare.yaml``) and write its outputs."""
    spec = to_run_spec(cfg)
    out = Path(output_dir or spec.config.get("output_dir") or hydra_output_dir() or "outputs/run")
    report = run_experiment(spec)
    return write_outputs(report, out, tracking_options(cfg))


_exit = {"code": 0}  # hydra.main discards the task's return value: keep the worst exit code here


def _compare(cfg: DictConfig) -> None:
    report = run(cfg)
    print(report.summary_markdown)
    print(f"outputs: {report.output_dir}")
    if report.error:  # a configuration mistake: one line, no traceback
        print(f"error: {report.error}", file=sys.stderr)
    _exit["code"] = max(_exit["code"], 2 if report.error else (1 if report.failed else 0))


def _bounding_structure(cfg: DictConfig) -> None:
    summary = reproduction.run(cfg, hydra_output_dir())
    print(summary["markdown"])
    print(f"outputs: {summary['output_dir']}")


def compare_main() -> None:
    """``python experiments/compare.py [overrides]``: the side-by-side comparison (exit 2: config error)."""
    register()
    hydra.main(config_path=CONF, config_name="compare", version_base="1.3")(_compare)()
    sys.exit(_exit["code"])


def bounding_structure_main() -> None:
    """``python experiments/bounding_structure.py``: the paper's examples and its model (19)."""
    register()
    hydra.main(config_path=CONF, config_name="bounding_structure", version_base="1.3")(_bounding_structure)()


def aggregate_main(argv: list[str] | None = None) -> int:
    """``python experiments/aggregate.py multirun/DATE/TIME [--no-recording]``."""
    ap = argparse.ArgumentParser(description="Aggregate a multirun directory into sweep.csv, sweep.md, sweep.rrd")
    ap.add_argument("root", help="a multirun directory (holding 0/, 1/, ...)")
    ap.add_argument("--no-recording", action="store_true", help="skip sweep.rrd")
    args = ap.parse_args(argv)
    try:
        files = write_sweep_outputs(args.root, recording=not args.no_recording)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(Path(files["sweep.md"]).read_text())
    for name, path in files.items():
        print(f"{name}: {path}")
    return 0
