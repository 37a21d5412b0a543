"""Readable recordings (issue 17): diverged runs stop at their divergence sample and are marked there,
fixed y ranges come from the bounded runs, legends sit outside the data, labels lead with the swept
values, layouts come from the data's channels, physical-unit errors beside RRSE."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
import rerun.blueprint as rrb  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402

from workbench.core.dataset import Dataset  # noqa: E402
from workbench.core.results import SimulationResult  # noqa: E402
from workbench.tracking import TrackingOptions, write_recording  # noqa: E402
from workbench.tracking import blueprint as bp  # noqa: E402
from workbench.tracking import channels as C  # noqa: E402
from workbench.tracking import frame as F  # noqa: E402
from workbench.tracking import paths as P  # noqa: E402
from workbench.tracking import ranges as R  # noqa: E402
from workbench.tracking.recording import OUTPUT_PAD  # noqa: E402

FAST = ["catalog.rbf.one_step.epochs=20", "catalog.rbf.free_run.epochs=5", "pipelines=[classical,cluster]"]
SET, PIPE, K = "sine_1hz", "classical", 300


# -- pure pieces -----------------------------------------------------------------------


def test_until_divergence_and_marker():
    v = np.arange(10.0)
    assert R.until_divergence(v, None).size == 10
    np.testing.assert_array_equal(R.until_divergence(v, 4), [0, 1, 2, 3])
    with pytest.raises(ValueError, match="diverged_at"):
        R.until_divergence(v, -1)
    assert R.marker_value(5e6, -10.0, 10.0) == 10.0 and R.marker_value(-5e6, -10.0, 10.0) == -10.0
    assert R.marker_value(3.0, -10.0, 10.0) == 3.0 and R.marker_value(math.nan, -1.0, 2.0) == 2.0
    assert R.last_finite(np.array([1.0, 2.0, np.nan])) == 2.0 and math.isnan(R.last_finite(np.array([np.nan])))


def test_data_range_ignores_non_finite_and_pads():
    lo, hi = R.data_range([np.array([0.0, 10.0, np.nan, np.inf])], pad=0.1)
    assert (lo, hi) == pytest.approx((-1.0, 11.0))
    assert R.data_range([np.array([np.nan])], fallback=(2.0, 3.0)) == (2.0, 3.0)
    lo, hi = R.data_range([np.array([5.0, 5.0])])
    assert lo < 5.0 < hi


@pytest.mark.parametrize("rows, px", [(1, 300.0), (4, 300.0), (3, 185.0), (30, 100.0)])
def test_legend_room_leaves_the_data_the_bottom_share(rows, px):
    lo, hi = -2.0, 6.0
    lo2, hi2 = R.with_legend_room(lo, hi, rows, px)
    f = R.legend_share(rows, px)
    assert lo2 == lo
    # the data [lo, hi] takes the bottom 1 - f of the axis: the legend's pixels above it are free
    assert (hi - lo) / (hi2 - lo2) == pytest.approx(1.0 - f)
    assert f == pytest.approx(min(R.MAX_LEGEND_SHARE, (rows * R.LEGEND_ROW_PX + R.LEGEND_PAD_PX) / px))
    assert R.with_legend_room(lo, hi, 0, px) == (lo, hi)


@pytest.mark.parametrize("chars, px", [(14, 900.0), (38, 900.0), (38, 300.0), (200, 900.0)])
def test_legend_room_at_the_right_leaves_the_data_the_left_share(chars, px):
    f = R.legend_width_share(chars, px)
    assert f == pytest.approx(min(R.MAX_LEGEND_WIDTH_SHARE, (chars * R.LEGEND_CHAR_PX + R.LEGEND_SWATCH_PX) / px))
    end = R.with_legend_room_right(9999, chars, px)
    assert 9999 / end <= 1.0 - f and 9999 / (end - 1) > 1.0 - f  # the smallest such end: samples fill the rest
    assert R.with_legend_room_right(9999, 0, px) == 9999 and R.legend_width_share(0, px) == 0.0
    with pytest.raises(ValueError, match="plot_width_px"):
        R.legend_width_share(5, 0.0)


def test_spans_decades():
    assert R.spans_decades([1e-3, 1e-2, 1e-1])
    assert not R.spans_decades([0.0, 0.05, 0.1])  # a zero: no log axis
    assert not R.spans_decades([0.02, 0.08])


def test_frame_keeps_labels_and_legend_off_the_data():
    labels = ["measured", "classical", "cluster: diverged at sample 1234 (no loop)"]
    fr = F.frame_layout(labels)
    half = max(F.label_width(t) for t in labels) / 2
    assert fr.legend_x - half >= F.LEGEND_LEFT > F.DATA_EDGE  # the whole legend column is right of the data
    assert fr.right >= fr.legend_x + half
    assert all(F.BOTTOM < y <= F.DATA_EDGE for y in fr.legend_y) and list(fr.legend_y) == sorted(fr.legend_y)[::-1]
    assert F.X_LABEL_Y < -F.DATA_EDGE + 0.0 < F.Y_LABEL_Y - 0.1 and F.Y_LABEL_Y > F.DATA_EDGE
    x0, x1, y0, y1 = fr.extent()
    assert x0 < -F.DATA_EDGE and x1 == fr.right and y0 <= -F.Y_LABEL_Y and y1 >= -F.BOTTOM - 1e-12
    many = F.frame_layout([f"run {i}" for i in range(40)])  # rows get closer, never leave the view
    assert min(many.legend_y) > F.BOTTOM


# -- channels from the data ---------------------------------------------------------------


def _ds(inputs, output="y", aux=None, units=None, n=50):
    t = np.arange(n) * 0.01
    return Dataset(
        "d",
        t,
        {k: np.sin(t * (i + 1)) for i, k in enumerate(inputs)},
        np.cos(t),
        output,
        aux={k: np.sin(2 * t) for k in (aux or ())},
        units=units or {},
    )


def test_loop_pairs_from_the_bundle_and_for_undeclared_data():
    from workbench.data import MRDamperData

    damper = MRDamperData(n_samples=600, n_identification=400, validation=["random"]).build(0)
    assert C.loop_pairs(damper) == (("x", "F"), ("v", "F"))  # the damper's declaration
    assert C.multi_valued(damper) == "sign(v)"
    csv = SimpleNamespace(identification=_ds(["u1", "u2", "u3"], "y"), loops=(), multi_valued=None)
    assert C.loop_pairs(csv) == (("u1", "y"), ("u2", "y")) and C.multi_valued(csv) is None
    osc = SimpleNamespace(identification=_ds(["u"], "y", aux=["z"]), loops=(("u", "y"), ("y", "z")), multi_valued=None)
    assert C.loop_pairs(osc) == (("u", "y"), ("y", "z"))
    bad = SimpleNamespace(identification=_ds(["u"], "y"), loops=(("u", "q"),), multi_valued=None)
    with pytest.raises(ValueError, match="'q'"):
        C.loop_pairs(bad)
    assert C.plane_name("x", "F") == "F-x"
    assert C.with_unit(_ds(["u"], "y", units={"y": "m", "u": "1"}), "y") == "y [m]"
    assert C.with_unit(_ds(["u"], "y", units={"u": "1"}), "u") == "u"


# -- a run with a diverged free run ---------------------------------------------------------


def _rows(path: Path) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for ch in RrdReader(path).stream():
        d = out.setdefault(ch.entity_path, {"static": 0, "temporal": 0})
        d["static" if ch.is_static else "temporal"] += ch.num_rows
    return out


def _samples(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    ks, vals = [], []
    for ch in RrdReader(path).stream().filter(content=entity, is_static=False):
        rb = ch.to_record_batch()
        ks += rb.column(P.SAMPLE).to_pylist()
        vals += [v[0] for v in rb.column("Scalars:scalars").to_pylist()]
    o = np.argsort(ks, kind="stable")
    return np.asarray(ks)[o], np.asarray(vals, dtype=float)[o]


def _static_names(path: Path, entity: str, column: str) -> list[str]:
    return [
        n
        for ch in RrdReader(path).stream().filter(content=entity, is_static=True)
        if column in ch.to_record_batch().schema.names
        for n in ch.to_record_batch().column(column).to_pylist()[0]
    ]


def _diverge(report, pipe=PIPE, set_name=SET, k=K):
    """A copy of ``report`` in which ``pipe``'s free run on ``set_name`` blows up to 1e6 before sample ``k``
    (then NaN), as the simulators report it; the summary says so too."""
    rep = copy.copy(report)
    rep.run_id = f"{report.run_id}-diverged"
    rep.runs = dict(report.runs)
    run = dataclasses.replace(report.runs[pipe], sets=dict(report.runs[pipe].sets))
    sr = run.sets[set_name]
    y = np.array(sr.simulation.y, dtype=float)
    y[k - 20 : k] = np.geomspace(10.0, 1e6, 20)
    y[k:] = np.nan
    run.sets[set_name] = dataclasses.replace(
        sr,
        simulation=SimulationResult(y, True, k, 1e6, "diverged"),
        metrics={**sr.metrics, "rrse": math.inf, "rmse": math.inf},
    )
    rep.runs[pipe] = run
    rep.summary = copy.deepcopy(report.summary)
    rep.summary["run_id"] = rep.run_id
    v = rep.summary["pipelines"][pipe]["validation"][set_name]
    v.update(diverged=True, diverged_at=k, rrse=None, rmse=None)
    return rep


@pytest.fixture(scope="module")
def bounded(compose_cfg, tmp_path_factory):
    from workbench.app.main import run

    out = tmp_path_factory.mktemp("views") / "a"
    return run(compose_cfg([*FAST, f"output_dir={out}"]))


def test_diverged_run_stops_at_its_divergence_sample_and_is_marked(bounded, tmp_path):
    rep = _diverge(bounded)
    path = write_recording(rep, tmp_path / "r.rrd")
    s = rep.data.scaling.scale("F")
    ks, vals = _samples(path, P.simulated(PIPE, SET))
    np.testing.assert_array_equal(ks, np.arange(K))  # nothing logged from the divergence sample on
    np.testing.assert_allclose(vals, rep.runs[PIPE].sets[SET].simulation.y[:K] * s)
    ke, _ = _samples(path, P.error(PIPE, SET))
    assert ke.size == K
    from workbench.tracking.recording import _layout

    lay = _layout(rep, TrackingOptions())
    lo, hi = lay.ranges[f"{SET}/output"]
    measured = rep.data.validation[SET].output * s
    assert lo <= measured.min() and hi >= measured.max()
    assert hi < 1e5 * s / 100 and hi < 2 * np.abs(measured).max()  # the 1e6 blow-up is not in the range
    for which, key in ((P.simulated(PIPE, SET), "output"), (P.error(PIPE, SET), "error")):
        mk, mv = _samples(path, P.diverged(which))
        lo, hi = lay.ranges[f"{SET}/{key}"]
        assert mk.tolist() == [K] and lo <= mv[0] <= hi  # the marker: at the sample, inside the view
        (name,) = _static_names(path, P.diverged(which), "SeriesPoints:names")
        assert name == f"{PIPE}: diverged at sample {K}"
    # the blueprint's fixed y axis is the measured output's range with OUTPUT_PAD of its span each side (the
    # legend's room is at the right, not above the data), and it shows the marker
    tab = bp.set_tab(lay, SET)
    out_view, err_view = tab.contents[1].contents[:2]
    y = out_view.properties["ScalarAxis"].range.as_arrow_array().to_pylist()[0]
    span = float(measured.max() - measured.min())
    margin = OUTPUT_PAD * span
    assert y == pytest.approx([float(measured.min()) - margin, float(measured.max()) + margin], rel=1e-9)
    assert 0.0 < OUTPUT_PAD <= 0.1  # a margin, not room for a legend
    # both views show their legend (more than one series each) in the top-right corner, and the x axis runs
    # past the record's end so that the legend's width (its longest entry, here the divergence marker's
    # name or a free run "(until sample K)") sits beside the data, not on it
    n = len(rep.data.validation[SET])
    longest = len(f"{PIPE} free run (until sample {K})")
    assert lay.legend_chars[SET] >= max(longest, len(f"{PIPE}: diverged at sample {K}"), len("measured F [N]"))
    width = bp.WINDOW_PX * 0.6 - bp.Y_AXIS_PX
    f = R.legend_width_share(lay.legend_chars[SET], width)
    assert 0.2 < f <= R.MAX_LEGEND_WIDTH_SHARE
    for view in (out_view, err_view):
        assert view.properties["PlotLegend"].visible.as_arrow_array().to_pylist() == [True]
        assert view.properties["PlotLegend"].corner.as_arrow_array().to_pylist() == [2]  # RightTop
        (xr,) = view.properties["TimeAxis"].view_range.as_arrow_array().to_pylist()
        assert xr["start"] == 0 and (n - 1) / xr["end"] <= 1.0 - f + 1e-9 and xr["end"] > n - 1
    # the legends' nominal height fits their plots (one entry a series): the default run's ten in the output view
    # (measured, seven free runs, two overlays) within RUN_ROWS' share; the oscillator's twelve (four overlays)
    # get a taller view, the channels what is left
    for out_rows, err_rows in ((10, 7), (12, 7), (3, 2)):
        px = bp.right_column_px(out_rows, err_rows, 3)
        assert sum(px) == pytest.approx(bp.CONTENT_PX) or px[2] == bp.MIN_CHANNEL_PX
        for rows, h in ((out_rows, px[0]), (err_rows, px[1])):
            assert R.legend_share(rows, h - bp.VIEW_CHROME_PX) <= bp.LEGEND_FIT + 1e-12
    assert bp.right_column_px(3, 2, 3) == pytest.approx([bp.CONTENT_PX * r / 9 for r in bp.RUN_ROWS])  # short: shares
    assert (
        P.diverged(P.simulated(PIPE, SET)) in out_view.contents and P.diverged(P.error(PIPE, SET)) in err_view.contents
    )
    # the loop views show no curve of the diverged pipeline; their legends say why
    loops = tab.contents[0].contents[0]
    assert P.loop(SET, "F-x", PIPE) not in loops.contents and P.loop(SET, "F-x", "cluster") in loops.contents
    labels = _static_names(path, f"{P.loop_plane(SET, 'F-x')}/{P.LEGEND}", "Points2D:labels")
    assert labels[0] == "measured" and f"{PIPE}: diverged at sample {K} (no loop)" in labels


def test_summary_shows_physical_errors_beside_rrse(bounded, tmp_path):
    from workbench.tracking.tables import errors_markdown, physical_rmse

    ds = bounded.data.validation[SET]
    sr = bounded.runs["cluster"].sets[SET]
    s = bounded.data.scaling.scale("F")
    skip = bounded.runs["cluster"].fitted.max_lag
    direct = float(np.sqrt(np.mean(((ds.output - sr.simulation.y) * s)[skip:] ** 2)))  # by hand, in N
    assert physical_rmse(bounded, "cluster", SET) == pytest.approx(direct, rel=1e-12)
    md = errors_markdown(bounded)
    # no linear baseline in this run: the ratio column is empty ("—")
    assert f"| {SET} | cluster | {sr.metrics['rrse']:.4f} | — | {direct:.4g} N |" in md
    md = errors_markdown(_diverge(bounded))
    assert f"| {SET} | {PIPE} | — | — |" in md and f"diverged at sample {K}" in md
    path = write_recording(bounded, tmp_path / "r.rrd")
    (doc,) = list(RrdReader(path).stream().filter(content=P.SUMMARY))
    assert f"{direct:.4g} N" in doc.to_record_batch().column("TextDocument:text").to_pylist()[0][0]


def test_every_input_and_recorded_channel_has_a_view_with_its_unit(bounded):
    from workbench.tracking.recording import _layout

    lay = _layout(bounded, TrackingOptions())
    ds = bounded.data.validation[SET]
    titles = [t for _, t in lay.channels[SET]]
    assert titles[: len(ds.inputs)] == [C.with_unit(ds, k) for k in ds.inputs]
    assert any(t.startswith("x [cm]") for t in titles)  # the damper's displacement (aux)
    assert [v.plane for v in lay.planes[SET]] == ["F-x", "F-v"]
    assert lay.output_label[SET] == "F [N]"


# -- a sweep with a diverged run --------------------------------------------------------------


def test_sweep_diverged_run_is_cut_marked_and_kept_off_the_axis(bounded, tmp_path):
    from workbench.runs.sweep import collect
    from workbench.tracking import write_sweep_recording
    from workbench.tracking.sweep import JobRecording, error_ranges

    multi = tmp_path / "multi"
    src = Path(bounded.output_dir or Path(bounded.files["recording"]).parent)
    for job, (rep, noise) in enumerate([(bounded, "0.05"), (_diverge(bounded), "0")]):
        d = multi / str(job)
        shutil.copytree(src, d)
        write_recording(rep, d / "recording.rrd")
        (d / "summary.json").write_text(json.dumps(rep.summary))
        (d / ".hydra").mkdir()
        (d / ".hydra" / "overrides.yaml").write_text(f"- data.output_noise={noise}\n")
    table = collect(multi)
    path = write_sweep_recording(table, multi / "sweep.rrd")
    again = write_sweep_recording(collect(multi), tmp_path / "again.rrd")
    exe = Path(sys.executable).with_name("rerun")
    if exe.exists():  # the same jobs give the same sweep recording
        c = subprocess.run(
            [str(exe), "rrd", "compare", "--unordered", str(path), str(again)],
            capture_output=True,
            text=True,
            env={**os.environ, "RERUN_ANALYTICS": "0"},
            timeout=120,
        )
        assert c.returncode == 0, (c.stdout + c.stderr)[-2000:]
    names, root, _ = _saved_blueprint(path)
    long = [n for n in names.values() if len(n) > bp.TITLE_MAX]  # the sweep's titles fit too
    assert not long and [names[t] for t in root["tabs"]][0] == "metrics vs data.output_noise ×1000", long
    assert f"{SET}: free-run RRSE (#50=0.05)" in names.values()  # the x example where it fits
    rid = bounded.run_id
    jobs = {r.job: JobRecording(Path(r.path) / "recording.rrd") for r in table.rows}
    assert all(j.planes[SET] == ["F-x", "F-v"] for j in jobs.values())  # the data's loop-pair order
    assert all(j.unit(SET) == " [N]" for j in jobs.values())
    ranges = error_ranges(table, jobs)
    lo, hi = ranges[f"error/{SET}/{PIPE}"]
    bounded_err = (
        bounded.data.validation[SET].output - bounded.runs[PIPE].sets[SET].simulation.y
    ) * bounded.data.scaling.scale("F")
    assert lo <= bounded_err.min() and hi >= bounded_err.max() and hi < 10 * np.abs(bounded_err).max()
    for row in table.rows:
        ks, vals = _samples(path, P.run_error(row.run_id, SET, PIPE))
        diverged = row.overrides["data.output_noise"] == "0"
        assert ks.size == (K if diverged else len(bounded.data.validation[SET]))
        names = _static_names(path, P.run_error(row.run_id, SET, PIPE), "SeriesLines:names")
        noise = row.overrides["data.output_noise"]
        assert names == [f"output_noise={noise} · {PIPE}"]  # swept values first, then the pipeline
        marker = P.diverged(P.run_error(row.run_id, SET, PIPE))
        mk, mv = _samples(path, marker)
        if diverged:
            assert mk.tolist() == [K] and lo <= mv[0] <= hi
            assert _static_names(path, marker, "SeriesPoints:names") == [f"output_noise=0 · {PIPE}: diverged at {K}"]
        else:
            assert mk.size == 0
    assert {r.run_id for r in table.rows} == {rid, f"{rid}-diverged"}
    # each pipeline's loop view has its own key: the diverged run says it has no loop
    key = _static_names(path, P.loop_legend(SET, "F-x", PIPE), "Points2D:labels")
    assert key == ["measured (first run)", "output_noise=0.05", "output_noise=0 (diverged: no loop)"]
    assert _static_names(path, P.loop_legend(SET, "F-x", "cluster"), "Points2D:labels")[1:] == [
        "output_noise=0.05",
        "output_noise=0",
    ]
    # the metric views: the diverged run is a cross at the top of the axis, not a point
    rows = _rows(path)
    assert rows[P.metric("rrse", SET, PIPE, "runs")]["temporal"] == 1
    assert rows[P.metric("rrse", SET, PIPE, P.DIVERGED)]["temporal"] == 1


def test_x_axis_goes_log_when_the_parameter_spans_decades():
    from workbench.tracking.sweep import x_axis

    rows = [SimpleNamespace(job=str(i), overrides={"catalog.l2": v}) for i, v in enumerate(["0.001", "0.01", "0.1"])]
    name, label, xs = x_axis(SimpleNamespace(swept=("catalog.l2",), rows=rows))
    assert name == "log10(catalog.l2) ×100" and xs == {"0": -300, "1": -200, "2": -100}
    assert label == "#-100=0.1"  # the viewer draws #-100: each metric view's title says what it is
    rows = [SimpleNamespace(job=str(i), overrides={"data.output_noise": v}) for i, v in enumerate(["0", "0.05"])]
    name, label, xs = x_axis(SimpleNamespace(swept=("data.output_noise",), rows=rows))
    assert name == "data.output_noise ×1000" and xs == {"0": 0, "1": 50}
    assert label == "#50=0.05"


def test_run_labels_lead_with_swept_values():
    from workbench.tracking.sweep import run_label

    row = SimpleNamespace(run_id="18423a2647a51943-s0", job="3", overrides={"data.output_noise": "0.05", "seed": "3"})
    assert run_label(row, ("data.output_noise", "seed")) == "output_noise=0.05, seed=3"
    assert run_label(row, ()) == "job 3"


def test_layout_follows_the_data_for_another_system(tmp_path):
    """An oscillator-like record (input u [N], output y [m], recorded z) with its own loop pairs: the views
    and their units come from the data; no damper name appears."""
    from workbench.data.scaling import Scaling
    from workbench.runs.results import Report
    from workbench.tracking.recording import _layout

    n = 400
    t = np.arange(n) * 0.01
    ds = Dataset(
        "test_1",
        t,
        {"u": np.sin(2 * np.pi * t)},
        0.5 * np.sin(2 * np.pi * t - 0.4),
        "y",
        aux={"z": np.cos(2 * np.pi * t)},
        units={"u": "N", "y": "m", "z": "1"},
    )
    bundle = SimpleNamespace(
        identification=ds,
        validation={"test_1": ds},
        scaling=Scaling("none", {}),
        loops=(("u", "y"), ("y", "z")),
        multi_valued=None,
        fingerprint="0" * 64,
    )
    rep = Report(
        config={},
        data=bundle,
        runs={},
        summary={"run_id": "osc", "pipelines": {}, "data": None},
        summary_markdown="",
        run_id="osc",
        failed=False,
    )
    lay = _layout(rep, TrackingOptions())
    views = lay.planes["test_1"]
    assert [v.plane for v in views] == ["y-u", "z-y"] and [v.title for v in views] == [
        "y–u loop (last cycle)",
        "z–y loop (last cycle)",
    ]
    assert lay.output_label["test_1"] == "y [m]"
    assert [t for _, t in lay.channels["test_1"]] == ["u [N]", "z (recorded)"]
    path = write_recording(rep, tmp_path / "osc.rrd")
    rows = _rows(path)
    assert P.loop("test_1", "y-u", P.MEASURED) in rows and P.loop("test_1", "z-y", P.MEASURED) in rows
    assert rows[P.data_aux("test_1", "z")]["temporal"] == n
    labels = _static_names(path, f"{P.loop_plane('test_1', 'y-u')}/{P.AXES}/labels", "Points2D:labels")
    cyc = slice(*[int(i) for i in np.flatnonzero(np.isclose(ds.inputs["u"], 1.0))[-2:]])  # the last cycle of u
    assert labels == ["u [N]", "y [m]"]  # the tick values beside the box are in those units
    ticks = [
        float(t)
        for t in _static_names(path, f"{P.loop_plane('test_1', 'y-u')}/{P.AXES}/{F.TICK_VALUES}", "Points2D:labels")
    ]
    ext = float(np.max(np.abs(ds.output[cyc.start : cyc.stop + 1])))
    y_ticks = ticks[len(F.ticks(1.0)) :]  # x's first (u spans ±1 N over the cycle), then y's
    assert 0.0 in y_ticks and 0.4 * ext <= max(y_ticks) <= F.DATA_EDGE * ext and min(y_ticks) == -max(y_ticks)


def test_documents_avoid_glyphs_the_viewer_cannot_draw():
    """The viewer panics on a glyph its font lacks ("No glyph for '≡'"): every document goes through viewer_safe."""
    from workbench.tracking.style import viewer_safe

    assert viewer_safe("sign² ≡ 1, ‖z ⊘ w‖, aᵀφ") == "sign² = 1, ||z / w||, a^Tφ"
    assert viewer_safe("x ≤ 1 − y ≥ 0 ≈ ∞ ±") == "x ≤ 1 − y ≥ 0 ≈ ∞ ±"  # the operators it has stay
    assert viewer_safe("∫ f") == "? f"


# -- views a reviewer can read (issue 34 item 7) -------------------------------------------


def _saved_blueprint(path: Path) -> tuple[dict[str, str], dict[str, list[str]], str]:
    """From the blueprint stored in an .rrd: entity -> display name (views and containers), the root
    container's tabs (entity ids), and the entity of the active tab."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    names: dict[str, str] = {}
    root: dict[str, list[str]] = {}
    active = ""
    for ch in reader.stream(store=store):
        rb = ch.to_record_batch()
        ent = ch.entity_path.strip("/")
        for col in ("ViewBlueprint:display_name", "ContainerBlueprint:display_name"):
            if col in rb.schema.names:
                names[ent] = rb.column(col).to_pylist()[-1][0]
        if "ContainerBlueprint:active_tab" in rb.schema.names:
            active = rb.column("ContainerBlueprint:active_tab").to_pylist()[-1][0]
            root["tabs"] = list(rb.column("ContainerBlueprint:contents").to_pylist()[-1])
    return names, root, active


