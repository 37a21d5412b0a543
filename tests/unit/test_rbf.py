"""Tests of the RBF-NARX baseline (workbench.pipelines.rbf): numbers, not only that code runs."""

from __future__ import annotations

import json
import logging
import math

import numpy as np
import pytest
import torch

from workbench.core.io import document_checksum
from workbench.core.results import SimulationResult
from workbench.data import Dataset
from workbench.narx.equilibria import companion_eigenvalues
from workbench.pipelines import rbf as rbf_mod
from workbench.pipelines.base import Fitted, ModelDescription, Pipeline
from workbench.pipelines.rbf import MODEL_KIND, RBFFitted, RBFPipeline, kmeans
from workbench.rbf.network import RBFNet
from workbench.rbf.parts import FreeRun, Network, OneStep, Runtime

DT = 0.01


def _smooth_noise(n: int, rng: np.random.Generator, width: int = 5) -> np.ndarray:
    w = rng.standard_normal(n + width)
    s = np.convolve(w, np.ones(width) / width, mode="valid")[:n]
    return s / np.max(np.abs(s))


def dynamic_dataset(n: int = 400, seed: int = 0, name: str = "dyn") -> Dataset:
    """y(k) = 0.6 y(k-1) + 0.5 tanh(2 u(k-1)) + 0.2 s(k-1), two inputs u (smooth noise), s = sign(u)."""
    rng = np.random.default_rng(seed)
    u = _smooth_noise(n, rng)
    s = np.sign(u)
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.6 * y[k - 1] + 0.5 * np.tanh(2 * u[k - 1]) + 0.2 * s[k - 1]
    return Dataset(name=name, t=np.arange(n) * DT, inputs={"u": u, "s": s}, output=y, output_name="y")


def rbf(**params: object) -> RBFPipeline:
    """An RBF pipeline with constructor parameters and part fields (``part__field``) set by name."""
    return RBFPipeline().set_params(**params)


SMALL = dict(
    network__n_centers=8,
    one_step__epochs=40,
    free_run__epochs=4,
    free_run__window=40,
    free_run__tbptt=20,
    stopping__patience=50,
    runtime__log_every=0,
    one_step__lr=0.02,
)


@pytest.fixture(scope="module")
def fitted() -> RBFFitted:
    return rbf(ylag=2, xlag=2, seed=3, **SMALL).fit(dynamic_dataset())


# ------------------------------------------------------------------ protocol and description
def test_protocols_and_description(fitted: RBFFitted) -> None:
    assert isinstance(RBFPipeline(), Pipeline)
    assert isinstance(fitted, Fitted)
    assert fitted.input_names == ("u", "s")
    assert fitted.max_lag == 2
    assert fitted.regressor_names() == ["y(k-1)", "y(k-2)", "u(k-1)", "u(k-2)", "s(k-1)", "s(k-2)"]
    d = fitted.describe()
    assert isinstance(d, ModelDescription) and d.kind == MODEL_KIND
    C, D = 8, 6
    assert d.n_parameters == 2 * C * D + C + 1 + D == fitted.n_parameters
    assert d.n_terms == C
    assert "8 Gaussian units" in d.text and "| " not in d.text
    assert "Du, Lam & Zhang" in d.markdown
    hist = fitted.loss_history_
    n_ep = fitted.training_.epochs_one_step + fitted.training_.epochs_free_run
    assert all(len(v) == n_ep for v in hist.values())
    assert set(np.unique(hist["phase"])) <= {0, 1}
    assert np.all(np.isfinite(hist["train"])) and np.all(hist["train"] >= 0)
    assert fitted.training_.success and fitted.fit_time_s_ > 0
    import json

    json.dumps(fitted.to_dict(include_parameters=True))  # JSON-able


