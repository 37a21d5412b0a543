"""The identified model as a deliverable: the saved models of a run, read with ``workbench.load_model``, take
the raw (physical) records and reproduce the run's physical-unit errors; a library fit from arrays is the
CLI's model; old files migrate or are refused with how to re-create them; bad input gets one clear error.

Two sources: the default damper data (``experiment=tiny``) and a CSV file of physical columns (``data=csv``),
whose raw values a user reads with NumPy.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import workbench
from workbench.app.config import to_run_spec
from workbench.app.main import run
from workbench.data import MRDamperData
from workbench.data.recorded import save_csv

TINY = ["experiment=tiny", "tracking=off"]
INPUTS, OUTPUT = ["E", "v", "sign(v)"], "F"
UNITS = {"E": "V", "v": "cm/s", "F": "N"}
N_ID = 500
PIPELINES = ("arx", "oe", "classical", "cluster", "sem", "rbf", "neural_ss")


def _csv_overrides(path: Path) -> list[str]:
    return [
        "data=csv",
        f"data.path={path}",
        "data.inputs=[E,v,'sign(v)']",
        "data.output=F",
        "data.file.time_column=t",
        f"data.sets.n_identification={N_ID}",
        "data.file.units={E: V, v: cm/s, F: N}",
        "data.multi_valued='sign(v)'",
    ]


@pytest.fixture(scope="module")
def csv_file(tmp_path_factory) -> Path:
    """A recorded damper as a CSV of physical columns: 500 identification samples, then a random record."""
    b = MRDamperData(n_samples=900, n_identification=N_ID).build(3)
    ident, val = b.unscaled("identification"), b.unscaled("random")
    cols = {c: np.concatenate([ident.channel(c), val.channel(c)]) for c in (*INPUTS, OUTPUT)}
    n = len(cols[OUTPUT])
    path = tmp_path_factory.mktemp("csv") / "damper.csv"
    save_csv(path, {"t": ident.dt * np.arange(n), **cols})
    return path


def _raw_csv(path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """The file as a user reads it: U (N, 3), y (N,), dt."""
    header = path.read_text().splitlines()[0].split(",")
    a = np.loadtxt(path, delimiter=",", skiprows=1)
    U = a[:, [header.index(c) for c in INPUTS]]
    return U, a[:, header.index(OUTPUT)], float(a[1, 0] - a[0, 0])


@pytest.fixture(scope="module", params=["default", "csv"])
def cli_run(request, compose_cfg, tmp_path_factory):
    """(cfg, output dir, summary, {set: (U_raw, y_raw)}, identification (U_raw, y_raw, dt))."""
    out = tmp_path_factory.mktemp(f"run_{request.param}")
    if request.param == "default":
        cfg = compose_cfg(TINY)
        rep = run(cfg, output_dir=out)
        raw = {k: rep.data.unscaled(k) for k in rep.data.validation}
        sets = {k: (ds.input_matrix, ds.output) for k, ds in raw.items()}
        ident = rep.data.unscaled("identification")
        train = (ident.input_matrix, ident.output, ident.dt)
    else:
        path = request.getfixturevalue("csv_file")
        cfg = compose_cfg(TINY + _csv_overrides(path))
        rep = run(cfg, output_dir=out)
        U, y, dt = _raw_csv(path)
        sets = {"recorded": (U[N_ID:], y[N_ID:])}
        train = (U[:N_ID], y[:N_ID], dt)
    assert rep.summary["status"] == "ok", rep.summary.get("error")
    assert list(rep.summary["pipelines"]) == list(PIPELINES)
    return cfg, out, rep.summary, sets, train


def _rmse(y: np.ndarray, yhat: np.ndarray, skip: int) -> float:
    e = (y - yhat)[skip:]
    return float(np.sqrt(np.mean(e**2))) if np.all(np.isfinite(e)) else math.inf


def _assert_reproduces(models: dict, summary: dict, sets: dict) -> None:
    for name, m in models.items():
        for set_name, (U, y) in sets.items():
            want = summary["pipelines"][name]["validation"][set_name]["rmse_physical"]
            got = _rmse(y, m.simulate(U, y[: m.max_lag]).y, m.max_lag)
            if want is None:  # diverged: JSON holds inf as null
                assert got == math.inf, (name, set_name)
            else:
                assert got == pytest.approx(want, rel=1e-9, abs=0), (name, set_name, got, want)


# -- done when: saved models reproduce rmse_physical on the raw records ------------------------------------


def test_saved_models_reproduce_the_runs_physical_rmse_on_raw_records(cli_run):
    _, out, summary, sets, _ = cli_run
    models = {p: workbench.load_model(out / "models" / f"{p}.json") for p in PIPELINES}
    _assert_reproduces(models, summary, sets)
    m = models["cluster"]
    assert m.scales.kind == "maxabs" and m.scales.unit_of("F") == "N" and m.scales.unit_of("v") == "cm/s"
    U, y = next(iter(sets.values()))
    # the normalised form is the same run: scaled in, scaled out
    s = [m.scales.scale_of(c) for c in INPUTS]
    sim_n = m.simulate(U / s, y[: m.max_lag] / m.scales.output_scale, scaled=True).y
    np.testing.assert_allclose(sim_n * m.scales.output_scale, m.simulate(U, y[: m.max_lag]).y, rtol=1e-12)
    # one-step prediction in physical units too: the scaled predictor's, in newtons, and far better than the mean
    # (the former bound, below 1.5x the free-run RMSE, held for the criterion-sized model only: a refined
    # 4-term model's one-step RMSE on the CSV record is 1.6x its free-run RMSE)
    one = m.predict_one_step(U, y)
    one_n = m.predict_one_step(U / s, y / m.scales.output_scale, scaled=True)
    np.testing.assert_allclose(one_n[m.max_lag :] * m.scales.output_scale, one[m.max_lag :], rtol=1e-12)
    assert _rmse(y, one, m.max_lag) < 0.5 * float(np.std(y[m.max_lag :]))


# -- done when: a library fit from arrays is the CLI's model --------------------------------------------------


def _same_model(a, b) -> None:
    if hasattr(a, "model"):  # polynomial
        assert a.model.terms == b.model.terms
        np.testing.assert_allclose(a.model.theta, b.model.theta, rtol=1e-12, atol=1e-12)
        assert a.scales.input_scales == pytest.approx(b.scales.input_scales, rel=1e-15)
    else:  # the networks: the RBF's state, the neural state-space model's network and encoder
        pairs = [(a.net, b.net), (a.encoder, b.encoder)] if hasattr(a, "encoder") else [(a, b)]
        for ma, mb in pairs:
            sa, sb = ma.state_dict(), mb.state_dict()
            assert sorted(sa) == sorted(sb)
            for k in sa:
                np.testing.assert_allclose(sa[k].numpy(), sb[k].numpy(), rtol=1e-12, atol=1e-12, err_msg=k)


def test_a_library_fit_from_arrays_is_the_clis_model(cli_run):
    cfg, out, _, _, (U, y, dt) = cli_run
    for spec in to_run_spec(cfg).pipelines:
        p = spec.pipeline
        pipe = type(p)(**p.get_params(deep=False))  # a fresh estimator, as a user would build it
        fitted = pipe.fit(U, y, dt=dt, inputs=INPUTS, output=OUTPUT, units=UNITS)
        _same_model(fitted, workbench.load_model(out / "models" / f"{spec.name}.json"))


# -- done when: old model files migrate or are refused ---------------------------------------------------------


def _as_version_1(path: Path) -> None:
    """Rewrite a model file in the format of the earlier version: no scales (and no later keys), carrying
    its checksum (computed the official way) and recorded as such in its run's summary."""
    from workbench.core.io import with_checksum

    d = json.loads(path.read_text())
    for key in ("scaling", "signals", "contributions", "covariance"):
        d.pop(key, None)
    d["version"] = 1
    d = with_checksum(d)
    path.write_text(json.dumps(d))
    spath = path.parent.parent / "summary.json"
    s = json.loads(spath.read_text())
    s["model_checksums"][path.stem] = d["checksum"]
    spath.write_text(json.dumps(s))


