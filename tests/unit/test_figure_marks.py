"""What the figures draw of runs that went wrong (issue 34, item 3): a sweep's poor and diverged runs are
drawn and marked in its metric figure, and a diverged free run does not set the output figure's axes."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("matplotlib", reason="extra 'figures' not installed (pip install -e '.[figures]')")

from workbench.core.dataset import Dataset
from workbench.core.results import SimulationResult
from workbench.figures.run import output_figure
from workbench.figures.sweep import metric_figure
from workbench.runs.results import PipelineRun, SetResult
from workbench.runs.sweep import SweepRow, SweepTable

SETS = ("random", "loading_unloading")


def _entry(status, rrse):
    """A summary's pipeline entry: ``rrse`` per set, None where the free run diverged."""
    val = {
        s: {"rrse": v, "diverged": v is None, **({"diverged_at": 40} if v is None else {})} for s, v in zip(SETS, rrse)
    }
    return {"status": status, "validation": val}


def _row(job, seed, noise, entries):
    return SweepRow(
        job=str(job),
        path=Path(f"/sweep/{job}"),
        overrides={"seed": str(seed), "data.output_noise": str(noise)},
        status="ok",
        error=None,
        summary={"run_id": f"r{job}", "pipelines": entries},
    )


@pytest.fixture
def sweep():
    """The issue's sweep ``seed=0,1 data.output_noise=0,0.05``: at noise 0 classical is a poor model
    (RRSE 0.767 and 0.158 on loading_unloading) and, for seed 1, diverges on random."""
    rows = [
        _row(0, 0, 0, {"classical": _entry("poor", (1.2, 0.767)), "cluster": _entry("ok", (0.3, 0.2))}),
        _row(1, 1, 0, {"classical": _entry("poor", (None, 0.158)), "cluster": _entry("ok", (0.31, 0.21))}),
        _row(2, 0, 0.05, {"classical": _entry("ok", (0.5, 0.4)), "cluster": _entry("ok", (0.35, 0.25))}),
        _row(3, 1, 0.05, {"classical": _entry("ok", (0.52, 0.41)), "cluster": _entry("ok", (0.36, 0.26))}),
    ]
    return SweepTable(
        root=Path("/sweep"),
        rows=tuple(rows),
        swept=("seed", "data.output_noise"),
        pipelines=("classical", "cluster"),
        sets=SETS,
    )


def _panel(fig, title):
    return next(a for a in fig.axes if a.get_title() == title)


def _marked(a, word):
    """The lines of panel ``a`` whose legend label says ``word`` ("poor", "diverged")."""
    return [line for line in a.lines if word in line.get_label()]


def _points(lines):
    return sorted((float(x), float(y)) for line in lines for x, y in zip(line.get_xdata(), line.get_ydata()))


def test_poor_runs_are_drawn_with_their_own_marker_and_legend_entry(sweep):
    fig = metric_figure(sweep, "rrse")
    lu = _panel(fig, "loading_unloading")
    poor = _marked(lu, "poor")
    assert [line.get_label() for line in poor] == ["classical: poor model"]
    assert _points(poor) == [(0.0, 0.158), (0.0, 0.767)]
    ok_marker = {line.get_marker() for line in lu.lines if line.get_label().startswith("_") and line.get_marker()}
    assert poor[0].get_markerfacecolor() == "none" and poor[0].get_marker() not in ok_marker  # apart from ok dots
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "classical: poor model" in labels
    assert fig._suptitle.get_text().startswith("free-run RRSE against data.output_noise (4 runs drawn")
    # the mean at noise 0 is the poor runs' mean (as sweep.csv counts them), at noise 0.05 the ok runs'
    mean = next(c.lines[0] for c in lu.containers if c.get_label() == "classical")
    assert dict(zip(mean.get_xdata(), mean.get_ydata())) == pytest.approx({0.0: (0.767 + 0.158) / 2, 0.05: 0.405})


def test_a_diverged_run_is_a_cross_on_the_top_edge_named_in_the_legend(sweep):
    fig = metric_figure(sweep, "rrse")
    rnd = _panel(fig, "random")
    crosses = _marked(rnd, "diverged")
    assert len(crosses) == 1
    assert list(crosses[0].get_xdata()) == [0.0] and list(crosses[0].get_ydata()) == [1.0]
    assert crosses[0].get_transform() == rnd.get_xaxis_transform()  # y in axes units: 1 is the top edge
    assert "top edge" in crosses[0].get_label() and crosses[0].get_label().startswith("classical: diverged")
    assert crosses[0].get_label() in [t.get_text() for t in fig.legends[0].get_texts()]
    # the other seed's poor run at noise 0 (RRSE 1.2 on random) is drawn, marked poor
    assert _points(_marked(rnd, "poor")) == [(0.0, 1.2)]


def _bundle(n=200):
    t = np.arange(n) * 0.01
    y = np.sin(2 * np.pi * t)
    ds = Dataset(name="s", t=t, inputs={"v": np.cos(2 * np.pi * t)}, output=y, output_name="F", units={"F": "N"})
    scaling = SimpleNamespace(scale=lambda name: 10.0 if name == "F" else 1.0)
    return SimpleNamespace(validation={"s": ds}, scaling=scaling, loops=[]), y


def _run(name, yhat, diverged_at=None):
    sim = SimulationResult(y=yhat, diverged=diverged_at is not None, diverged_at=diverged_at, bound=100.0)
    sr = SetResult(name="s", simulation=sim, one_step=yhat, metrics={"rrse": 0.1}, simulate_seconds=0.0)
    return PipelineRun(name=name, target="x", status="ok", sets={"s": sr})


def test_a_diverged_run_does_not_stretch_the_output_figure(sweep):
    bundle, y = _bundle()
    good = y + 0.01
    wild = y.copy()
    wild[120:150] = np.geomspace(1.0, 99.0, 30)  # grows to the divergence bound...
    wild[150:] = np.nan  # ...and is NaN from the sample where it diverged
    fig = output_figure(bundle, {"cluster": _run("cluster", good), "classical": _run("classical", wild, 150)}, "s")
    top, bottom = fig.axes[0], fig.axes[1]
    lo, hi = top.get_ylim()
    assert (lo, hi) == pytest.approx((-10.0 - 2.0, 10.0 + 2.0), rel=1e-3)  # the measured ±10 N, 10 % margin
    assert np.abs(bottom.get_ylim()).max() < 2.0  # the bounded run's error (0.1 N), not the diverged one's
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(lab.startswith("classical (diverged at sample 150") for lab in labels)
    notes = [t.get_text() for t in top.texts]
    assert notes == ["diverged at sample 150"]
    cross = next(line for line in top.lines if line.get_marker() == "x")
    assert float(cross.get_ydata()[0]) == pytest.approx(hi)  # the end of the clipped trace, on the top edge
