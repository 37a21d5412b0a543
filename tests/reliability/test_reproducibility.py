"""Reproducibility: same config and seed -> bit-identical summary (timings excluded) and
models; the summary records versions, commit and the data fingerprint."""

from __future__ import annotations

import json
import subprocess
from importlib import metadata

import pytest
import torch
from hydra.utils import instantiate

import workbench
from workbench.app.main import run
from workbench.data import CSVData, CSVFile, DamperSets, MRDamperData, save_csv
from workbench.pipelines.rbf import RBFFitted
from workbench.runs import PACKAGES

from ..conftest import ROOT
from ._helpers import differences, strip_volatile

TINY = ["experiment=tiny", "tracking=off"]


@pytest.fixture(scope="module")
def twin_runs(compose_cfg, tmp_path_factory):
    cfg = compose_cfg(TINY)  # classical, cluster and rbf
    a, b = tmp_path_factory.mktemp("a"), tmp_path_factory.mktemp("b")
    return cfg, run(cfg, output_dir=a), run(cfg, output_dir=b)


def test_strip_volatile_removes_only_timings_and_the_commit():
    doc = {
        "fit_seconds": 1.0,
        "training": {"fit_time_s": 0.1},
        "x": {"simulate_seconds": 2, "y": [{"recording_seconds": 3, "z": 4}]},
        "environment": {"git_commit": "abc", "versions": {"numpy": "2"}},
    }
    assert strip_volatile(doc) == {"training": {}, "x": {"y": [{"z": 4}]}, "environment": {"versions": {"numpy": "2"}}}
    assert differences({"a": [1.0, 2.0]}, {"a": [1.0, 2.0000000000000004]}) == ["a[1]: 2.0 != 2.0000000000000004"]


def test_same_config_and_seed_give_an_identical_summary(twin_runs):
    _, ra, rb = twin_runs
    sa = json.loads((ra.output_dir / "summary.json").read_text())
    sb = json.loads((rb.output_dir / "summary.json").read_text())
    assert sa["status"] == "ok"
    assert differences(strip_volatile(sa), strip_volatile(sb)) == []
    timing = [k for k in json.dumps(sa).split('"') if k.endswith("_seconds")]
    assert "fit_seconds" in timing and "simulate_seconds" in timing  # what was excluded


def test_same_config_and_seed_give_identical_models(twin_runs):
    _, ra, rb = twin_runs
    files = sorted(p.name for p in (ra.output_dir / "models").iterdir())
    assert files == sorted(p.name for p in (rb.output_dir / "models").iterdir())
    assert files == [
        "arx.json",
        "classical.json",
        "cluster.json",
        "neural_ss.json",
        "oe.json",
        "rbf.json",
        "sem.json",
    ]  # one file per model, the networks' weights embedded
    for name in files:
        pa, pb = ra.output_dir / "models" / name, rb.output_dir / "models" / name
        da, db = json.loads(pa.read_text()), json.loads(pb.read_text())
        da.pop("checksum", None), db.pop("checksum", None)  # covers the training time too
        assert differences(strip_volatile(da), strip_volatile(db)) == []
        assert da["run"]["run_id"] == ra.run_id and da["run"]["data_fingerprint"] == ra.data.fingerprint
    sa = RBFFitted.load(ra.output_dir / "models" / "rbf.json").state_dict()
    sb = RBFFitted.load(rb.output_dir / "models" / "rbf.json").state_dict()
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    na, nb = (workbench.load_model(r.output_dir / "models" / "neural_ss.json") for r in (ra, rb))
    for m in ("net", "encoder"):  # the neural state-space model: the same weights to the bit
        wa, wb = getattr(na, m).state_dict(), getattr(nb, m).state_dict()
        assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


def test_summary_records_versions_commit_and_data_fingerprint(twin_runs):
    cfg, ra, _ = twin_runs
    s = ra.summary
    env = s["environment"]
    for p in PACKAGES:
        assert env["versions"][p] == metadata.version(p)
    assert env["versions"]["python"]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    if head.returncode == 0:  # other sessions may commit meanwhile: a 40-hex commit, maybe +dirty
        commit = env["git_commit"]
        assert commit is not None and len(commit.split("+")[0]) == 40
        assert (
            commit.split("+")[0] == head.stdout.strip()
            or subprocess.run(["git", "cat-file", "-e", commit.split("+")[0]], cwd=ROOT).returncode == 0
        )
    fp = instantiate(cfg.data, _convert_="all").build(int(cfg.seed)).fingerprint
    assert s["data"]["fingerprint"] == fp
    assert {p["data_fingerprint"] for p in s["pipelines"].values()} == {fp}


def test_different_seed_changes_data_and_run_id(compose_cfg, tmp_path):
    s0 = run(compose_cfg(TINY + ["pipelines=[cluster]"]), output_dir=tmp_path / "0").summary
    s1 = run(compose_cfg(TINY + ["pipelines=[cluster]", "seed=1"]), output_dir=tmp_path / "1").summary
    assert s0["data"]["fingerprint"] != s1["data"]["fingerprint"] and s0["run_id"] != s1["run_id"]


def test_bundle_fingerprint_depends_on_the_seed_only():
    kw = dict(
        n_samples=400,
        n_identification=250,
        sets=DamperSets(
            sine_3hz_duration=0.2, sine_1hz_duration=0.2, loading_unloading_period=0.5, loading_unloading_cycles=1.0
        ),
    )
    a, b, c = (MRDamperData(**kw).build(s) for s in (5, 5, 6))
    assert a.fingerprint == b.fingerprint and a == b
    assert a.fingerprint != c.fingerprint


def test_csv_bundle_fingerprint_same_seed_same_noise(tmp_path):
    b = MRDamperData(n_samples=400, n_identification=250, validation=["random"]).build(0)
    ds = b.unscaled("identification")
    path = save_csv(tmp_path / "rec.csv", {"t": ds.t, "x": ds.aux["x"], "E": ds.inputs["E"], "F": ds.output})
    T = CSVFile(time_column="t")
    mk = lambda: CSVData(str(path), file=T, inputs=["E", "v"], output="F", aux=["x"], output_noise=0.05)
    assert mk().build(1).fingerprint == mk().build(1).fingerprint
    assert mk().build(1).fingerprint != mk().build(2).fingerprint