def _views(node):
    """Every view (not container) of a blueprint tree."""
    if isinstance(node, rrb.Container):
        for child in node.contents or ():
            yield from _views(child)
    else:
        yield node


def test_ticks_are_nice_values_inside_the_box():
    for unit in (1242.0, 6.283, 1.0, 0.0021, 1.5e-5, 35.0, 1e5):
        ts = F.ticks(unit)
        vals = [float(t) for _, t in ts]
        assert 3 <= len(ts) <= 7 and 0.0 in vals and vals == sorted(vals) and vals[0] == -vals[-1]
        assert all(abs(pos) <= F.DATA_EDGE + 1e-12 for pos, _ in ts)  # inside the box, in display units
        assert all(len(t) <= F.TICK_CHARS for _, t in ts)  # the room the frame leaves left of the box
        for pos, t in ts:  # the label is the value at that position (display 1 = unit)
            assert float(t) == pytest.approx(pos * unit, rel=0.05, abs=1e-12)
        step = vals[1] - vals[0]
        assert round(step / 10 ** math.floor(math.log10(step)), 6) in (1.0, 2.0, 2.5, 5.0)
    assert [t for _, t in F.ticks(1242.0)] == ["-1000", "-500", "0", "500", "1000"]
    assert F.LEFT < -(F.DATA_EDGE + F.TICK + F.label_width("-" * F.TICK_CHARS))  # y tick values fit