def test_pipeline_init_stores_parameters_only_and_parts_check_themselves() -> None:
    p = RBFPipeline(ylag=0, name="", seed=-1)  # type: ignore[arg-type]
    assert p.ylag == 0 and p.name == "" and p.seed == -1  # checked in fit
    assert list(p.get_params(deep=False)) == [
        "name",
        "ylag",
        "xlag",
        "network",
        "one_step",
        "free_run",
        "stopping",
        "runtime",
        "seed",
    ]
    deep = RBFPipeline().get_params(deep=True)
    assert deep["network__n_centers"] == 40 and deep["free_run__epochs"] == 200 and deep["runtime__device"] == "cpu"
    with pytest.raises(ValueError, match="^n_centers must be"):
        Network(n_centers=-3)
    with pytest.raises(ValueError, match="^epochs must be"):
        OneStep(epochs="x")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="^device must be 'cpu', 'cuda' or 'auto', got 'nonsense'"):
        Runtime(device="nonsense")
    with pytest.raises(ValueError, match=r"^network__n_centers must be an integer >= 1, got 0"):
        RBFPipeline().set_params(network__n_centers=0)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['n_centers'\]"):
        RBFPipeline().set_params(n_centers=8)  # the flat name of earlier versions
    p = RBFPipeline().set_params(free_run__epochs=0, seed=4)
    assert p.free_run == FreeRun(epochs=0) and p.seed == 4 and RBFPipeline().free_run.epochs == 200


# ------------------------------------------------------------------ the network itself
def test_fits_known_static_nonlinearity() -> None:
    """y(k) = sin(pi u(k-1)) on u in [-1, 1]: RMSE on fresh data below 0.02 (amplitude 1)."""
    rng = np.random.default_rng(1)
    n = 600

    def ds(u: np.ndarray, name: str) -> Dataset:
        y = np.zeros_like(u)
        y[1:] = np.sin(np.pi * u[:-1])
        return Dataset(name=name, t=np.arange(u.size) * DT, inputs={"u": u}, output=y, output_name="y")

    train = ds(rng.uniform(-1, 1, n), "train")
    f = rbf(
        network__n_centers=12,
        one_step__epochs=150,
        free_run__epochs=0,
        one_step__lr=0.02,
        runtime__log_every=0,
        stopping__patience=200,
        network__width_init=1.0,
        network__linear=False,
    ).fit(train)
    test = ds(np.linspace(-0.95, 0.95, 300), "test")
    yh = f.predict_one_step(test)
    rmse = float(np.sqrt(np.mean((yh[1:] - test.output[1:]) ** 2)))
    assert rmse < 0.02, rmse


def _numpy_forward(f: RBFFitted, X: np.ndarray) -> np.ndarray:
    """Independent forward pass from the state dict: y = μ_y + σ_y (Σ a_i exp(-||(z-c_i)/w_i||²) + zᵀβ + b)."""
    sd = {k: v.numpy() for k, v in f.state_dict().items()}
    d = f.to_dict()
    z = (X - np.array(d["x_mean"])) / np.array(d["x_std"])
    c, w = sd["centers"], np.exp(sd["log_width"])
    out = np.zeros(X.shape[0])
    for r in range(X.shape[0]):
        acc = 0.0
        for i in range(c.shape[0]):
            acc += sd["weight"][i] * math.exp(-float(np.sum(((z[r] - c[i]) / w[i]) ** 2)))
        acc += float(z[r] @ sd["linear"]) + float(sd["bias"])
        out[r] = d["y_mean"] + d["y_std"] * acc
    return out


def test_one_step_equals_hand_written_forward(fitted: RBFFitted) -> None:
    ds = dynamic_dataset(120, seed=9)
    y, u, s = ds.output, ds.inputs["u"], ds.inputs["s"]
    X = np.array([[y[k - 1], y[k - 2], u[k - 1], u[k - 2], s[k - 1], s[k - 2]] for k in range(2, len(ds))])
    yh = fitted.predict_one_step(ds)
    np.testing.assert_array_equal(yh[:2], y[:2])
    np.testing.assert_allclose(yh[2:], _numpy_forward(fitted, X), rtol=0, atol=1e-12)


