"""``python experiments/figures.py TARGET... [--out DIR] [--format pdf,png]``: figures for papers.

- one run (an index ref, a run directory, a run id; as ``runs show`` takes it): its saved models are
  evaluated again on the data rebuilt from its recorded config (``workbench.runs.replay``; refused
  when the data fingerprint differs from the run's) and drawn (``workbench.figures.write_run_figures``)
  into ``RUN/figures/``;
- a sweep directory (``multirun/DATE/TIME``): its metric plots into ``SWEEP/figures/``;
- several runs: the metric plots of their comparison (``runs compare``) into ``--out`` (default
  ``figures/``).

matplotlib is the optional extra ``.[figures]``; without it: one line and exit 2 (so ``workbench.figures``, which
imports it, is imported only inside the functions that draw).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

from workbench.app.config import analysis_settings, data_builder, recorded_data_config
from workbench.app.outputs import load_run
from workbench.app.runs import find_run
from workbench.app.sweep_outputs import sweep_table
from workbench.runs.comparison import comparison_table, record_rows
from workbench.runs.index import index_location, open_index
from workbench.runs.records import SUMMARY
from workbench.runs.replay import check_same_data, replay

MISSING = "figures need matplotlib, the optional extra 'figures': pip install -e '.[figures]'"


def _is_sweep(p: Path) -> bool:
    return p.is_dir() and not (p / SUMMARY).exists() and ((p / "multirun.yaml").exists() or (p / "0").is_dir())


def run_figures(directory: Path, out: Path | None, formats: tuple[str, ...]) -> list[Path]:
    """The figures of the run in ``directory`` (ValueError naming what is missing or changed)."""
    from workbench.figures import write_run_figures

    run = load_run(directory)
    config = recorded_data_config(run.summary.get("config") or {})  # a run recorded before the data's parts too
    bundle = data_builder(config).build(int(config.get("seed", 0)))
    check_same_data(bundle, run.summary, str(directory / SUMMARY))
    targets = {n: (e or {}).get("target", "") for n, e in (run.summary.get("pipelines") or {}).items()}
    runs = replay(bundle, run.models, analysis_settings(config), targets)
    return write_run_figures(bundle, runs, out or directory / "figures", formats)


def _resolve(targets: list[str], index: str | None) -> list[Path]:
    """Run directories for ``targets`` (directories as they are, anything else through the run index)."""
    if all((Path(t) / SUMMARY).is_file() or _is_sweep(Path(t)) for t in targets):
        return [Path(t) for t in targets]
    path = index_location(index)
    if path is None:
        raise ValueError(f"{targets}: not run directories, and the run index is off")
    with open_index(path) as idx:
        rows = idx.rows()
        return [Path(t) if (Path(t) / SUMMARY).is_file() else Path(find_run(idx, rows, t)["path"]) for t in targets]


def main(argv: list[str] | None = None) -> int:
    """The command line (module docstring); prints the files written and returns the exit code: 0, or 2
    with one line on stderr (matplotlib missing, a bad format, a target not found, data changed)."""
    ap = argparse.ArgumentParser(prog="figures", description="PDF/PNG figures of a run, a sweep or runs compared")
    ap.add_argument(
        "targets",
        nargs="+",
        metavar="TARGET",
        help="a run (ref, directory, run id), a sweep directory, or several runs",
    )
    ap.add_argument(
        "--out", help="output directory (default: RUN/figures, SWEEP/figures, or figures/ for several runs)"
    )
    ap.add_argument("--format", default="pdf,png", help="comma-separated formats (default pdf,png)")
    ap.add_argument("--index", help="the run index (default: $WORKBENCH_RUN_INDEX or outputs/runs.sqlite)")
    args = ap.parse_args(argv)
    formats = tuple(f.strip() for f in args.format.split(",") if f.strip())
    out = Path(args.out) if args.out else None
    if importlib.util.find_spec("matplotlib") is None:
        print(f"error: {MISSING}", file=sys.stderr)
        return 2
    try:
        from workbench.figures.style import check_formats

        check_formats(args.format, formats)
        dirs = _resolve(args.targets, args.index)
        if len(dirs) == 1 and _is_sweep(dirs[0]):
            from workbench.figures import write_sweep_figures

            files = write_sweep_figures(sweep_table(dirs[0]), out or dirs[0] / "figures", formats=formats)
        elif len(dirs) == 1:
            files = run_figures(dirs[0], out, formats)
        else:
            from workbench.figures import write_sweep_figures

            files = write_sweep_figures(comparison_table(record_rows(dirs)), out or Path("figures"), formats=formats)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for f in files:
        print(f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