def test_a_model_loop_leaving_the_box_is_cut_at_it():
    from workbench.tracking.recording import box_strips

    t = np.linspace(0, 2 * np.pi, 200)
    x, y = np.sin(t), 1.6 * np.cos(t)  # y leaves the box |y| <= 1.1 around t = 0, π and 2π
    strips = box_strips(x, y, 1.1, 1.1)
    assert len(strips) == 2 and all(np.all(np.abs(s_[:, 1]) <= 1.1) for s_ in strips)
    assert sum(len(s_) for s_ in strips) == int(np.sum(np.abs(y) <= 1.1))
    y[50] = np.nan  # a gap splits the strip there
    assert len(box_strips(x, y, 1.1, 1.1)) == 3
    assert len(box_strips(x, 0.5 * np.cos(t), 1.1, 1.1)) == 1  # inside: one strip, every sample


def test_run_tabs_short_titles_and_the_active_tab(bounded, tmp_path):
    """The tab names, every view title within TITLE_MAX, ``active_tab`` choosing the tab the viewer opens on
    (read back from the saved file), an unknown name refused with the tab names."""
    sets = list(bounded.data.validation)
    path = write_recording(bounded, tmp_path / "r.rrd", TrackingOptions(active_tab=bp.BOUNDING_TAB))
    names, root, active = _saved_blueprint(path)
    tabs = [names[t] for t in root["tabs"]]
    assert tabs == [*sets, bp.BOUNDING_TAB, bp.VALIDATION_TAB, bp.SELECTION_TAB, bp.DOCUMENTS_TAB]
    assert names[active] == bp.BOUNDING_TAB
    long = [n for n in names.values() if len(n) > bp.TITLE_MAX]
    assert not long, long
    default = _saved_blueprint(write_recording(bounded, tmp_path / "d.rrd"))
    loop_set = bounded.runs["cluster"].equilibria.path_set
    assert default[0][default[2]] == loop_set  # no active_tab: the loop set's tab
    explicit = _saved_blueprint(
        write_recording(bounded, tmp_path / "e.rrd", TrackingOptions(active_tab="x"), active_tab=sets[0])
    )
    assert explicit[0][explicit[2]] == sets[0]  # the argument wins over the options
    with pytest.raises(ValueError, match=r"tracking.active_tab='nope' is not a tab of this recording") as e:
        write_recording(bounded, tmp_path / "n.rrd", TrackingOptions(active_tab="nope"))
    assert all(t in str(e.value) for t in tabs)
    assert not (tmp_path / "n.rrd").exists()


