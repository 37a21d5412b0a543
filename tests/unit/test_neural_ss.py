"""The neural state-space model (workbench.neural, pipeline neural_ss): exact linear recovery, the encoder's state,
gradients of the truncated-simulation loss, persistence, predictions, equilibria, and a tiny training run."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import workbench  # noqa: E402
from workbench.neural.fitted import NeuralSSFitted  # noqa: E402
from workbench.neural.network import DTYPE, Encoder, StateSpaceNet  # noqa: E402
from workbench.neural.training import (  # noqa: E402
    TrainingSettings,
    initial_model,
    periodic_mean,
    prepare,
    simulation_loss,
    subsections,
)
from workbench.pipelines.neural_ss import LinearInit, Networks, NeuralSSPipeline, SimulationTraining  # noqa: E402
from workbench.rbf.adam import Adam  # noqa: E402

#: a known second-order system: x(k+1) = A x + B u, y = C x + D u (poles 0.6 ± 0.5j, |p| = 0.78)
A0 = np.array([[1.2, -0.61], [1.0, 0.0]])
B0 = np.array([[1.0], [0.0]])
C0 = np.array([[0.5, 0.3]])
D0 = np.array([[0.2]])


def linear_record(n: int = 2000, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u (n, 1) with a nonzero mean, y (n,), true states x (n, 2)) of the known system from rest."""
    u = 0.7 + np.random.default_rng(seed).standard_normal((n, 1))
    x = np.zeros((n, 2))
    for k in range(n - 1):
        x[k + 1] = A0 @ x[k] + B0 @ u[k]
    return u, (x @ C0.T + u @ D0.T)[:, 0], x