def test_simulate_equals_loop_over_one_step_map(fitted: RBFFitted) -> None:
    ds = dynamic_dataset(200, seed=5)
    u, s = ds.inputs["u"], ds.inputs["s"]
    y = np.zeros(len(ds))
    y[:2] = ds.output[:2]
    for k in range(2, len(ds)):
        y[k] = fitted.one_step(np.array([[y[k - 1], y[k - 2], u[k - 1], u[k - 2], s[k - 1], s[k - 2]]]))[0]
    r = fitted.simulate(ds)
    assert isinstance(r, SimulationResult) and not r.diverged and r.diverged_at is None
    np.testing.assert_allclose(r.y, y, rtol=0, atol=1e-12)
    # batched free run: each row equals its own single run
    ds2 = dynamic_dataset(200, seed=6)
    U = np.stack([ds.input_matrix, ds2.input_matrix])
    Y0 = np.stack([ds.output[:2], ds2.output[:2]])
    yb, div = fitted.simulate_batch(U, Y0)
    assert div.tolist() == [-1, -1]
    np.testing.assert_allclose(yb[0], r.y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(yb[1], fitted.simulate(ds2).y, rtol=0, atol=1e-12)
    # free-run quality on the true system (it is learnable): RRSE well below 1
    ys = fitted.simulate(ds2).y
    rrse = np.sqrt(np.sum((ys[2:] - ds2.output[2:]) ** 2) / np.sum((ds2.output[2:] - ds2.output[2:].mean()) ** 2))
    assert rrse < 0.3, rrse


def test_divergence_is_flagged_not_raised(fitted: RBFFitted) -> None:
    d = fitted.to_dict(include_parameters=True)
    lin = np.array(d["parameters"]["linear"])
    lin[0] = 3.0 * d["x_std"][0] / d["y_std"]  # ∂y(k)/∂y(k-1) = 3: explosive
    lin[1] = 0.0
    d["parameters"]["linear"] = lin.tolist()
    bad = RBFFitted.from_dict(d)
    ds = dynamic_dataset(2000, seed=2)
    r = bad.simulate(ds, bound=1e3)
    assert r.diverged and r.diverged_at is not None and 2 < r.diverged_at < 2000
    assert np.all(np.isnan(r.y[r.diverged_at :])) and np.all(np.abs(r.y[: r.diverged_at]) <= 1e3)
    assert "diverged" in r.message


# ------------------------------------------------------------------ reproducibility, persistence
def test_same_seed_identical_different_seed_differs() -> None:
    ds = dynamic_dataset(300)
    kw = dict(SMALL, one_step__epochs=10, free_run__epochs=2)
    a = rbf(seed=11, **kw).fit(ds)
    b = rbf(seed=11, **kw).fit(ds)
    c = rbf(seed=12, **kw).fit(ds)
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert sa.keys() == sb.keys()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    np.testing.assert_array_equal(a.simulate(ds).y, b.simulate(ds).y)
    for k in a.loss_history_:
        np.testing.assert_array_equal(a.loss_history_[k], b.loss_history_[k])
    assert not torch.equal(sa["centers"], sc["centers"])
    assert not np.array_equal(a.simulate(ds).y, c.simulate(ds).y)


def test_fit_leaves_global_torch_state_alone() -> None:
    torch.manual_seed(1234)
    expected = torch.rand(3)
    torch.manual_seed(1234)
    before_det = torch.are_deterministic_algorithms_enabled()
    rbf(seed=0, **dict(SMALL, one_step__epochs=2, free_run__epochs=1)).fit(dynamic_dataset(200))
    assert torch.are_deterministic_algorithms_enabled() == before_det
    assert torch.equal(torch.rand(3), expected)


def test_save_load_round_trip(fitted: RBFFitted, tmp_path) -> None:
    (pj,) = fitted.save(tmp_path / "m")  # one file: the document with the weights embedded
    assert pj.name == "m.json" and sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]
    g = RBFFitted.load(tmp_path / "m")
    ds = dynamic_dataset(150, seed=4)
    np.testing.assert_array_equal(g.simulate(ds).y, fitted.simulate(ds).y)
    np.testing.assert_array_equal(g.predict_one_step(ds), fitted.predict_one_step(ds))
    assert g.to_dict() == fitted.to_dict()
    assert g.describe().n_parameters == fitted.describe().n_parameters
    for k in fitted.loss_history_:
        np.testing.assert_array_equal(g.loss_history_[k], fitted.loss_history_[k])
    d = fitted.to_dict(include_parameters=True)
    with pytest.raises(ValueError, match="kind"):
        RBFFitted.from_dict({**d, "kind": "PolynomialNARX"})
    with pytest.raises(ValueError, match="version"):
        RBFFitted.from_dict({**d, "version": 99})