def test_the_bounding_view_shows_the_measured_loop_ticks_and_a_legend(bounded, tmp_path):
    from workbench.tracking.recording import _layout

    path = write_recording(bounded, tmp_path / "r.rrd")
    lay = _layout(bounded, TrackingOptions())
    tab = bp.equilibria_tab(lay)
    s = lay.loop_set
    rows = _rows(path)
    assert [v.name for v in _views(tab)] == [f"{p}: bounding structure H" for p in lay.equilibria]
    for view, p in zip(_views(tab), lay.equilibria):
        plane = lay.equilibria_planes[p]
        assert P.loop(s, plane, P.MEASURED) in view.contents and f"{P.equilibria_root(p)}/**" in view.contents
        assert P.loop(s, plane, P.MEASURED) in rows  # the measured loop is logged in that plane
        legend = _static_names(path, f"{P.equilibria_root(p)}/{P.LEGEND}", "Points2D:labels")
        assert legend[:2] == [f"measured loop ({s})", f"{p} loop"] and any("thick: stable" in t for t in legend)
        ticks = _static_names(path, f"{P.equilibria_root(p)}/{P.AXES}/{F.TICK_VALUES}", "Points2D:labels")
        assert "0" in ticks and len(ticks) >= 6  # both axes carry values
        axis = _static_names(path, f"{P.equilibria_root(p)}/{P.AXES}/labels", "Points2D:labels")
        assert axis == ["v [cm/s]", "F [N]"]
    # the loop views have tick values too, in newtons on y
    ticks = _static_names(path, f"{P.loop_plane(SET, 'F-x')}/{P.AXES}/{F.TICK_VALUES}", "Points2D:labels")
    assert "1000" in ticks and "0" in ticks


def test_active_tab_from_the_config(compose_cfg):
    from workbench.app.config import tracking_options
    from workbench.runs.errors import ConfigError

    assert tracking_options(compose_cfg(["tracking.active_tab=bounding structures"])).active_tab == bp.BOUNDING_TAB
    assert tracking_options(compose_cfg(["tracking.active_tab=sine_3hz"])).active_tab == "sine_3hz"
    with pytest.raises(ConfigError, match=r"tracking.active_tab='sine_2hz' is not a tab") as e:
        tracking_options(compose_cfg(["tracking.active_tab=sine_2hz"]))
    assert "random, sine_3hz, sine_1hz, loading_unloading, bounding structures" in str(e.value)