def nonlinear_record(n: int = 3000, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A second-order system with a cubic stiffness and a saturating output (u (n, 1), y (n,))."""
    u = np.random.default_rng(seed).standard_normal((n, 1))
    x1 = x2 = 0.0
    y = np.zeros(n)
    for k in range(n):
        y[k] = x1 + 0.3 * np.tanh(2.0 * x1)
        x1, x2 = 1.4 * x1 - 0.6 * x2 + 0.4 * u[k, 0] - 0.15 * x1**3, x1
    return u, y


#: (f's, h's) activations the network tests run with: the default of each, both relu, and the damper's mix
ACTIVATION_PAIRS = [("tanh", "tanh"), ("relu", "relu"), ("tanh", "relu")]


def settings(**kw) -> TrainingSettings:
    base = dict(
        orders=(2,), oe_max_nfev=50, hidden=0, na=2, nb=2, encoder_hidden=0, activation_f="tanh", activation_h="tanh", horizon=20, batch_size=16,
        batches_per_epoch=5, epochs=2, lr=1e-3, lr_final=1e-5, clip=1.0, patience=5, validation_fraction=0.2,
        time_budget_s=None, seed=0, device=torch.device("cpu"),
    )  # fmt: skip
    return TrainingSettings(**{**base, **kw})


def fitted_from(net: StateSpaceNet, enc: Encoder, rec) -> NeuralSSFitted:
    return NeuralSSFitted(net=net, encoder=enc, scaler=rec.scaler, input_names=["u"], output_name="y", y_range=(0, 1))


def test_linear_system_is_recovered_exactly_by_the_linear_part_and_the_encoder():
    u, y, _ = linear_record()
    rec = prepare(y, u, settings())
    net, enc, lin, _ = initial_model(rec, settings())
    assert lin.order == 2 and net.f.hidden == 0 and net.h.hidden == 0
    sc = rec.scaler  # the model's map in physical units: Markov parameters C A^k B σ_u/σ_y ... back to the data's
    A, B, C, D = (p.detach().numpy() for p in (net.A, net.B, net.C, net.D))
    markov = [D[0, 0]] + [(C @ np.linalg.matrix_power(A, k) @ B)[0, 0] for k in range(10)]
    true = [D0[0, 0]] + [(C0 @ np.linalg.matrix_power(A0, k) @ B0)[0, 0] for k in range(10)]
    np.testing.assert_allclose(np.array(markov) * sc.y_std / sc.u_std[0], true, rtol=0, atol=1e-8)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(np.linalg.eigvals(A0)), atol=1e-8)
    sim = fitted_from(net, enc, rec).simulate(u, y[:2]).y  # started by the encoder from y(0..1), u(0..1)
    np.testing.assert_allclose(sim[500:], y[500:], rtol=0, atol=1e-8 * np.std(y))


def test_encoder_trained_on_a_linear_system_reproduces_its_state():
    u, y, x_true = linear_record(3000)
    s = settings(na=3, nb=3)
    rec = prepare(y, u, s)
    net, _, _, _ = initial_model(rec, s)
    for p in net.parameters():
        p.requires_grad_(False)
    torch.manual_seed(0)
    enc = Encoder(3, 3, 1, 2, hidden=0)  # zero linear map: it must learn the state from the output error alone
    opt, gen = Adam(enc.parameters(), lr=0.05), torch.Generator().manual_seed(0)
    for i in range(300):
        opt.lr = 0.05 * (1.0 - i / 300) + 1e-4  # decaying: Adam's steps settle
        starts = torch.randint(3, rec.split - 10, (16,), generator=gen)
        loss = simulation_loss(net, enc, subsections(rec, starts, 3, 10))
        opt.zero_grad()
        loss.backward()
        opt.step()
    k = np.arange(600, 2400)
    idx = k[:, None] + np.arange(-3, 0)[None, :]
    with torch.no_grad():
        x_hat = enc(rec.y[idx], rec.u[idx]).numpy()
    # the model's state basis is its own: the true state must be an affine image of the encoded one
    M = np.column_stack([x_hat, np.ones(len(k))])
    fit = M @ np.linalg.lstsq(M, x_true[k], rcond=None)[0]
    assert np.sqrt(np.mean((fit - x_true[k]) ** 2)) < 1e-3 * np.std(x_true)


def _flat_loss(net: StateSpaceNet, enc: Encoder, parts, theta: torch.Tensor) -> torch.Tensor:
    params = [*net.parameters(), *enc.parameters()]
    sizes = [p.numel() for p in params]
    for p, chunk in zip(params, torch.split(theta, sizes)):
        p.data.copy_(chunk.view_as(p))
    return simulation_loss(net, enc, parts)


@pytest.mark.parametrize("act_f, act_h", ACTIVATION_PAIRS)
def test_truncated_simulation_loss_gradient_equals_finite_differences(act_f, act_h):
    torch.manual_seed(3)
    u, y = nonlinear_record(400)
    rec = prepare(y, u, settings())
    acts = {"activation_f": act_f, "activation_h": act_h}
    net = StateSpaceNet(torch.eye(2) * 0.5, torch.ones(2, 1), torch.ones(1, 2), torch.zeros(1, 1), 3, **acts)
    enc = Encoder(2, 2, 1, 2, hidden=2)
    with torch.no_grad():  # nonzero residual output layers, so every parameter has a gradient
        for m in (net.f.outer, net.h.outer, enc.residual.outer):
            m.weight.normal_(0.0, 0.5)
    parts = subsections(rec, torch.tensor([5, 40, 120, 250]), 2, 15)
    loss = simulation_loss(net, enc, parts)
    params = [*net.parameters(), *enc.parameters()]
    grad = torch.cat([g.reshape(-1) for g in torch.autograd.grad(loss, params)])
    theta = torch.cat([p.detach().reshape(-1) for p in params]).clone()
    eps, fd = 1e-6, torch.empty_like(theta)
    with torch.no_grad():
        for i in range(theta.numel()):
            e = torch.zeros_like(theta)
            e[i] = eps
            fd[i] = (_flat_loss(net, enc, parts, theta + e) - _flat_loss(net, enc, parts, theta - e)) / (2 * eps)
    # A, B, C, D, b_x, b_y; f: 3 -> 3 -> 2, h: 3 -> 3 -> 1 (output layers without bias); encoder: linear 4 -> 2, residual 4 -> 2 -> 2
    assert theta.numel() == (4 + 2 + 2 + 1 + 2 + 1) + (12 + 6) + (12 + 3) + 10 + (10 + 4)
    np.testing.assert_allclose(grad.numpy(), fd.numpy(), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("act_f, act_h", ACTIVATION_PAIRS)
def test_rollout_equals_the_reference_step_map(act_f, act_h):
    torch.manual_seed(0)
    acts = {"activation_f": act_f, "activation_h": act_h}
    net = StateSpaceNet(torch.eye(3) * 0.3, torch.randn(3, 2), torch.randn(1, 3), torch.randn(1, 2), 5, **acts)
    with torch.no_grad():
        net.f.outer.weight.normal_()
        net.h.outer.weight.normal_()
    x0, u = torch.randn(4, 3, dtype=DTYPE), torch.randn(4, 30, 2, dtype=DTYPE)
    with torch.no_grad():
        y, xT = net.rollout(x0, u)
        x, ys = x0, []
        for k in range(30):
            x, yk = net.step(x, u[:, k])
            ys.append(yk)
    np.testing.assert_allclose(y.numpy(), torch.stack(ys, 1).numpy(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(xT.numpy(), x.numpy(), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "hidden, act_f, act_h",
    [(5, "tanh", "tanh"), (0, "tanh", "tanh"), (5, "relu", "relu"), (5, "tanh", "relu"), (5, "relu", "tanh")],
)
def test_compiled_rollout_equals_the_torch_loop_with_its_gradients(hidden, act_f, act_h):
    torch.manual_seed(1)
    acts = {"activation_f": act_f, "activation_h": act_h}
    net = StateSpaceNet(torch.eye(3) * 0.8, torch.randn(3, 2), torch.randn(1, 3), torch.randn(1, 2), hidden, **acts)
    if hidden:
        with torch.no_grad():
            net.f.outer.weight.normal_(0.0, 0.3)
            net.h.outer.weight.normal_(0.0, 0.3)
    x0, u = torch.randn(6, 3, dtype=DTYPE, requires_grad=True), torch.randn(6, 40, 2, dtype=DTYPE)
    params = [x0, *net.parameters()]
    out = []
    for run in (net.rollout, net.rollout_torch):
        y, xT = run(x0, u)
        loss = torch.sum(torch.sin(y)) + torch.sum(xT**2)  # both outputs carry a gradient
        out.append([y.detach(), xT.detach(), *torch.autograd.grad(loss, params)])
    for a, b in zip(*out):
        np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=1e-11, atol=1e-12 * float(b.abs().max()))
    with torch.no_grad():  # without autograd: the kernel that saves nothing
        np.testing.assert_allclose(net.rollout(x0, u)[0].numpy(), out[1][0].numpy(), rtol=1e-12, atol=1e-13)


def _kernel_outputs(codes, pre, pre_h, x0, lin_x, w1x, w2, gy, gxT):
    """(y, xT) of the compiled forward kernel and the gradients (g_pre_h, g_x0, g_w1x) of Σ gy·y + Σ gxT·xT
    from its backward kernel."""
    from workbench.neural import _rollout

    (nb, T, m), (nx, H) = pre.shape, w1x.shape
    y, xT, X, Act = np.empty((nb, T)), np.empty((nb, nx)), np.empty((nb, T, nx)), np.empty((nb, T, H))
    _rollout.forward(codes, pre, pre_h, x0, lin_x, w1x, w2, y, xT, X, Act)
    g = [np.empty((nb, T, m)), np.empty((nb, T, H)), np.empty((nb, nx)), np.zeros((nx, m)), np.zeros((nx, H))]
    g.append(np.zeros((H, m)))
    _rollout.backward(codes, gy, gxT, X, Act, lin_x, w1x, w2, *g)
    return y, xT, g[1], g[2], g[4]


def test_the_kernels_give_each_unit_its_own_activation_in_any_order():
    """Units in runs of tanh and relu (codes 0 1 1 0 1 0 0, not f's block then h's): the forward kernel equals
    a NumPy recursion with each unit's activation and the backward kernel's gradients equal central
    differences of the loss Σ gy·y + Σ gxT·xT."""
    from workbench.neural.activations import ACTIVATIONS, value

    rng = np.random.default_rng(3)
    codes = np.array([0, 1, 1, 0, 1, 0, 0], dtype=np.int64)
    nb, T, nx, H = 3, 12, 2, codes.size
    pre, pre_h = rng.standard_normal((nb, T, nx + 1)), rng.standard_normal((nb, T, H))
    x0, lin_x = rng.standard_normal((nb, nx)), 0.4 * rng.standard_normal((nx, nx + 1))
    w1x, w2 = rng.standard_normal((nx, H)), 0.3 * rng.standard_normal((H, nx + 1))
    gy, gxT = rng.standard_normal((nb, T)), rng.standard_normal((nb, nx))

    def recursion(pre_h, x0, w1x):
        x, ys = x0.copy(), []
        for k in range(T):
            s = pre_h[:, k] + x @ w1x
            a = np.stack([value(ACTIVATIONS[c], s[:, j]) for j, c in enumerate(codes)], axis=1)
            out = pre[:, k] + x @ lin_x + a @ w2
            x = out[:, :nx]
            ys.append(out[:, nx])
        return np.stack(ys, axis=1), x

    y, xT, g_pre_h, g_x0, g_w1x = _kernel_outputs(codes, pre, pre_h, x0, lin_x, w1x, w2, gy, gxT)
    y_ref, xT_ref = recursion(pre_h, x0, w1x)
    np.testing.assert_allclose(y, y_ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(xT, xT_ref, rtol=1e-13, atol=1e-13)

    def loss(pre_h, x0, w1x):
        y, xT = recursion(pre_h, x0, w1x)
        return float(np.sum(gy * y) + np.sum(gxT * xT))

    eps = 1e-6
    for grad, arg in ((g_pre_h, 0), (g_x0, 1), (g_w1x, 2)):
        args = [pre_h, x0, w1x]
        fd = np.empty_like(grad)
        for idx in np.ndindex(grad.shape):
            plus, minus = [a.copy() for a in args], [a.copy() for a in args]
            plus[arg][idx] += eps
            minus[arg][idx] -= eps
            fd[idx] = (loss(*plus) - loss(*minus)) / (2 * eps)
        np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-8)


def test_periodic_mean_is_the_mean_of_the_periods_extended_circularly():
    rng = np.random.default_rng(4)
    P, L, T = 50, 4, 7
    base_y, base_u = rng.standard_normal(P), rng.standard_normal((P, 2))
    noise = 0.1 * rng.standard_normal(3 * P + 20)  # three whole periods and a partial one
    y = np.concatenate([np.tile(base_y, 3), base_y[:20]]) + noise
    U = np.concatenate([np.tile(base_u, (3, 1)), base_u[:20]])
    ym, Um = periodic_mean(y, U, P, L, T)
    mean = (y[:P] + y[P : 2 * P] + y[2 * P : 3 * P]) / 3.0
    assert ym.shape == (L + P + T - 1,) and Um.shape == (L + P + T - 1, 2)
    np.testing.assert_allclose(ym[L : L + P], mean, rtol=1e-15)
    np.testing.assert_allclose(ym[:L], mean[-L:], rtol=1e-15)  # the window before the first sample: the period's end
    np.testing.assert_allclose(ym[L + P :], mean[: T - 1], rtol=1e-15)
    np.testing.assert_allclose(Um[L : L + P], base_u, rtol=1e-14)
    with pytest.raises(ValueError, match="average_period=60"):
        periodic_mean(y[:50], U[:50], 60, L, T)


def test_averaged_record_trains_on_the_mean_period_and_holds_out_the_tail_as_recorded():
    P, s = 100, settings(average_period=100, validation_fraction=0.25)
    u1, y1 = nonlinear_record(P)
    u, y = np.tile(u1, (4, 1)), np.tile(y1, 4) + 0.01 * np.random.default_rng(0).standard_normal(4 * P)
    rec = prepare(y, u, s)
    L, T = 2, s.horizon
    assert rec.split == L + P + T - 1 and len(rec.y) == rec.split + P
    train = rec.scaler.output_values(rec.y[L : L + P].numpy())
    np.testing.assert_allclose(train, y[: 3 * P].reshape(3, P).mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(rec.scaler.output_values(rec.y[rec.split :].numpy()), y[3 * P :], rtol=1e-12)
    # the P subsection starts L .. L + P - 1 read P + T - 1 distinct phases of the mean period: every sample
    starts = torch.arange(L, rec.split - T + 1)
    assert len(starts) == P
    fitted = NeuralSSPipeline(**{**TINY, "training": SimulationTraining(epochs=1, average_period=P)}).fit(
        u, y, scaling="none"
    )
    assert fitted.training_.success and fitted.y_range[1] <= y.max()
    assert "trained on the mean of the training record's periods of 100 samples" in fitted.describe().text


def test_cpu_time_budget_stops_training_before_an_epoch_that_would_pass_it():
    u, y = nonlinear_record()
    pipe = NeuralSSPipeline(**TINY).set_params(training__cpu_budget_s=1e-6, training__patience=100)
    fitted = pipe.fit(u, y, scaling="none")
    tr = fitted.training_
    assert tr.stopped_early and tr.epochs_free_run == 1 and "CPU-time budget 1e-06 s" in tr.message
    assert tr.cpu_time_s is not None and 0.0 < tr.cpu_time_s
    with pytest.raises(ValueError, match="^cpu_budget_s must be"):
        SimulationTraining(cpu_budget_s=0.0)


def test_cpu_time_budget_is_kept_with_the_mean_epoch(monkeypatch):
    """A CPU clock that advances 1 s per reading (one reading at the start, one after each epoch): with a budget of
    3.5 s the fit stops after epoch 3 (spent 3 s; a fourth epoch of ~1 s would pass 3.5), not after epoch 4."""
    import types

    from workbench.neural import training as training_module

    ticks = iter(range(1000))
    fake = types.SimpleNamespace(perf_counter=time.perf_counter, process_time=lambda: float(next(ticks)))
    monkeypatch.setattr(training_module, "time", fake)
    u, y = nonlinear_record()
    pipe = NeuralSSPipeline(**TINY).set_params(training__cpu_budget_s=3.5, training__patience=100)
    tr = pipe.fit(u, y, scaling="none").training_
    assert tr.stopped_early and tr.epochs_free_run == 3
    assert "CPU-time budget 3.5 s (another epoch of ~1 s would pass it): stopped after epoch 3" in tr.message
    with pytest.raises(ValueError, match="^average_period must be"):
        SimulationTraining(average_period=-1)


TINY = dict(
    linear=LinearInit(orders=(2,)),
    networks=Networks(hidden=8, na=4, nb=4, encoder_hidden=4),
    training=SimulationTraining(horizon=30, batch_size=32, batches_per_epoch=20, epochs=8, lr=5e-3, patience=8),
)


@pytest.fixture(scope="module")
def tiny():
    u, y = nonlinear_record()
    return NeuralSSPipeline(**TINY).fit(u, y, scaling="none"), u, y


def test_tiny_training_beats_its_linear_initialisation(tiny):
    fitted, u, y = tiny
    assert fitted.training_.success and fitted.training_.epochs_free_run >= 1
    assert fitted.training_.best_heldout < 0.5 * fitted.linear["heldout_mse"]
    assert fitted.n_parameters == 4 + 2 + 2 + 1 + 2 + 1 + (3 * 8 + 8) + 8 * 2 + (3 * 8 + 8) + 8
    assert fitted.n_encoder_parameters == (8 * 2 + 2) + (8 * 4 + 4) + 4 * 2


def test_save_load_simulates_bit_for_bit_and_refuses_an_edited_file(tiny, tmp_path):
    fitted, u, y = tiny
    path = workbench.save_model(fitted, tmp_path / "nss.json")
    back = workbench.load_model(path)
    assert isinstance(back, NeuralSSFitted) and repr(back) == repr(fitted)
    np.testing.assert_array_equal(back.simulate(u, y[:4]).y, fitted.simulate(u, y[:4]).y)
    np.testing.assert_array_equal(back.predict(u, 5, y=y), fitted.predict(u, 5, y=y))
    doc = json.loads(path.read_text())
    doc["parameters"]["model"]["A"][0][0] += 1e-12
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="checksum"):
        workbench.load_model(path)


def test_a_relu_output_map_saves_and_loads_bit_for_bit_and_a_file_names_its_activations(tmp_path):
    from workbench.core.io import with_checksum

    u, y = nonlinear_record(600)
    rec = prepare(y, u, settings(hidden=6, activation_h="relu"))
    net, enc, _, _ = initial_model(rec, settings(hidden=6, activation_h="relu"))
    with torch.no_grad():
        for m in (net.f.outer, net.h.outer):
            m.weight.normal_(0.0, 0.3, generator=torch.Generator().manual_seed(2))
    fitted = fitted_from(net, enc, rec)
    assert net.activations == ("tanh", "relu") and "6 tanh units in f and 6 relu in h" in fitted.describe().text
    path = workbench.save_model(fitted, tmp_path / "relu.json")
    back = workbench.load_model(path)
    assert back.net.activations == ("tanh", "relu")
    np.testing.assert_array_equal(back.simulate(u, y[:2]).y, fitted.simulate(u, y[:2]).y)
    with torch.no_grad():  # h's relu units are what it runs: the same weights under tanh give another run
        tanh_net = StateSpaceNet(net.A, net.B, net.C, net.D, 6, bx=net.bx, by=net.by)
        tanh_net.load_state_dict(net.state_dict())
    assert np.max(np.abs(fitted_from(tanh_net, enc, rec).simulate(u, y[:2]).y - fitted.simulate(u, y[:2]).y)) > 1e-3
    doc = json.loads(path.read_text())
    for value, expect in (("sigmoid", "activation_h must be one of"), (None, None)):
        edited = dict(doc)
        if value is None:  # a file written before the choice existed: tanh
            del edited["activation_h"]
        else:
            edited["activation_h"] = value
        path.write_text(json.dumps(with_checksum(edited)))
        if expect:
            with pytest.raises(ValueError, match=expect):
                workbench.load_model(path)
        else:
            assert workbench.load_model(path).net.activations == ("tanh", "tanh")


def test_k_step_predictions_agree_with_free_runs_from_the_measured_window(tiny):
    fitted, u, y = tiny
    L, k, t = fitted.max_lag, 7, 1500
    hz = fitted.predict_horizons(u, [1, k], y=y)
    np.testing.assert_array_equal(hz[1], fitted.predict_one_step(u, y))
    np.testing.assert_allclose(hz[k], fitted.predict(u, k, y=y), rtol=1e-12)
    s = t - k + 1  # the run started at s from the window y(s-L..s-1) reads y(t) k - 1 steps later
    run = fitted.simulate(u[s - L : t + 1], y[s - L : s]).y
    assert hz[k][t] == pytest.approx(run[-1], rel=1e-12)
    np.testing.assert_array_equal(hz[k][:L], y[:L])
    np.testing.assert_allclose(fitted.predict(u, None, y=y), fitted.simulate(u, y[:L]).y, rtol=1e-12)
    r = fitted.one_step_residuals(u, y)["one-step"]
    assert r.shape == (len(y) - L,) and np.sqrt(np.mean(r**2)) < 0.5 * np.std(y)


def test_equilibria_are_fixed_points_of_the_map_and_linear_ones_have_the_static_gain(tiny):
    fitted, _, _ = tiny
    (eq,) = [e for e in fitted.equilibria([0.3]) if e.stable][:1]
    sc, net = fitted.scaler, fitted.net
    ut = torch.as_tensor(sc.inputs(np.array([[0.3]])), dtype=DTYPE)
    # the model's constant response from rest to u = 0.3 settles on the stable equilibrium
    sim = fitted.simulate(np.full((400, 1), 0.3), np.full(4, eq.y)).y
    assert sim[-1] == pytest.approx(eq.y, abs=1e-8)
    u, y, _ = linear_record()
    rec = prepare(y, u, settings())
    lnet, enc, _, _ = initial_model(rec, settings())
    (leq,) = fitted_from(lnet, enc, rec).equilibria([0.5])
    gain = (C0 @ np.linalg.solve(np.eye(2) - A0, B0) + D0)[0, 0]
    assert leq.stable and leq.y == pytest.approx(0.5 * gain, rel=1e-9)
    np.testing.assert_allclose(np.sort(np.abs(leq.eigenvalues)), np.abs(np.linalg.eigvals(A0)), rtol=1e-9)
    assert ut.shape == (1, 1) and net.n_states == 2


def test_describe_and_repr_report_the_sizes(tiny):
    fitted, _, _ = tiny
    d = fitted.describe()
    assert d.kind == "NeuralSS" and d.n_parameters == fitted.n_parameters
    assert "2 states" in d.text and d.details["n_encoder_parameters"] == fitted.n_encoder_parameters
    assert repr(fitted).startswith("NeuralSSFitted(states=2, hidden=8, parameters=")


def test_bad_settings_are_refused_naming_the_field():
    with pytest.raises(ValueError, match="^orders must be"):
        LinearInit(orders=[])
    with pytest.raises(ValueError, match="^horizon must be"):
        SimulationTraining(horizon=0)
    with pytest.raises(ValueError, match=r"networks__na must be"):
        NeuralSSPipeline().set_params(networks__na=0)
    with pytest.raises(ValueError, match=r"activation_f must be one of \['tanh', 'relu'\], got 'sigmoid'"):
        Networks(activation_f="sigmoid")
    u, y = nonlinear_record(100)
    with pytest.raises(ValueError, match="no training subsection"):
        NeuralSSPipeline(**TINY).set_params(training__horizon=90).fit(u, y, scaling="none")


def test_experiment_bouc_wen_neural_composes_the_full_size_pipeline(compose_cfg):
    from hydra.utils import instantiate

    cfg = compose_cfg(["experiment=bouc_wen_neural", "tracking=off"])
    assert list(cfg.pipelines) == ["arx", "oe", "neural_ss"] and cfg.data._target_.endswith("BoucWenData")
    p = instantiate(cfg.catalog.neural_ss)
    assert isinstance(p, NeuralSSPipeline) and p.linear.orders == (3,)
    assert (p.networks.hidden, p.networks.na, p.networks.nb) == (16, 15, 15)
    assert (p.training.horizon, p.training.batch_size, p.training.lr) == (100, 128, 3e-3)
    assert (p.training.average_period, p.training.cpu_budget_s) == (8192, 900)
    default = instantiate(compose_cfg(["tracking=off"]).catalog.neural_ss)
    assert default.get_params() == NeuralSSPipeline().get_params()
    # the damper's default: one state, tanh in the state map, relu in the output map; the oscillator's
    # experiments: 3 states and tanh in both (what their figures were measured with)
    assert default.linear.orders == (1,)
    assert (default.networks.activation_f, default.networks.activation_h) == ("tanh", "relu")
    for experiment in ("bouc_wen_neural", "bouc_wen"):
        q = instantiate(compose_cfg([f"experiment={experiment}", "tracking=off"]).catalog.neural_ss)
        assert q.linear.orders == (3,), experiment
        assert (q.networks.activation_f, q.networks.activation_h) == ("tanh", "tanh"), experiment


def test_cancellation_measures_an_output_made_of_large_opposite_parts():
    """cancellation = max(RMS(D u), RMS(ŷ − D u)) / RMS(ŷ) after the burn-in: exactly 1 without feedthrough; for
    (100 − 99.5 q⁻¹)/(1 − 0.5 q⁻¹), static gain 1 and feedthrough 100, driven by a slow input (period 1500
    samples), the output ≈ u is the small difference of the feedthrough 100 u and a state part ≈ −99 u (the
    formula, and > 10)."""
    from workbench.neural.linear import LinearModel, burn_in, cancellation

    u = np.random.default_rng(0).standard_normal((3000, 1))
    assert cancellation(LinearModel(np.array([-0.8]), np.array([[0.0, 1.0]])), u) == pytest.approx(1.0, rel=1e-12)
    m = LinearModel(np.array([-0.5]), np.array([[100.0, -99.5]]))
    u = np.sin(2 * np.pi * np.arange(3000) / 1500.0)[:, None]
    y, du = m.simulate(u)[burn_in(3000) :], 100.0 * u[burn_in(3000) :, 0]
    direct = max(np.std(du), np.std(y - du)) / np.std(y)
    assert cancellation(m, u) == pytest.approx(direct, rel=1e-12) and direct > 10.0


def test_the_damper_order_choice_refuses_the_ill_conditioned_orders():
    """On the default damper record (seed 0, standardised, last 20 % held out) the order-4 OE model is 3 % better
    on held-out data than order 1 but its output is the difference of a feedthrough and a state part ~400x larger;
    the choice takes order 1 (cancellation < 1) instead of it."""
    from workbench.data import MRDamperData
    from workbench.neural.fitted import Standardisation
    from workbench.neural.linear import MAX_CANCELLATION, cancellation, choose_order

    ds = MRDamperData().build(0).identification
    U, y = np.column_stack([ds.inputs[n] for n in ds.input_names]), ds.output
    split = len(y) - int(round(0.2 * len(y)))
    sc = Standardisation.fit(y[:split], U[:split])
    yt, ut = sc.outputs(y), sc.inputs(U)
    best, cands = choose_order(yt, ut, split, (1, 2, 3, 4), 100)
    by_order = {c.order: c for c in cands}
    assert by_order[4].rmse < 0.98 * by_order[1].rmse  # order 4 would win on held-out error alone
    assert cancellation(by_order[4], ut[:split]) > 30 * MAX_CANCELLATION
    assert best.order == 1 and cancellation(best, ut[:split]) < 1.0


def test_a_higher_order_is_chosen_only_when_it_gains_more_than_the_tolerance():
    """choose_order takes the lowest order within ORDER_TOLERANCE of the best held-out RMSE: a first-order system
    with a faint second mode stays at order 1 although order 2 is better on held-out data, and a second-order
    system whose order-1 fit is far worse gets order 2."""
    from workbench.neural.linear import ORDER_TOLERANCE, choose_order

    u = np.random.default_rng(5).standard_normal((3000, 1))
    x1, xa, xb = np.zeros(3000), np.zeros(3000), np.zeros(3000)
    for k in range(2999):
        x1[k + 1] = 0.8 * x1[k] + u[k, 0]
        xa[k + 1], xb[k + 1] = 1.2 * xa[k] - 0.61 * xb[k] + u[k, 0], xa[k]
    noise = 0.05 * np.random.default_rng(6).standard_normal(3000)
    for y, expect in ((x1 + 0.04 * xa + noise, 1), (xa + noise, 2)):
        best, cands = choose_order(y, u, 2400, (1, 2), 50)
        rmse = {c.order: c.rmse for c in cands}
        assert best.order == expect
        gain = rmse[1] / rmse[2] - 1.0  # what order 2 gains over order 1 on the held-out part
        assert (gain <= ORDER_TOLERANCE) == (expect == 1) and gain > 0.0