def test_old_model_files_migrate_through_their_run_or_are_refused_with_how_to_recreate(cli_run, tmp_path):
    _, out, summary, sets, _ = cli_run
    old = tmp_path / "old"
    shutil.copytree(out, old)
    for p in (p for p in PIPELINES if p != "neural_ss"):  # its format began with the scales: no version 1 of it
        _as_version_1(old / "models" / f"{p}.json")
        with pytest.raises(ValueError, match=r"version 1 .*re-create it by re-running .*workbench\.load_run"):
            workbench.load_model(old / "models" / f"{p}.json")
    got = workbench.load_run(old)
    assert sorted(got.models) == sorted(PIPELINES)
    _assert_reproduces(got.models, summary, sets)


# -- done when: bad input gets one clear error naming the argument; nothing computed is lost ---------------------


@pytest.fixture(scope="module")
def fitted_and_data(cli_run):
    _, out, _, sets, train = cli_run
    U, y = next(iter(sets.values()))
    return workbench.load_model(out / "models" / "classical.json"), U, y, train


@pytest.mark.parametrize(
    "case, call, match",
    [
        ("3-D u", lambda P, U, y: P.fit(U[:, :, None], y), r"^u must be \(N,\) or \(N, n_inputs\)"),
        ("strings", lambda P, U, y: P.fit(U.astype(str), y), r"^u must hold real numbers, got .*dtype <U"),
        ("complex", lambda P, U, y: P.fit(U, y.astype(complex)), r"^y must hold real numbers"),
        ("short y", lambda P, U, y: P.fit(U, y[:-3]), r"^u has \d+ samples but y has \d+"),
        (
            "NaN in u",
            lambda P, U, y: P.fit(np.where(np.arange(len(U))[:, None] == 7, np.nan, U), y),
            r"^u has .*nan at row 7, column 0",
        ),
        ("NaN in y", lambda P, U, y: P.fit(U, np.where(np.arange(len(y)) == 9, np.nan, y)), r"^y has .*nan at row 9"),
        ("2-D y", lambda P, U, y: P.fit(U, y[:, None]), r"^y must be one-dimensional"),
        ("names", lambda P, U, y: P.fit(U, y, inputs=["E", "v"]), r"^inputs must name the 3 column"),
        ("repeated", lambda P, U, y: P.fit(U, y, inputs=["E", "E", "v"]), r"^inputs .* must be distinct"),
        ("units", lambda P, U, y: P.fit(U, y, units={"X": "m"}), r"^units: unknown channel\(s\) \['X'\]"),
        ("no y", lambda P, U, y: P.fit(U), r"^y: fit\(U, y\) needs the measured output"),
        ("scaling", lambda P, U, y: P.fit(U, y, scaling="minmax"), r"unknown scaling 'minmax'"),
    ],
)
def test_bad_arrays_for_fit_give_one_error_naming_the_argument(fitted_and_data, case, call, match):
    from workbench.pipelines import ClassicalPipeline

    _, _, _, (U, y, _) = fitted_and_data
    with pytest.raises(ValueError, match=match):
        call(ClassicalPipeline(), U, y)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda m, U, y: m.simulate(U[:, :2], y[:3]), r"^u must have shape \(N, 3\)"),
        (lambda m, U, y: m.simulate(U, None), r"^y0: the initial outputs are needed"),
        (lambda m, U, y: m.simulate(U, [np.nan, 0, 0]), r"^y0 has a non-finite value nan"),
        (lambda m, U, y: m.simulate(U.astype(object), y[:3]), r"^u must hold real numbers"),
        (
            lambda m, U, y: m.simulate({"E": U[:, 0], "v": U[:, 1], "s": U[:, 2]}, y[:3]),
            r"^u: channels .* the model's inputs are",
        ),
        (lambda m, U, y: m.predict_one_step(U, y[:-1]), r"^y has \d+ samples but u has \d+"),
        (lambda m, U, y: m.simulate(U, y[:3], scaled=True, bound=-1.0), r"bound must be a number > 0"),
    ],
)
def test_bad_input_to_a_loaded_model_gives_one_error_and_loses_nothing(fitted_and_data, call, match):
    m, U, y, _ = fitted_and_data
    before = m.simulate(U, y[: m.max_lag]).y
    with pytest.raises(ValueError, match=match):
        call(m, U, y)
    np.testing.assert_array_equal(m.simulate(U, y[: m.max_lag]).y, before)  # the model is untouched
    by_name = {c: U[:, j] for j, c in enumerate(INPUTS)}
    np.testing.assert_array_equal(m.simulate(by_name, y[: m.max_lag]).y, before)  # channels by name work


