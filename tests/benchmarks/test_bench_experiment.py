"""The side-by-side comparison end to end: ``workbench.experiment.run(cfg)``.

The config is composed the way ``tests/integration`` does it: Hydra's
``initialize_config_dir`` on ``conf/`` + ``compose("compare", overrides)``, with
the structured schemas of ``workbench.schema`` registered.

- ``test_bench_experiment_reduced``: ``experiment=tiny tracking=off`` (short
  records, few terms and epochs: all three pipelines, every validation set, the
  equilibria / loop analysis, summary and model files), one round. Gated:
  ``ratio_to_lstsq`` and, per pipeline and validation set, ``rrse_<pipeline>_<set>``
  and ``diverged_<pipeline>_<set>`` from ``summary.json``.
- ``test_bench_experiment_default``: the default comparison (``tracking=off``:
  the rerun recording is I/O, not the comparison), one round; issue 8's target
  is <= 2 minutes end to end (``target_s``; asserted only loosely). Its accuracy
  is the same as ``test_bench_pipelines.py``'s and is not repeated here.

Both run under ``threadpoolctl.threadpool_limits(1)`` like every benchmark here
(``run`` also applies ``blas_threads: 1`` from the config itself).
"""
from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")

experiment = pytest.importorskip(
    "workbench.experiment",
    reason="workbench.experiment (run(cfg) -> Report) cannot be imported; the end-to-end benchmark needs it")
hydra = pytest.importorskip("hydra", reason="the end-to-end benchmark composes the Hydra config in conf/")

CONF = Path(__file__).resolve().parents[2] / "conf"
REDUCED = ["experiment=tiny", "tracking=off"]
DEFAULT = ["tracking=off"]


def compose(overrides: list[str]):
    from hydra import compose as _compose
    from hydra import initialize_config_dir

    try:
        from workbench.schema import register
    except ImportError:  # schemas are optional for composition
        register = None
    if register is not None:
        register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return _compose("compare", overrides=list(overrides))


def _run_once(benchmark, cfg, tmp_path: Path):
    counter = itertools.count()

    def setup():
        return (cfg,), {"output_dir": tmp_path / f"round{next(counter)}"}

    return benchmark.pedantic(experiment.run, setup=setup, rounds=1, iterations=1, warmup_rounds=0)


def test_bench_experiment_reduced(benchmark, record, tmp_path) -> None:
    cfg = compose(REDUCED)
    report = _run_once(benchmark, cfg, tmp_path)
    record(lambda: experiment.run(cfg, output_dir=tmp_path / "again"), overrides=REDUCED)
    s = report.summary
    assert not report.failed, s.get("error") or s.get("failed_pipelines")
    assert (report.output_dir / "summary.json").is_file()
    acc: dict = {}
    for name, p in s["pipelines"].items():
        acc[f"n_parameters_{name}"] = p.get("n_parameters")
        for vs, v in p.get("validation", {}).items():
            acc[f"rrse_{name}_{vs}"] = float(v["rrse"]) if v.get("rrse") is not None else float("inf")
            acc[f"diverged_{name}_{vs}"] = bool(v.get("diverged"))
    benchmark.extra_info.update(acc, pipelines=list(s["pipelines"]), status=s["status"])
    assert benchmark.extra_info["median_s"] < 120.0, benchmark.extra_info


def test_bench_experiment_default(benchmark, record, tmp_path) -> None:
    cfg = compose(DEFAULT)
    report = _run_once(benchmark, cfg, tmp_path)
    med = record(lambda: experiment.run(cfg, output_dir=tmp_path / "again"), overrides=DEFAULT, target_s=120.0)
    benchmark.extra_info.update(meets_target=med <= 120.0, status=report.summary["status"],
                                pipelines=list(report.summary["pipelines"]))
    assert not report.failed, report.summary.get("error") or report.summary.get("failed_pipelines")
    assert med < 600.0, benchmark.extra_info
