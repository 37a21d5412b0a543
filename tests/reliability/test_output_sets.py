"""Output isolation, check before computing, atomic model sets read back as sets, leftovers
(issue 15, items 1, 3, 4 and 8)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import workbench.app.main as app_main
from workbench.app import outputs as app_outputs
from workbench.app.main import run
from workbench.app.outputs import OutputExistsError, OutputLocationError, leftovers, load_run
from workbench.core.io import with_checksum

from ..conftest import ROOT

FAST = ["experiment=tiny", "tracking=off", "pipelines=[cluster]"]
BOTH = ["experiment=tiny", "tracking=off", "pipelines=[cluster,rbf]"]


@pytest.fixture(scope="module")
def good_run(compose_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("good")
    run(compose_cfg(BOTH), output_dir=out)
    return out


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# -- 1. every run its own directory; non-empty refused; overwrite replaces the whole set ---------------


def test_two_runs_started_together_get_their_own_directories(tmp_path):
    """Two command-line runs started in the same second, default run directory."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, str(ROOT / "experiments" / "compare.py"), *FAST, "hydra.job.chdir=false"]
    procs = [
        subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    for p in procs:
        p.wait(300)
        assert p.returncode == 0, p.stderr.read()[-2000:]
    dirs = sorted(q.parent for q in (tmp_path / "outputs").rglob("summary.json"))
    assert len(dirs) == 2 and dirs[0] != dirs[1]
    for d in dirs:
        assert load_run(d).summary["status"] == "ok" and {q.name for q in (d / "models").iterdir()} == {"cluster.json"}


def test_unique_suffix_is_constant_within_a_process_and_used_by_default(compose_cfg):
    from omegaconf import OmegaConf

    from workbench.app import schema

    compose_cfg([])  # registers the resolver
    c = OmegaConf.create({"a": "${unique:}", "b": "x/${unique:}"})
    assert c.a == schema.UNIQUE and c.b == f"x/{schema.UNIQUE}" and len(schema.UNIQUE) >= 5
    text = (ROOT / "conf" / "compare.yaml").read_text()
    assert "${now:%H-%M-%S}-${unique:}" in text.split("run:")[1].split("sweep:")[0]


NON_EMPTY = {
    "an earlier run": lambda d: (d / "summary.json").write_text("{}"),
    "a models directory": lambda d: (d / "models").mkdir(),
    "a recording": lambda d: (d / "recording.rrd").write_bytes(b"x"),
    "a file of the user": lambda d: (d / "notes.txt").write_text("mine"),
    "a directory of the user": lambda d: (d / "data").mkdir(),
    "a summary.md": lambda d: (d / "summary.md").write_text("# old"),
}


@pytest.mark.parametrize("case", list(NON_EMPTY))
def test_non_empty_directory_is_refused_before_computing(compose_cfg, tmp_path, monkeypatch, case):
    NON_EMPTY[case](tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    monkeypatch.setattr(app_main, "run_experiment", lambda spec: pytest.fail("computed before refusing"))
    with pytest.raises(OutputExistsError, match="overwrite=true"):
        run(compose_cfg(FAST), output_dir=tmp_path)
    # nothing written but the claim's lock file (app.claims: the directory is claimed before it is checked)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != ".workbench.lock") == before


@pytest.mark.parametrize("hydra_file", [".hydra", "compare.log"])
def test_hydra_own_files_do_not_count_as_outputs(compose_cfg, tmp_path, hydra_file):
    (tmp_path / hydra_file).mkdir() if hydra_file == ".hydra" else (tmp_path / hydra_file).write_text("log")
    assert run(compose_cfg(FAST), output_dir=tmp_path).summary["status"] == "ok"


def test_overwrite_replaces_the_whole_set(compose_cfg, good_run, tmp_path):
    out = _copy(good_run, tmp_path / "run")
    (out / "recording.rrd").write_bytes(b"an earlier run's recording")
    rep = run(compose_cfg(FAST + ["seed=3", "overwrite=true"]), output_dir=out)
    assert sorted(p.name for p in (out / "models").iterdir()) == ["cluster.json"]  # no stale rbf.json
    assert not (out / "recording.rrd").exists()  # this run wrote none: the old one is not left beside it
    got = load_run(out)
    assert got.summary["seed"] == 3 and got.summary["run_id"] == rep.run_id and list(got.models) == ["cluster"]
    assert not [p for p in out.iterdir() if p.name.startswith(".wb-")]


def test_failed_rerun_does_not_replace_a_good_set(compose_cfg, good_run, tmp_path):
    out = _copy(good_run, tmp_path / "run")
    before = {p.name: p.read_bytes() for p in [out / "summary.json", out / "summary.md", *(out / "models").iterdir()]}
    rep = run(compose_cfg(FAST + ["overwrite=true", "catalog.cluster.selection.criterion=nonsense"]), output_dir=out)
    after = {p.name: p.read_bytes() for p in [out / "summary.json", out / "summary.md", *(out / "models").iterdir()]}
    assert after == before and load_run(out).summary["status"] == "ok"
    assert rep.output_dir.parent == out / "failed" and rep.summary["status"] == "failed"
    failed = json.loads((rep.output_dir / "summary.json").read_text())
    assert "nonsense" in failed["pipelines"]["cluster"]["error"] and "were kept" in failed["written_to_failed"]


def test_failed_run_into_a_failed_set_replaces_it(compose_cfg, tmp_path):
    run(compose_cfg(FAST + ["catalog.cluster.selection.criterion=nonsense"]), output_dir=tmp_path)
    rep = run(compose_cfg(FAST + ["overwrite=true", "catalog.cluster.selection.criterion=other"]), output_dir=tmp_path)
    assert rep.output_dir == tmp_path and "other" in load_run(tmp_path).summary["pipelines"]["cluster"]["error"]


# -- 4. model files record their run; load_run checks the set -------------------------------------


def _doc(path: Path) -> dict:
    return json.loads(path.read_text())


def _set_run(path: Path, key: str, value) -> None:
    d = _doc(path)
    d["run"][key] = value
    path.write_text(json.dumps(with_checksum(d)))  # a consistent document of another run


SET_DEFECTS = {
    "polynomial model of another run": (
        lambda d: _set_run(d / "models/cluster.json", "run_id", "0" * 16 + "-s9"),
        "cluster.json: run_id",
    ),
    "RBF model of another run": (lambda d: _set_run(d / "models/rbf.json", "run_id", "x"), "rbf.json: run_id"),
    "model fitted on other data": (
        lambda d: _set_run(d / "models/cluster.json", "data_fingerprint", "f" * 64),
        "data_fingerprint",
    ),
    "model renamed to another pipeline": (
        lambda d: os.replace(d / "models/cluster.json", d / "models/rbf.json"),
        "rbf.json: (run_id|pipeline)",
    ),
    "stale model of a pipeline not in the run": (
        lambda d: shutil.copy(d / "models/cluster.json", d / "models/classical.json"),
        "stale model",
    ),
    "missing model": (lambda d: (d / "models/rbf.json").unlink(), r"no model file for fitted pipeline\(s\) \['rbf'\]"),
    "model without a run record": (
        lambda d: (d / "models/cluster.json").write_text(
            json.dumps({k: v for k, v in _doc(d / "models/cluster.json").items() if k != "run"})
        ),
        "records no run id",
    ),
    "a stray file in models/": (lambda d: (d / "models/rbf.pt").write_bytes(b"x"), "unexpected file"),
    "truncated model": (
        lambda d: (d / "models/cluster.json").write_text((d / "models/cluster.json").read_text()[:200]),
        "cluster.json: unreadable JSON",
    ),
    "truncated summary": (
        lambda d: (d / "summary.json").write_text((d / "summary.json").read_text()[:300]),
        "summary.json: unreadable JSON",
    ),
    "not a summary": (lambda d: (d / "summary.json").write_text("[1, 2]"), "not a workbench (run )?summary"),
    "model with other channels": (lambda d: _set_channels(d / "models/cluster.json"), "differ from the run's data"),
}


def _set_channels(path: Path) -> None:
    d = _doc(path)
    d["channels"] = ["E", "sign(v)", "v"]
    d["scaling"]["inputs"] = {c: d["scaling"]["inputs"][c] for c in d["channels"]}  # a consistent model file
    if "signals" in d:  # the regressor names follow the channels (x1.. the inputs in order, y the output)
        d["signals"] = {**{f"x{i + 1}": c for i, c in enumerate(d["channels"])}, "y": d["signals"]["y"]}
    path.write_text(json.dumps(with_checksum(d)))


def test_a_good_run_reads_back_as_a_set(good_run):
    got = load_run(good_run)
    assert sorted(got.models) == ["cluster", "rbf"]
    for name, m in got.models.items():
        meta = _doc(good_run / "models" / f"{name}.json")["run"]
        assert meta == {
            "run_id": got.summary["run_id"],
            "pipeline": name,
            "data_fingerprint": got.summary["data"]["fingerprint"],
        }
        assert list(m.input_names) == got.summary["data"]["inputs"]


@pytest.mark.parametrize("case", list(SET_DEFECTS))
def test_load_run_refuses_a_mixed_or_incomplete_set(good_run, tmp_path, case):
    out = _copy(good_run, tmp_path / "run")
    damage, msg = SET_DEFECTS[case]
    damage(out)
    with pytest.raises(ValueError, match=msg):
        load_run(out)


# -- 3. blocked output locations are found before the first fit; a late failure is rescued ----------


def _block_parent(d: Path) -> Path:
    (d / "file").write_text("x")
    return d / "file" / "run"


def _file_at(d: Path) -> Path:
    (d / "f").write_text("x")
    return d / "f"


def _models_file(d: Path) -> Path:
    (d / "models").write_text("x")
    return d


def _recording_dir(d: Path) -> Path:
    (d / "recording.rrd").mkdir()
    return d


def _sub_file(d: Path) -> Path:
    (d / "sub").write_text("x")
    return d


BLOCKED = {
    "output directory below a file": (_block_parent, [], "is a file, not a directory"),
    "output directory is a file": (_file_at, [], "output directory: .*f"),
    "models is a file": (_models_file, ["overwrite=true"], "models is a file"),
    "recording path is a directory": (_recording_dir, ["tracking=rerun", "overwrite=true"], "is a directory"),
    "recording in a subdirectory (a file)": (
        _sub_file,
        ["tracking=rerun", "tracking.recording=sub/rec.rrd", "overwrite=true"],
        "tracking.recording='sub/rec.rrd' must be a plain file name",
    ),
}


@pytest.mark.parametrize("case", list(BLOCKED))
def test_blocked_output_location_is_found_before_the_first_fit(compose_cfg, tmp_path, monkeypatch, case):
    where, extra, msg = BLOCKED[case]
    out = where(tmp_path)
    monkeypatch.setattr(app_main, "run_experiment", lambda spec: pytest.fail("computed before the check"))
    with pytest.raises(OutputLocationError, match=msg):
        run(compose_cfg(FAST + extra), output_dir=out)


@pytest.mark.slow
def test_cli_blocked_output_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "file").write_text("x")
    p = subprocess.run(
        [
            sys.executable,
            "experiments/compare.py",
            *FAST,
            f"output_dir={tmp_path / 'file' / 'run'}",
            f"hydra.run.dir={tmp_path / 'hydra'}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert [ln for ln in p.stderr.splitlines() if ln.startswith("error:")] == [
        f"error: output directory: {tmp_path / 'file' / 'run'}: {tmp_path / 'file'} is a file, not a directory"
    ]


@pytest.mark.parametrize("fail_on", ["summary.json", "models"])
def test_a_write_that_fails_anyway_lands_in_a_rescue_directory(compose_cfg, tmp_path, monkeypatch, fail_on):
    """The disk fills up after the checks: the results are written under the system temp dir instead."""
    out = tmp_path / "run"
    real = os.replace

    def replace(src, dst, *a, **k):
        if str(dst).startswith(str(out)) and (Path(dst).name == fail_on or Path(dst).parent.name == fail_on):
            raise OSError(28, "No space left on device")
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)
    rep = run(compose_cfg(FAST), output_dir=out)
    rescue = rep.output_dir
    assert rescue != out and Path(rescue).name.startswith("workbench-rescue-")
    assert str(out) in rep.summary["output_error"] and str(rescue) in rep.summary["output_error"]
    got = load_run(rescue)
    assert list(got.models) == ["cluster"] and got.summary["output_error"] == rep.summary["output_error"]
    assert rep.failed and not (out / "summary.json").exists() and not leftovers(out)
    shutil.rmtree(rescue)


# -- 6. interrupts keep what finished --------------------------------------------------------------


def test_interrupt_during_a_fit_keeps_the_finished_pipelines(compose_cfg, tmp_path, monkeypatch):
    from workbench.pipelines.rbf import RBFPipeline

    monkeypatch.setattr(RBFPipeline, "fit", lambda self, ds: (_ for _ in ()).throw(KeyboardInterrupt()))
    cfg = compose_cfg(["experiment=tiny", "tracking=off", "pipelines=[cluster,rbf,classical]"])
    with pytest.raises(KeyboardInterrupt, match="during pipeline 'rbf'"):
        run(cfg, output_dir=tmp_path)
    got = load_run(tmp_path)
    s = got.summary
    assert s["status"] == "interrupted" and s["interrupted"] == "during pipeline 'rbf'"
    assert [s["pipelines"][n]["status"] for n in ("cluster", "rbf", "classical")] == ["ok", "interrupted", "not run"]
    assert list(got.models) == ["cluster"] and "Run interrupted" in (tmp_path / "summary.md").read_text()


def test_interrupt_during_the_recording_keeps_the_fits(compose_cfg, tmp_path, monkeypatch):
    def interrupted(*a, **k):
        assert json.loads((tmp_path / "summary.json").read_text())["outputs_complete"] is False  # already on disk
        raise KeyboardInterrupt

    monkeypatch.setattr(app_outputs, "write_recording", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(compose_cfg(["experiment=tiny", "tracking=rerun", "pipelines=[cluster]"]), output_dir=tmp_path)
    got = load_run(tmp_path)
    assert got.summary["status"] == "interrupted" and "during the recording" in got.summary["interrupted"]
    assert got.summary["pipelines"]["cluster"]["status"] == "ok" and list(got.models) == ["cluster"]


def test_complete_run_marks_its_outputs_complete(compose_cfg, tmp_path):
    run(compose_cfg(["experiment=tiny", "tracking=rerun", "pipelines=[cluster]"]), output_dir=tmp_path)
    s = load_run(tmp_path).summary
    assert s["outputs_complete"] is True and s["recording_seconds"] > 0 and (tmp_path / "recording.rrd").exists()


# -- 8. leftovers of a killed run ----------------------------------------------------------------------

LEFTOVERS = {
    "summary temporary": ".summary.json.a1b2c3d4",
    "summary.md temporary": ".summary.md.zz_09xy1",
    "recording temporary": ".recording.rrd.q8w7e6r5.tmp",
    "model temporary": "models/.cluster.json.k3j4h5g6",
    "RBF writer directory of earlier versions": "tmpab12cd34/rbf.json",
    "RBF weights of earlier versions": "tmpzz99yy88/rbf.pt",
    "staging set": ".wb-staging.x1y2z3/models/cluster.json",
    "old set": ".wb-old.0011aabb/summary.json",
}
NOT_OURS = [
    ".summary.json.backup",
    "tmp_notes/readme.txt",
    ".my-hidden-file",
    "models/.gitkeep",
    "tmpab12cd34x/rbf.json",
]


def _touch(root: Path, rel: str) -> Path:
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("left over")
    return p


@pytest.mark.parametrize("case", list(LEFTOVERS))
def test_next_run_removes_the_leftovers_of_a_killed_one(compose_cfg, good_run, tmp_path, case):
    out = _copy(good_run, tmp_path / "run")
    left = _touch(out, LEFTOVERS[case])
    assert leftovers(out)
    run(compose_cfg(FAST + ["overwrite=true"]), output_dir=out)
    assert not left.exists() and not leftovers(out)


def test_leftovers_alone_do_not_make_a_directory_used(compose_cfg, tmp_path):
    for rel in LEFTOVERS.values():
        _touch(tmp_path, rel)
    assert run(compose_cfg(FAST), output_dir=tmp_path).summary["status"] == "ok"  # no overwrite needed
    assert not leftovers(tmp_path)


@pytest.mark.parametrize("rel", NOT_OURS)
def test_files_that_only_look_like_leftovers_are_kept(tmp_path, rel):
    p = _touch(tmp_path, rel)
    assert p not in leftovers(tmp_path) and p.parent not in leftovers(tmp_path)
