"""Channel expressions on the command line (workbench.app.overrides): ``sign(v)`` quoted for Hydra's grammar,
Hydra's own functions and quoted values left as they are; the README's spelling runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser

from workbench.app.overrides import HYDRA_FUNCTIONS, quote_channel_expressions

from ..conftest import ROOT


@pytest.mark.parametrize(
    "arg, expected",
    [
        ("data.inputs=[E,v,sign(v)]", "data.inputs=[E,v,'sign(v)']"),
        ("data.multi_valued=sign(v)", "data.multi_valued='sign(v)'"),
        ("data.inputs=[u,abs(diff(x)),sign(v)]", "data.inputs=[u,'abs(diff(x))','sign(v)']"),
        ("data.inputs=[E,v,'sign(v)']", "data.inputs=[E,v,'sign(v)']"),
        ('data.inputs=[E,v,"sign(v)"]', 'data.inputs=[E,v,"sign(v)"]'),
        ("seed=range(0,16)", "seed=range(0,16)"),
        ("data.output_noise=choice(0,0.05)", "data.output_noise=choice(0,0.05)"),
        ("hydra/launcher=joblib", "hydra/launcher=joblib"),
        ("--config-name=compare", "--config-name=compare"),
        ("tracking.active_tab=selection & training", "tracking.active_tab='selection & training'"),
        ("tracking.active_tab=bounding structures", "tracking.active_tab='bounding structures'"),
        ("tracking.active_tab='summary & models'", "tracking.active_tab='summary & models'"),
        ("tracking.active_tab=null", "tracking.active_tab=null"),
        ("-m", "-m"),
        ("data.path=runs(1)/x.csv", "data.path='runs(1)'/x.csv"),
    ],
)
def test_channel_expressions_are_quoted_and_hydras_functions_kept(arg, expected):
    assert quote_channel_expressions([arg]) == [expected]


def test_the_quoted_overrides_parse_to_the_channel_names():
    parser = OverridesParser.create()
    (o,) = parser.parse_overrides(quote_channel_expressions(["data.inputs=[E,v,sign(v),abs(diff(x))]"]))
    assert o.value() == ["E", "v", "sign(v)", "abs(diff(x))"]
    assert HYDRA_FUNCTIONS >= set(parser.functions.functions)  # every function of the grammar is left a call


def test_the_readme_spelling_of_a_channel_expression_runs(tmp_path):
    from workbench.data import MRDamperData, save_csv

    b = MRDamperData(n_samples=900, n_identification=500, validation=["random"]).build(0)
    ds = b.unscaled("identification")
    save_csv(tmp_path / "rec.csv", {"t": ds.t, "E": ds.inputs["E"], "x": ds.aux["x"], "F": ds.output})
    out = tmp_path / "run"
    p = subprocess.run(
        [sys.executable, "experiments/compare.py", "data=csv_damper", f"data.path={tmp_path / 'rec.csv'}",
         "data.sets.n_identification=400", "data.inputs=[E,v,sign(v)]", "data.multi_valued=sign(v)", "tracking=off",
         "run_index=off", "pipelines=[classical]", "catalog.classical.selection.n_terms=8", f"output_dir={out}"],
        cwd=ROOT, capture_output=True, text=True, timeout=600, env={**os.environ, "RERUN_ANALYTICS": "0"},
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["data"]["inputs"] == ["E", "v", "sign(v)"]
    assert summary["config"]["data"]["multi_valued"] == "sign(v)"
