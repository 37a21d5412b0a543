"""The side-by-side comparison end to end: ``workbench.runs.run(cfg)``.

The config is composed the way ``tests/integration`` does it: Hydra's
``initialize_config_dir`` on ``conf/`` + ``compose("compare", overrides)``, with
the structured schemas of ``workbench.app.schema`` registered.

- ``test_bench_experiment_reduced``: ``experiment=tiny tracking=off`` (short
  records, few terms and epochs: all three pipelines, every validation set, the
  equilibria / loop analysis, summary and model files), 5 rounds (the minimum of five holds on a busy machine, where three gave 13.4 against 9.4). Gated:
  ``ratio_to_mixed`` and, per pipeline and validation set, ``rrse_<pipeline>_<set>``
  and ``diverged_<pipeline>_<set>`` from ``summary.json``.
- ``test_bench_experiment_default``: the default comparison (``tracking=off``:
  the rerun recording is I/O, not the comparison), 2 rounds; issue 8's target
  is <= 2 minutes end to end (``target_s``). Its accuracy is the same as
  ``test_bench_pipelines.py``'s and is not repeated here.

The experiment mixes NumPy/BLAS (polynomial pipelines) and torch (RBF), so its
reference (timed in the same rounds) is mixed too: one ``numpy.linalg.lstsq``
of the 1497 x 455 known-structure candidate matrix plus hand-written torch
one-step epochs (``torch_refs.py``); ratio = min / min.

Both run under ``threadpoolctl.threadpool_limits(1)`` like every benchmark here
(``run`` also applies ``blas_threads: 1`` from the config itself).
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np
from benchtools import Ref
from hydra import compose as _compose
from hydra import initialize_config_dir
from torch_refs import torch_one_step_epochs

os.environ.setdefault("RERUN_ANALYTICS", "0")

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.app.main import run as run_experiment
from workbench.app.schema import register

CONF = Path(__file__).resolve().parents[2] / "conf"
REDUCED = ["experiment=tiny", "tracking=off"]
DEFAULT = ["tracking=off", "pipeline_jobs=1"]  # every fit in this process: its CPU time is the run's work
REDUCED_ROUNDS, DEFAULT_ROUNDS = 5, 2


def compose(overrides: list[str]):
    register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return _compose("compare", overrides=list(overrides))


def mixed_ref(P: np.ndarray, y: np.ndarray, torch_epochs: int) -> Ref:
    torch_part = torch_one_step_epochs(torch_epochs)

    def run() -> None:
        np.linalg.lstsq(P, y, rcond=None)
        torch_part.fn()

    return Ref(f"numpy.linalg.lstsq {P.shape[0]}x{P.shape[1]} + {torch_part.label}", run)


def _run(interleaved, cfg, tmp_path: Path, ref: Ref, rounds: int):
    counter = itertools.count()
    return interleaved.run(
        lambda: run_experiment(cfg, output_dir=tmp_path / f"round{next(counter)}"),
        {"mixed": ref},
        rounds=rounds,
        warmup_rounds=0,
    )


def test_bench_experiment_reduced(benchmark, interleaved, known_problem, tmp_path) -> None:
    cfg = compose(REDUCED)
    report = _run(interleaved, cfg, tmp_path, mixed_ref(known_problem["P"], known_problem["y"], 5), REDUCED_ROUNDS)
    interleaved.report({"ratio_to_mixed": "mixed"}, overrides=REDUCED)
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
    # the RBF's metrics are torch float32: held to the gate's float32 tolerance
    benchmark.extra_info["float32_metrics"] = sorted(k for k in acc if k.startswith("rrse_rbf_"))


def test_bench_experiment_default(benchmark, interleaved, known_problem, tmp_path) -> None:
    cfg = compose(DEFAULT)
    report = _run(interleaved, cfg, tmp_path, mixed_ref(known_problem["P"], known_problem["y"], 20), DEFAULT_ROUNDS)
    info = interleaved.report({"ratio_to_mixed": "mixed"}, overrides=DEFAULT, target_s=120.0)
    benchmark.extra_info.update(
        meets_target=info["cpu_min_s"] <= 120.0,
        status=report.summary["status"],
        pipelines=list(report.summary["pipelines"]),
    )
    assert not report.failed, report.summary.get("error") or report.summary.get("failed_pipelines")
