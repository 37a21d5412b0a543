"""Settings search as a Hydra sweep (``experiment=tune``, Optuna): a few trials on short damper records complete,
every trial is scored over three noise realizations on validation records only, the best trial's settings are
written as an experiment file that reproduces its score, and a search with no valid point is one clear error."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import yaml

from ..conftest import ROOT

pytest.importorskip("hydra_plugins.hydra_optuna_sweeper", reason="the tune extra (pip install -e '.[tune]')")

#: short damper records (conf/preset/tiny_mr_damper.yaml's sizes) and no run index
SHORT = [
    "data.n_samples=900", "data.n_identification=500", "data.sets.sine_3hz_duration=1.0",
    "data.sets.sine_1hz_duration=2.0", "data.sets.loading_unloading_period=2.0",
    "data.sets.loading_unloading_cycles=2.0", "run_index=off",
]  # fmt: skip


def _compare(*args: str, rc: int = 0) -> subprocess.CompletedProcess:
    p = subprocess.run(
        [sys.executable, "experiments/compare.py", *args, *SHORT],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
    )
    assert p.returncode == rc, p.stderr[-3000:]
    return p


@pytest.fixture(scope="module")
def search(tmp_path_factory):
    root = tmp_path_factory.mktemp("tune") / "search"
    _compare("-m", "experiment=tune", f"hydra.sweep.dir={root}", "hydra.sweeper.n_trials=3")
    return root


def test_every_trial_is_scored_over_three_realizations_of_the_validation_records(search):
    trials = [json.loads((search / str(j) / "trial.json").read_text()) for j in range(3)]
    for t in trials:
        assert [r["seed"] for r in t["realizations"]] == [0, 1, 2]
        for r in t["realizations"]:  # each realization a complete run of its own, scored from its summary
            s = json.loads((search / str(trials.index(t)) / f"realization-{r['seed']}" / "summary.json").read_text())
            assert s["seed"] == r["seed"] and list(s["pipelines"]) == ["classical"]
            if r["score"] is not None:
                rrse = {k: v["rrse"] for k, v in s["pipelines"]["classical"]["validation"].items()}
                assert r["rrse"] == rrse and r["score"] == pytest.approx(sum(rrse.values()) / 4, rel=1e-12)
        finite = [r["score"] for r in t["realizations"]]
        if t["value"] is not None:
            assert t["value"] == pytest.approx(sum(finite) / 3, rel=1e-12) and t["worst"] == max(finite)
        else:
            assert None in finite  # a diverged or failed realization makes the trial inf, never the best
    table = (search / "tuning.md").read_text()
    assert "3 trials" in table and table.count("catalog.classical.ylag=") == 3


def test_the_best_trials_settings_file_reproduces_its_score(search, tmp_path):
    results = yaml.safe_load((search / "optimization_results.yaml").read_text())
    tuned = search / "tuned" / "experiment" / "compare_tuned.yaml"
    chosen = yaml.safe_load(tuned.read_text())["catalog"]["classical"]
    for key, value in results["best_params"].items():  # Optuna's record and the file agree
        node = chosen
        for part in key.split(".")[2:]:
            node = node[part]
        assert node == value, key
    best = min(
        (json.loads((search / str(j) / "trial.json").read_text()) for j in range(3)),
        key=lambda t: float("inf") if t["value"] is None else t["value"],
    )
    assert best["value"] == pytest.approx(results["best_value"], rel=1e-12)
    out = tmp_path / "rerun"
    _compare(f"hydra.searchpath=[file://{search / 'tuned'}]", "experiment=compare_tuned", "pipelines=[classical]",
             "tracking=off", "analysis.equilibria=false", "seed=0", f"output_dir={out}")  # fmt: skip
    s = json.loads((out / "summary.json").read_text())
    rrse = {k: v["rrse"] for k, v in s["pipelines"]["classical"]["validation"].items()}
    seed0 = next(r for r in best["realizations"] if r["seed"] == 0)
    assert rrse == pytest.approx(seed0["rrse"], rel=1e-9)


def test_a_search_space_without_a_valid_point_is_one_clear_error(tmp_path):
    p = _compare(
        "-m", "experiment=tune", f"hydra.sweep.dir={tmp_path / 's'}", "hydra.sweeper.n_trials=2",
        "hydra.sweeper.params={catalog.classical.selection.n_terms: 'choice(0, -1)'}", rc=2,
    )  # fmt: skip
    errors = [line for line in p.stderr.splitlines() if line.startswith("error: the settings search")]
    assert len(errors) == 1 and "catalog.classical.selection.n_terms" in errors[0], p.stderr[-2000:]
    assert (tmp_path / "s" / "tuning.md").exists() and not (tmp_path / "s" / "tuned").exists()


def test_a_trial_outside_a_multirun_and_a_missing_sweeper_are_refused_by_name():
    p = _compare("experiment=tune", rc=2)
    assert "error: tune: a settings search runs as a multirun" in p.stderr
    from workbench.app.main import _launcher_hint

    hint = _launcher_hint("In 'hydra/config': Could not find 'hydra/sweeper/optuna'; available options: basic")
    assert "pip install -e '.[tune]'" in hint
