"""Pipelines fitted side by side (``pipeline_jobs``, ``workbench.runs.workers``): the serial run's
results, Ctrl-C and a dying worker handled, a pipeline that cannot be pickled fitted in this process, and
the setting checked."""

from __future__ import annotations

import json
import logging
import multiprocessing
import os

import pytest
import torch

from workbench.app.config import to_run_spec
from workbench.app.main import run
from workbench.pipelines import ClassicalPipeline
from workbench.pipelines.rbf import RBFFitted
from workbench.runs import PipelineSpec
from workbench.runs import run as run_experiment
from workbench.runs.settings import pipeline_jobs

from ._helpers import differences, strip_volatile
from .faults import DyingPipeline, TalkingPipeline

TINY = ["experiment=tiny", "tracking=off"]


@pytest.fixture(scope="module")
def serial_and_parallel(compose_cfg, tmp_path_factory):
    a, b = tmp_path_factory.mktemp("serial"), tmp_path_factory.mktemp("parallel")
    return run(compose_cfg([*TINY, "pipeline_jobs=1"]), output_dir=a), run(
        compose_cfg([*TINY, "pipeline_jobs=2"]), output_dir=b
    )


def _without_jobs(summary: dict) -> dict:
    doc = strip_volatile(summary)
    doc["config"].pop("pipeline_jobs")
    return doc


def test_a_parallel_run_gives_the_serial_runs_summary_and_models(serial_and_parallel):
    """Same numbers to the last bit (timings and the setting itself aside), same run id, same models."""
    ra, rb = serial_and_parallel
    sa = json.loads((ra.output_dir / "summary.json").read_text())
    sb = json.loads((rb.output_dir / "summary.json").read_text())
    assert sa["status"] == sb["status"] == "ok" and list(sb["pipelines"]) == list(sa["pipelines"])
    assert (sa["config"]["pipeline_jobs"], sb["config"]["pipeline_jobs"]) == (1, 2)
    assert ra.run_id == rb.run_id  # where and how fast a run goes is not part of its identity
    assert differences(_without_jobs(sa), _without_jobs(sb)) == []
    for name in sorted(p.name for p in (ra.output_dir / "models").iterdir()):
        da = json.loads((ra.output_dir / "models" / name).read_text())
        db = json.loads((rb.output_dir / "models" / name).read_text())
        da.pop("checksum", None), db.pop("checksum", None)  # covers the training time
        assert differences(strip_volatile(da), strip_volatile(db)) == [], name
    wa = RBFFitted.load(ra.output_dir / "models" / "rbf.json").state_dict()
    wb = RBFFitted.load(rb.output_dir / "models" / "rbf.json").state_dict()
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_the_workers_log_lines_reach_this_processs_log(compose_cfg, caplog):
    """A worker's records arrive through the relay under their own logger names, from the worker's pid."""
    spec = to_run_spec(compose_cfg([*TINY, "pipelines=[sem]"]))
    spec.pipelines = [*spec.pipelines, PipelineSpec("talking", "faults.TalkingPipeline", TalkingPipeline())]
    spec.pipeline_jobs = 2
    with caplog.at_level(logging.INFO, logger="workbench"):
        rep = run_experiment(spec)
    assert [r.status for r in rep.runs.values()] == ["ok", "ok"]
    msgs = [(r.name, r.getMessage()) for r in caplog.records]
    assert ("workbench.runs", "fitting sem") in msgs  # the longest, in this process
    assert ("workbench.runs", "fitting talking (in a worker process)") in msgs
    talk = [r for r in caplog.records if r.name == "workbench.pipelines.talking"]
    assert len(talk) == 1 and talk[0].process != os.getpid()
    assert talk[0].getMessage() == f"talking: fitting in process {talk[0].process}"  # named: lines interleave
    assert multiprocessing.active_children() == []