def test_hyper_records_the_parts_nested_and_a_flat_hyper_of_earlier_files_still_loads(fitted, tmp_path) -> None:
    hyper = fitted.to_dict()["hyper"]
    assert set(hyper) == {"name", "ylag", "xlag", "network", "one_step", "free_run", "stopping", "runtime", "seed"}
    assert hyper["network"]["n_centers"] == 8 and hyper["free_run"]["epochs"] == 4
    assert hyper["runtime"]["device"] == "cpu" and hyper["xlag"] == 2
    (pj,) = fitted.save(tmp_path / "m")
    d = json.loads(pj.read_text())
    flat = {"name": "rbf", "ylag": 2, "xlag": 2, "n_centers": 8, "epochs": 40, "free_run_epochs": 4, "device": "cpu"}
    d["hyper"] = flat  # the layout before the parts
    del d["checksum"]
    d["checksum"] = document_checksum(d)
    pj.write_text(json.dumps(d))
    old = RBFFitted.load(pj)
    assert old.hyper == flat
    ds = dynamic_dataset(150, seed=4)
    np.testing.assert_array_equal(old.simulate(ds).y, fitted.simulate(ds).y)


# ------------------------------------------------------------------ equilibria
@pytest.mark.parametrize("phi", [-1.0, 1.0])
def test_equilibria_are_fixed_points_with_consistent_stability(fitted: RBFFitted, phi: float) -> None:
    u_bar = {"u": 0.3 * phi, "s": phi}
    eqs = fitted.equilibria(u_bar)
    assert eqs, "the fitted stable system has an equilibrium in the bracket"
    for e in eqs:
        F = fitted.static_map(np.array([e.y]), u_bar)[0]
        assert abs(F - e.y) < 1e-9
        # finite-difference lag gradient agrees with autograd; stability from it
        h = 1e-6
        x0 = np.array([e.y, e.y, u_bar["u"], u_bar["u"], phi, phi])
        fd = []
        for i in range(2):
            xp, xm = x0.copy(), x0.copy()
            xp[i] += h
            xm[i] -= h
            fd.append((fitted.one_step(xp[None])[0] - fitted.one_step(xm[None])[0]) / (2 * h))
        np.testing.assert_allclose(fitted.lag_gradient(e.y, u_bar), fd, rtol=1e-6, atol=1e-8)
        stable_fd = bool(np.all(np.abs(companion_eigenvalues(fd)) < 1.0))
        assert e.stable == stable_fd
        assert e.u == (0.3 * phi, phi)
    # sequence form gives the same answer
    assert [e.y for e in fitted.equilibria([0.3 * phi, phi])] == [e.y for e in eqs]


