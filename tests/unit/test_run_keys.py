"""What tells runs apart (issue 34, item 4): the keys a command line set, not the keys that follow them
(``catalog.rbf.seed: ${seed}``) or a config group (``data=csv_damper``); a sweep directory compared as its jobs."""

import json

import pytest
import yaml

from workbench.app.runs import main as runs_main
from workbench.runs.index import open_index
from workbench.runs.runquery import default_columns

SETS = ("random", "sine_1hz")


def _damper(noise):
    return {"_target_": "workbench.data.MRDamperData", "output_noise": noise, "cutoff_hz": 50.0}


CSV = {"_target_": "workbench.data.CSVData", "path": "damper.csv", "aux": ["x"], "inputs": ["E", "v"]}


def hydra_run(directory, overrides, config, unresolved, choices, rrse=0.1):
    """A run directory as Hydra and the workbench leave it: ``summary.json`` with the resolved ``config``,
    ``.hydra/config.yaml`` (``unresolved``: interpolations kept), ``overrides.yaml`` and ``hydra.yaml``."""
    (directory / ".hydra").mkdir(parents=True)
    (directory / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    (directory / ".hydra" / "config.yaml").write_text(yaml.safe_dump(unresolved))
    (directory / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump({"hydra": {"runtime": {"choices": choices}}}))
    validation = {s: {"rrse": rrse + i / 100, "diverged": False} for i, s in enumerate(SETS)}
    summary = {
        "schema": "workbench.summary/1",
        "run_id": f"run-{directory.name}",
        "status": "ok",
        "config": config,
        "data": {"fingerprint": "fp"},
        "pipelines": {"cluster": {"status": "ok", "n_parameters": 5, "validation": validation}},
    }
    (directory / "summary.json").write_text(json.dumps(summary))
    return directory


@pytest.fixture
def world(tmp_path):
    """The issue's sweep ``-m seed=0,1 data.output_noise=0,0.05`` (four jobs: ``catalog.rbf.seed`` follows
    ``seed``) and a single run on a CSV source, in one index."""
    sweep = tmp_path / "multirun" / "2026-12-02" / "09-00-00-cccc"
    sweep.mkdir(parents=True)
    (sweep / "multirun.yaml").write_text("hydra: {}\n")
    choices = {"data": "mr_damper", "experiment": "tiny"}
    for job, (seed, noise) in enumerate([(0, 0.0), (0, 0.05), (1, 0.0), (1, 0.05)]):
        config = {"seed": seed, "data": _damper(noise), "catalog": {"rbf": {"seed": seed, "units": 8}}}
        unresolved = {**config, "catalog": {"rbf": {"seed": "${seed}", "units": 8}}}
        overrides = ["experiment=tiny", f"seed={seed}", f"data.output_noise={noise}"]
        hydra_run(sweep / str(job), overrides, config, unresolved, choices, rrse=0.1 + noise + seed / 10)
    single = tmp_path / "outputs" / "2026-12-03" / "10-00-00-dddd"
    config = {"seed": 0, "data": CSV, "catalog": {"rbf": {"seed": 0, "units": 8}}}
    unresolved = {**config, "catalog": {"rbf": {"seed": "${seed}", "units": 8}}}
    hydra_run(single, ["experiment=tiny", "data=csv_damper"], config, unresolved, {**choices, "data": "csv_damper"})
    index = tmp_path / "runs.sqlite"
    with open_index(index) as idx:
        for d in [*(sweep / str(j) for j in range(4)), single]:
            idx.record(d)
    return {"sweep": sweep, "single": single, "index": index}


def _runs(world, capsys, *args):
    rc = runs_main(["--index", str(world["index"]), *args])
    out, err = capsys.readouterr()
    assert rc == 0, err
    return out


def test_a_key_that_follows_the_seed_is_not_a_swept_key(world, capsys):
    jobs = [str(world["sweep"] / str(j)) for j in range(4)]
    doc = json.loads(_runs(world, capsys, "compare", *jobs, "--format", "json"))
    assert doc["swept"] == ["data.output_noise", "seed"]
    # the sweep's own grouping: 2 noise levels x 1 pipeline x 2 sets, each the mean of its two seeds
    assert len(doc["rows"]) == 4 and {r["runs"] for r in doc["rows"]} == {2}
    row = next(r for r in doc["rows"] if r["data.output_noise"] == "0.05" and r["set"] == "random")
    assert row["rrse_mean"] == pytest.approx((0.15 + 0.25) / 2)


def test_a_sweep_directory_is_compared_as_its_jobs(world, capsys):
    doc = json.loads(_runs(world, capsys, "compare", str(world["sweep"]), "--format", "json"))
    assert doc["swept"] == ["data.output_noise", "seed"]
    assert sorted({r["job"] for r in doc["runs"]}) == ["0", "1", "2", "3"]
    md = _runs(world, capsys, "compare", str(world["sweep"]))
    assert md.startswith("# Comparison of 4 runs") and "catalog.rbf.seed" not in md


def test_a_sweep_without_finished_jobs_is_refused_by_name(world, tmp_path, capsys):
    empty = tmp_path / "multirun" / "2026-12-04" / "08-00-00-eeee"
    empty.mkdir(parents=True)
    (empty / "multirun.yaml").write_text("hydra: {}\n")
    assert runs_main(["--index", str(world["index"]), "compare", str(empty)]) == 2
    err = capsys.readouterr().err
    assert str(empty) in err and "no finished job" in err and len(err.strip().splitlines()) == 1


def test_list_shows_the_keys_the_command_lines_set(world, capsys):
    rows = json.loads(_runs(world, capsys, "list", "--format", "json"))
    columns = list(rows[0])
    assert columns[:5] == ["ref", "time", "status", "data", "commit"]
    # the data choice differs (its column is `data`): the keys it brought (data._target_, data.aux, ...) are
    # not columns, the swept ones are; catalog.rbf.seed follows seed
    assert columns[5:7] == ["data.output_noise", "seed"] and "cluster.random.rrse" in columns
    assert not any(c.startswith(("data._target_", "data.aux", "data.cutoff_hz", "catalog.")) for c in columns)
    sweep_only = json.loads(_runs(world, capsys, "list", "--format", "json", "--where", "sweep!=null"))
    assert list(sweep_only[0])[5:7] == ["data.output_noise", "seed"]


def test_without_a_hydra_record_the_differing_config_keys_less_the_interpolated_ones():
    from workbench.runs.runquery import varying_keys

    def row(seed, noise, derived):
        config = {"seed": seed, "data": _damper(noise), "catalog": {"rbf": {"seed": seed}}}
        return {"config": config, "choices": {}, "overrides": None, "derived": derived, "metrics": {}}

    rows = [row(0, 0.0, ["catalog.rbf.seed"]), row(1, 0.05, [])]
    assert varying_keys(rows) == ["data.output_noise", "seed"]
    assert default_columns(rows)[5:] == ["data.output_noise", "seed"]
    # one run from the command line (seed=1), one from the library (no record): the set key, not what follows it
    mixed = [rows[0], {**rows[1], "overrides": {"seed": "1"}}]
    assert varying_keys(mixed) == ["seed", "data.output_noise"]
    # a user who set the followed key on the command line made it an axis of its own
    rows = [{**r, "overrides": {"catalog.rbf.seed": str(r["config"]["seed"])}} for r in rows]
    assert varying_keys(rows) == ["catalog.rbf.seed"] + ["data.output_noise", "seed"]


def test_an_index_an_earlier_build_wrote_gains_the_hydra_column(world, capsys):
    import sqlite3

    con = sqlite3.connect(world["index"])
    con.execute("ALTER TABLE runs DROP COLUMN hydra")  # the table as schema 1 first had it
    con.close()
    with open_index(world["index"]) as idx:
        rows = idx.rows()  # the column is added back; these rows' values are read from their Hydra records
        assert {r["path"].rsplit("/", 1)[-1]: r["overrides"].get("seed") for r in rows if r["sweep"]} == {
            "0": "0",
            "1": "0",
            "2": "1",
            "3": "1",
        }
        assert all(r["derived"] == ["catalog.rbf.seed"] for r in rows)
    con = sqlite3.connect(world["index"])
    assert "hydra" in [c[1] for c in con.execute("PRAGMA table_info(runs)")]
    con.close()