def test_fit_shows_its_array_signature_to_help_and_ides():
    """``inspect.signature`` (what ``help()`` and IDEs read) of every pipeline's ``fit`` is the array form, not
    ``(train)``: the base class's own method for the polynomial pipelines (no ``__signature__`` set), the same
    signature for the RBF pipeline's wrapped ``fit``; and the keyword options it shows are the ones ``fit`` accepts."""
    import inspect

    from workbench.pipelines.arrays import ArrayPipeline
    from workbench.pipelines.classical import ClassicalPipeline
    from workbench.pipelines.cluster import ClusterPipeline
    from workbench.pipelines.rbf import RBFPipeline
    from workbench.pipelines.sem import SEMPipeline

    for cls in (ClassicalPipeline, ClusterPipeline, SEMPipeline, RBFPipeline):
        params = inspect.signature(cls.fit).parameters
        assert list(params) == ["self", "U", "y", "dt", "inputs", "output", "units", "scaling"], cls.__name__
        assert params["scaling"].default == "maxabs" and params["dt"].kind is inspect.Parameter.KEYWORD_ONLY
        assert "U : Dataset or array_like, shape (N, n_inputs)" in (cls.fit.__doc__ or "")
    for cls in (ClassicalPipeline, ClusterPipeline, SEMPipeline):
        assert not hasattr(cls.fit, "__signature__") and cls.fit is ArrayPipeline.fit, cls.__name__