def test_equilibria_in_physical_units_are_fixed_points_of_the_physical_map(fitted: RBFFitted, monkeypatch) -> None:
    """With scales (u: 2, s: 1, y: 5) the physical equilibria are the model-unit ones times the scales, and
    F(ȳ/5, ū/2)·5 = ȳ holds for each (``scaled=False``); a physical bracket is converted too."""
    from workbench.core.scales import ChannelScales

    monkeypatch.setattr(fitted, "scales", ChannelScales(("u", "s"), "y", (2.0, 1.0), 5.0, "maxabs"))
    model_units = fitted.equilibria({"u": 0.3, "s": 1.0})
    physical = fitted.equilibria({"u": 0.6, "s": 1.0}, scaled=False)
    assert [e.y for e in physical] == pytest.approx([5.0 * e.y for e in model_units], rel=1e-12)
    assert [e.stable for e in physical] == [e.stable for e in model_units]
    for e in physical:
        assert e.u == pytest.approx((0.6, 1.0))
        assert fitted.static_map(np.array([e.y / 5.0]), {"u": 0.3, "s": 1.0})[0] * 5.0 == pytest.approx(e.y, abs=1e-8)
    assert fitted.equilibria({"u": 0.6, "s": 1.0}, scaled=False, bracket=(250.0, 300.0)) == []


def test_equilibria_bad_inputs(fitted: RBFFitted) -> None:
    with pytest.raises(ValueError, match="missing"):
        fitted.equilibria({"u": 0.1})
    with pytest.raises(ValueError, match="expected 2"):
        fitted.equilibria([0.1])
    with pytest.raises(ValueError, match="finite"):
        fitted.equilibria([np.nan, 1.0])
    assert fitted.equilibria({"u": 0.0, "s": 1.0}, bracket=(50.0, 60.0)) == []


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "kw,match",
    [
        ({"network__n_centers": 0}, "n_centers"),
        ({"network__n_centers": -2}, "n_centers"),
        ({"one_step__epochs": 0}, "epochs"),
        ({"one_step__epochs": -1}, "epochs"),
        ({"one_step__lr": 0.0}, "lr"),
        ({"network__width_init": -1.0}, "width_init"),
        ({"stopping__validation_fraction": 1.0}, "validation_fraction"),
        ({"ylag": 0}, "ylag"),
        ({"free_run__tbptt": 0}, "tbptt"),
        ({"runtime__device": "tpu"}, "device"),
        ({"network__n_centers": 10_000}, "n_centers"),
    ],
)
def test_bad_hyper_parameters(kw, match) -> None:
    with pytest.raises(ValueError, match=match):
        rbf(**{**SMALL, **kw}).fit(dynamic_dataset(200))


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present")
def test_cuda_without_gpu_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="no CUDA GPU"):
        rbf(runtime__device="cuda", **SMALL).fit(dynamic_dataset(200))
    assert rbf_mod.resolve_device("auto") == torch.device("cpu")


def test_empty_training_window() -> None:
    ds = dynamic_dataset(6)
    with pytest.raises(ValueError, match="empty training window"):
        rbf(**{**SMALL, "ylag": 3, "network__n_centers": 1, "stopping__validation_fraction": 0.5}).fit(ds)


@pytest.mark.parametrize("column", ["y", "u"])
def test_nan_in_training_data_names_column_and_row(column: str) -> None:
    ds = dynamic_dataset(200)
    if column == "y":
        y = ds.output.copy()
        y[17] = np.nan
        ds = ds.replace(output=y)
    else:
        u = ds.inputs["u"].copy()
        u[17] = np.nan
        ds = ds.replace(inputs={"u": u, "s": ds.inputs["s"]})
    with pytest.raises(ValueError, match=rf"'{column}'.*row 17"):
        rbf(**SMALL).fit(ds)