def test_ctrl_c_in_a_parallel_run_keeps_what_finished_and_ends_the_workers(compose_cfg, tmp_path, monkeypatch):
    """Ctrl-C during the pipeline fitted here (sem, the longest): it is recorded as interrupted, every
    other pipeline as finished, interrupted or not run; no worker process is left behind."""
    from workbench.pipelines.sem import SEMPipeline

    monkeypatch.setattr(SEMPipeline, "fit", lambda self, ds: (_ for _ in ()).throw(KeyboardInterrupt()))
    cfg = compose_cfg([*TINY, "pipeline_jobs=2", "pipelines=[cluster,sem,classical]"])
    with pytest.raises(KeyboardInterrupt, match="during pipeline"):
        run(cfg, output_dir=tmp_path)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "interrupted" and "'sem'" in s["interrupted"]
    assert s["pipelines"]["sem"]["status"] == "interrupted"
    assert {s["pipelines"][n]["status"] for n in ("cluster", "classical")} <= {"ok", "interrupted", "not run"}
    assert list(s["pipelines"]) == ["cluster", "sem", "classical"]  # the config's order
    assert multiprocessing.active_children() == []


def test_a_dying_worker_fails_its_pipelines_with_the_reason_and_keeps_the_others(compose_cfg):
    """A worker ended mid-fit (os._exit: a segfault, the OOM killer): the pipelines not finished in the
    pool fail with "worker process died"; the one fitted here is kept."""
    spec = to_run_spec(compose_cfg([*TINY, "pipelines=[sem,cluster]"]))
    spec.pipelines = [spec.pipelines[0], PipelineSpec("dying", "faults.DyingPipeline", DyingPipeline())]
    spec.pipeline_jobs = 2
    rep = run_experiment(spec)
    assert rep.runs["sem"].status == "ok"
    assert rep.runs["dying"].status == "failed" and "worker process died" in rep.runs["dying"].error
    assert list(rep.runs) == ["sem", "dying"]
    assert multiprocessing.active_children() == []


def test_a_pipeline_that_cannot_be_pickled_is_fitted_here_with_a_warning(compose_cfg, caplog):
    spec = to_run_spec(compose_cfg([*TINY, "pipelines=[sem,cluster]"]))
    odd = ClassicalPipeline(ylag=1, xlag=1, degree=2)
    odd.hook = lambda: None  # a user's object holding a lambda
    spec.pipelines = [*spec.pipelines, PipelineSpec("odd", "ClassicalPipeline", odd)]
    spec.pipeline_jobs = 2
    with caplog.at_level(logging.WARNING, logger="workbench.runs"):
        rep = run_experiment(spec)
    assert [r.status for r in rep.runs.values()] == ["ok", "ok", "ok"] and list(rep.runs) == ["sem", "cluster", "odd"]
    assert any("pipeline odd cannot be sent to a worker process" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize(
    "value, n, cores, multirun, expected",
    [
        ("auto", 4, 2, False, 2),
        ("auto", 3, 16, False, 3),
        ("auto", 4, 2, True, 1),
        (1, 4, 2, False, 1),
        (8, 3, 2, False, 3),
    ],
)
def test_pipeline_jobs_resolves_auto_to_the_cores_and_one_in_a_multirun(value, n, cores, multirun, expected):
    assert pipeline_jobs(value, n, cores, multirun) == expected


@pytest.mark.parametrize("bad", [0, -1, True, "two", 1.5])
def test_a_bad_pipeline_jobs_value_is_refused_naming_the_key(compose_cfg, bad):
    spec = to_run_spec(compose_cfg([*TINY, f"pipeline_jobs={bad}"]))
    assert spec.error is not None and "pipeline_jobs" in spec.error, spec.error


def test_a_worker_ends_without_the_interpreter_teardown_and_keeps_its_output(tmp_path):
    """A worker's exit skips the teardown (an ``atexit`` handler registered before the worker started does not
    run) but still flushes what it wrote, and exits with status 0."""
    import subprocess
    import sys

    script = (
        "import atexit, multiprocessing, sys\n"
        "atexit.register(lambda: print('teardown ran', flush=True))\n"
        "from workbench.runs.workers import _init_worker\n"
        "_init_worker(multiprocessing.get_context('spawn').Queue(), 20, 1)\n"
        "print('written, not flushed', end='')\n"
        "sys.exit(0)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "written, not flushed"
