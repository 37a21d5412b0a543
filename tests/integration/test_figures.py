"""Figures for papers (experiments/figures.py): what they draw is the run's own numbers, in physical units."""

import json
import shutil

import numpy as np
import pytest

pytest.importorskip("matplotlib", reason="extra 'figures' not installed (pip install -e '.[figures]')")

from workbench.app.config import analysis_settings, data_builder
from workbench.app.figures import main as figures_main
from workbench.app.main import run
from workbench.app.outputs import load_run
from workbench.core.io import with_checksum
from workbench.figures.run import bounding_figure, loops_figure, output_figure
from workbench.figures.sweep import metric_figure
from workbench.runs.comparison import comparison_table, record_rows
from workbench.runs.replay import replay


@pytest.fixture(scope="module")
def two_runs(compose_cfg, tmp_path_factory):
    root = tmp_path_factory.mktemp("fig")
    dirs = []
    for noise in (0.02, 0.08):
        cfg = compose_cfg(
            ["experiment=tiny", "pipelines=[classical,cluster]", "tracking=off", f"data.output_noise={noise}"]
        )
        d = root / f"noise{noise}"
        run(cfg, d)
        dirs.append(d)
    return dirs


def _replayed(d):
    r = load_run(d)
    config = r.summary["config"]
    bundle = data_builder(config).build(int(config["seed"]))
    return r.summary, bundle, replay(bundle, r.models, analysis_settings(config))


def test_replay_gives_the_runs_own_metrics(two_runs):
    summary, bundle, runs = _replayed(two_runs[0])
    assert bundle.fingerprint == summary["data"]["fingerprint"]
    for p, pr in runs.items():
        for s, sr in pr.sets.items():
            want = summary["pipelines"][p]["validation"][s]
            if want["rrse"] is None:  # a diverged free run: no RRSE in the summary, none in the replay
                got = sr.metrics["rrse"]  # inf in memory, null in JSON
                assert (got is None or got == float("inf")) and want["diverged"], (p, s)
                continue
            assert sr.metrics["rrse"] == pytest.approx(want["rrse"], rel=1e-12, abs=0)
            assert sr.metrics["one_step_rrse"] == pytest.approx(want["one_step_rrse"], rel=1e-12, abs=0)


def test_figures_draw_physical_units(two_runs):
    summary, bundle, runs = _replayed(two_runs[0])
    ds = bundle.validation["sine_1hz"]
    fig = output_figure(bundle, runs, "sine_1hz")
    top = fig.axes[0]
    scale = bundle.scaling.scale("F")
    assert scale > 1.0  # the data are scaled: a figure in scaled units would be wrong by this factor
    np.testing.assert_allclose(top.lines[0].get_ydata(), ds.output * scale)
    np.testing.assert_allclose(top.lines[0].get_xdata(), ds.t - ds.t[0])
    assert (top.get_ylabel(), fig.axes[1].get_xlabel()) == ("F [N]", "t [s]")
    fig = loops_figure(bundle, runs, "sine_1hz")
    assert [a.get_xlabel() for a in fig.axes] == ["x [cm]", "x [cm]", "v [cm/s]", "v [cm/s]"]
    fig = bounding_figure(bundle, runs["cluster"])
    eq = runs["cluster"].equilibria
    v = eq.grid.branches["loading"].points[:, eq.grid.input_names.index("v")] * bundle.scaling.scale("v")
    drawn = [line.get_xdata() for line in fig.axes[0].lines]
    assert any(len(x) == len(v) and np.allclose(x, v) for x in drawn)  # the branches at physical v


def test_sweep_figure_is_drawn_at_the_real_swept_values(two_runs):
    table = comparison_table(record_rows(two_runs))
    fig = metric_figure(table, "rrse")
    xs = {float(x) for a in fig.axes for line in a.lines for x in line.get_xdata()}
    assert xs == {0.02, 0.08}
    assert {a.get_xlabel() for a in fig.axes} == {"data.output_noise"}  # one row of four sets


@pytest.mark.slow
def test_figures_command_writes_pdf_and_png(two_runs, tmp_path, capsys):
    out = tmp_path / "figs"
    assert figures_main([str(two_runs[0]), "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    for stem in ("output_random", "loops_loading_unloading", "bounding_cluster", "errors"):
        assert {f"{stem}.pdf", f"{stem}.png"} <= names
    assert (out / "errors.pdf").read_bytes()[:5] == b"%PDF-"
    assert (out / "errors.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert figures_main([*map(str, two_runs), "--out", str(tmp_path / "cmp")]) == 0
    assert (tmp_path / "cmp" / "sweep_rrse.pdf").exists()


def test_changed_data_are_refused_by_name(two_runs, tmp_path, capsys):
    d = tmp_path / "changed"
    shutil.copytree(two_runs[0], d)
    s = json.loads((d / "summary.json").read_text())
    s["data"]["fingerprint"] = "0" * 64
    for m in (d / "models").iterdir():  # keep the set consistent: only the data differ
        doc = json.loads(m.read_text())
        doc["run"]["data_fingerprint"] = "0" * 64
        doc = with_checksum(doc)  # re-checksummed the official way, and recorded in the summary
        s["model_checksums"][m.stem] = doc["checksum"]
        m.write_text(json.dumps(doc))
    s["pipelines"] = {k: {**v, "data_fingerprint": "0" * 64} for k, v in s["pipelines"].items()}
    (d / "summary.json").write_text(json.dumps(s))
    assert figures_main([str(d), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(d / "summary.json") in err and "differ from the run's" in err


def test_without_matplotlib_one_line_names_the_extra(two_runs, monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else real(name, *a))
    assert figures_main([str(two_runs[0])]) == 2
    assert "pip install -e '.[figures]'" in capsys.readouterr().err