def test_diverging_loss_stops_and_keeps_best(monkeypatch) -> None:
    """The network's one-step output turns NaN after 60 evaluations (a diverged update): training stops there
    and keeps the best parameters, which simulate finitely."""
    calls = {"n": 0}
    real = RBFNet.forward

    def flaky(self, z):
        calls["n"] += 1
        out = real(self, z)
        return out * float("nan") if calls["n"] > 60 else out

    monkeypatch.setattr(RBFNet, "forward", flaky)
    f = rbf(**SMALL).fit(dynamic_dataset(300))
    assert not f.training_.success
    assert "diverged" in f.training_.message and "kept the best parameters" in f.training_.message
    assert all(torch.isfinite(v).all() for v in f.state_dict().values())
    assert f.training_.best_epoch >= 1
    monkeypatch.setattr(RBFNet, "forward", real)
    r = f.simulate(dynamic_dataset(100, seed=3))
    assert not r.diverged and np.all(np.isfinite(r.y))


def test_simulate_needs_the_model_channels(fitted: RBFFitted) -> None:
    ds = dynamic_dataset(50)
    other = Dataset(name="o", t=ds.t, inputs={"u": ds.inputs["u"]}, output=ds.output, output_name="y")
    with pytest.raises(ValueError, match="lacks input"):
        fitted.simulate(other)


def test_progress_is_logged(caplog) -> None:
    with caplog.at_level(logging.INFO, logger="workbench.rbf"):
        rbf(**{**SMALL, "one_step__epochs": 6, "free_run__epochs": 0, "runtime__log_every": 3}).fit(
            dynamic_dataset(200)
        )
    lines = [r.getMessage() for r in caplog.records if r.name == "workbench.rbf"]
    assert [m.split(" (")[0] for m in lines if m.startswith("rbf epoch")] == ["rbf epoch 3", "rbf epoch 6"]
    assert any("held-out loss" in m for m in lines)


def test_kmeans_is_deterministic_and_finds_clusters() -> None:
    rng = np.random.default_rng(0)
    true = np.array([[0.0, 0.0], [5.0, 5.0], [-5.0, 5.0]])
    X = np.concatenate([c + 0.1 * rng.standard_normal((50, 2)) for c in true])
    a, b = kmeans(X, 3, seed=4), kmeans(X, 3, seed=4)
    np.testing.assert_array_equal(a, b)
    found = a[np.lexsort(a.T[::-1])]
    np.testing.assert_allclose(found, true[np.lexsort(true.T[::-1])], atol=0.05)
    with pytest.raises(ValueError, match="n_centers"):
        kmeans(X, 0)


def test_equation_prints_the_networks_form_with_its_output_statistics_in_physical_units(tmp_path) -> None:
    """``equation()`` exists for the RBF as for every fitted model (the README lists it): μ and σ are the
    identification output's mean and standard deviation in physical units (scale × normalised), the regressors
    are named and the sizes are the network's; it survives a save/load round trip."""
    U = np.column_stack(
        [_smooth_noise(400, np.random.default_rng(1)), np.sign(_smooth_noise(400, np.random.default_rng(1)))]
    )
    y = 40.0 * dynamic_dataset().output
    f = rbf(ylag=2, xlag=2, seed=3, **SMALL).fit(U, y, inputs=["u", "s"], output="F", units={"F": "N"})
    text = f.equation()
    mu_text, sigma_text = text.split(" = ", 1)[1].replace(" [N]", "").split(" + ")[:2]
    mu, sigma = float(mu_text), float(sigma_text.split("·")[0])
    scale = f.scales.scale_of("F")
    assert mu == pytest.approx(f.y_mean * scale, rel=1e-3) and sigma == pytest.approx(f.y_std * scale, rel=1e-3)
    assert "[F(k-1), F(k-2), u(k-1), u(k-2), s(k-1), s(k-2)]" in text and f"{f.n_parameters} parameters" in text
    assert "Σ_{i=1..8}" in text and " + lᵀz" in text
    scaled = f.equation(scaled=True)
    assert scaled.startswith(f"F(k) = {f.y_mean:.4g} + ") and "[N]" not in scaled
    assert r"\sum_{i=1}^{8}" in f.equation(latex=True)
    (path,) = f.save(tmp_path / "rbf.json")
    assert RBFFitted.load(path).equation() == text
