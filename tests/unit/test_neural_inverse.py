"""The neural state-space model inverted for its command (workbench.control.neural, workbench.neural.inverse):
the NumPy map equals the torch network, its derivative torch autograd, predictions the model's own two-step
predictor, solutions reach their targets, and the loop with the model as plant tracks (exactly without direct
feedthrough of the command)."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from workbench.control.inverse import inverse_for  # noqa: E402
from workbench.control.limits import REACHED, ActuatorLimits  # noqa: E402
from workbench.control.loop import ModelPlant, track  # noqa: E402
from workbench.control.neural import NeuralSSInverse  # noqa: E402
from workbench.neural.fitted import NeuralSSFitted, Standardisation  # noqa: E402
from workbench.neural.inverse import StateSpaceMap  # noqa: E402
from workbench.neural.network import DTYPE, Encoder, StateSpaceNet  # noqa: E402

#: model units = physical / scale
SCALES = {"E": 2.0, "v": 10.0, "F": 100.0}


def model(seed: int = 0, feedthrough: bool = True, activations: tuple[str, str] = ("tanh", "tanh")) -> NeuralSSFitted:
    """A random stable 3-state model of inputs (E, v) with nonzero residual networks (f's and h's units of
    ``activations``) and encoder; without ``feedthrough`` the output reads neither input at the same sample (D = 0, h's input
    weights 0)."""
    g = torch.Generator().manual_seed(seed)
    A = 0.5 * torch.linalg.qr(torch.randn(3, 3, generator=g, dtype=DTYPE))[0]  # |eig| = 0.5
    B, C, D = (torch.randn(*shape, generator=g) for shape in ((3, 2), (1, 3), (1, 2)))
    net = StateSpaceNet(A, B, C, D, 6, activation_f=activations[0], activation_h=activations[1])
    enc = Encoder(4, 3, 2, 3, 5)
    with torch.no_grad():
        for p in [*net.f.parameters(), *net.h.parameters(), *enc.parameters()]:
            p.copy_(0.3 * torch.randn(p.shape, generator=g, dtype=DTYPE))
        if not feedthrough:
            net.D.zero_()
            net.h.inner.weight[:, 3:] = 0.0
    sc = Standardisation(np.array([0.4, -0.1]), np.array([0.3, 0.8]), 0.2, 1.7)
    return NeuralSSFitted(net=net, encoder=enc, scaler=sc, input_names=("E", "v"), output_name="F", y_range=(-5.0, 5.0))


def record(n: int = 300, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(E, v) physical (n,) each: a smooth command within [0, 2] V and a velocity."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    e = 1.0 + 0.6 * np.sin(2 * np.pi * t / 53.0) + 0.05 * rng.standard_normal(n)
    v = 8.0 * np.sin(2 * np.pi * t / 37.0)
    return e, v


def free_run(f: NeuralSSFitted, e: np.ndarray, v: np.ndarray, y0: np.ndarray) -> np.ndarray:
    """The model's free run in physical units (inputs in model units = physical / scale)."""
    U = np.column_stack([e / SCALES["E"], v / SCALES["v"]])
    return f.simulate(U, y0 / SCALES["F"], scaled=True).y * SCALES["F"]


@pytest.mark.parametrize("activations", [("tanh", "tanh"), ("relu", "relu"), ("tanh", "relu")])
def test_the_numpy_map_equals_the_network_and_its_derivative_autograd(activations):
    f = model(activations=activations)
    m = StateSpaceMap(f)
    rng = np.random.default_rng(1)
    yp, up = rng.standard_normal(6), rng.standard_normal((6, 2))
    with torch.no_grad():
        x_t = f.encoder(torch.as_tensor(yp[None]), torch.as_tensor(up[None]))[0].numpy()
    np.testing.assert_allclose(m.encode(yp, up), x_t, rtol=1e-12, atol=1e-13)
    x0, u_prev, u_now = rng.standard_normal(3), rng.standard_normal((5, 2)), rng.standard_normal((5, 2))
    with torch.no_grad():
        x1_t, _ = f.net.step(torch.as_tensor(np.repeat(x0[None], 5, 0)), torch.as_tensor(u_prev))
        _, y_t = f.net.step(x1_t, torch.as_tensor(u_now))
    np.testing.assert_allclose(m.step(x0, u_prev), x1_t.numpy(), rtol=1e-12, atol=1e-13)
    y, dy = m.output_derivative(x0, u_prev, u_now, 0)
    np.testing.assert_allclose(y, y_t.numpy(), rtol=1e-12, atol=1e-13)
    # d y / d w with the command column of both samples = w (the held command)
    w = torch.tensor(u_prev[:, 0].copy(), requires_grad=True)
    up_t = torch.cat([w[:, None], torch.as_tensor(u_prev[:, 1:])], 1)
    un_t = torch.cat([w[:, None], torch.as_tensor(u_now[:, 1:])], 1)
    x1, _ = f.net.step(torch.as_tensor(np.repeat(x0[None], 5, 0)), up_t)
    _, yy = f.net.step(x1, un_t)
    (grad,) = torch.autograd.grad(yy.sum(), w)
    u_now_held = u_now.copy()
    u_now_held[:, 0] = u_prev[:, 0]
    y_held, dy_held = m.output_derivative(x0, u_prev, u_now_held, 0)
    np.testing.assert_allclose(y_held, yy.detach().numpy(), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(dy_held, grad.numpy(), rtol=1e-11, atol=1e-12)
    if "relu" in activations:  # both branches of the slope are exercised: some units off, some on
        with torch.no_grad():
            a = f.net.h.inner(torch.cat([x1.detach(), un_t.detach()], 1))
        assert bool((a < 0).any()) and bool((a > 0).any())


def test_predict_is_the_models_two_step_prediction_from_the_measurements():
    f = model()
    e, v = record()
    y = free_run(f, e, v, np.zeros(f.max_lag)) + np.random.default_rng(2).normal(0, 3.0, e.size)  # "measured"
    inv = NeuralSSInverse(f, "E", SCALES).bind({"v": v})
    assert (inv.delay, inv.max_lag, inv.kind) == (1, f.max_lag + 1, "neural_ss")
    U = np.column_stack([e / SCALES["E"], v / SCALES["v"]])
    two = f.predict(U, 2, y=y / SCALES["F"], scaled=True) * SCALES["F"]
    ours = [inv.predict(k, y, e) for k in range(inv.max_lag, e.size)]
    np.testing.assert_allclose(ours, two[inv.max_lag :], rtol=1e-10, atol=1e-9)


def test_solve_reaches_a_reachable_target_with_the_command_held():
    f = model(3)
    e, v = record(seed=1)
    y = free_run(f, e, v, np.zeros(f.max_lag))
    inv = NeuralSSInverse(f, "E", SCALES).bind({"v": v})
    for k in range(inv.max_lag + 5, 200, 17):
        c = list(e)
        target = inv.predict(k, y, [*c[: k - 1], e[k - 1], e[k - 1], *c[k + 1 :]])  # made by a held command
        c[k - 1] = c[k] = math.nan  # the unknowns
        w, status = inv.solve(k, target, y, c, 0.0, 4.0, previous=1.0)
        assert status == REACHED
        c[k - 1] = w
        assert inv.predict(k, y, c) == pytest.approx(target, abs=1e-6)


def test_the_loop_with_the_model_as_plant_tracks_exactly_without_feedthrough():
    """No direct feedthrough of the command: y(k+1) depends on c(k) alone and the held-command assumption is
    exact; both modes track the model's own output to rounding."""
    f = model(4, feedthrough=False)
    e, v = record(seed=3)
    y = free_run(f, e, v, np.zeros(f.max_lag))
    inv = NeuralSSInverse(f, "E", SCALES).bind({"v": v})
    n0 = inv.max_lag
    for mode in ("feedback", "feedforward"):
        plant = ModelPlant(inv, y.size, y[:n0])
        res = track(inv, plant, y, ActuatorLimits(-2.0, 5.0), mode=mode, initial_command=e[:n0])
        assert res.metrics["nrmse"] < 1e-9 and res.metrics["saturated_share"] == 0.0, mode
        np.testing.assert_allclose(res.output[n0 + 1 :], y[n0 + 1 :], rtol=0, atol=1e-6)


def test_with_feedthrough_the_feedback_loop_still_tracks_closely():
    f = model(5)
    e, v = record(seed=4)
    y = free_run(f, e, v, np.zeros(f.max_lag))
    inv = NeuralSSInverse(f, "E", SCALES).bind({"v": v})
    plant = ModelPlant(inv, y.size, y[: inv.max_lag])
    res = track(inv, plant, y, ActuatorLimits(-2.0, 5.0), mode="feedback", initial_command=e[: inv.max_lag])
    passive = np.sqrt(np.mean((y - np.mean(y)) ** 2)) / np.sqrt(np.mean(y**2))
    assert res.metrics["nrmse"] < 0.1 * passive


def test_inverse_for_dispatches_on_the_models_kind():
    f = model()
    inv = inverse_for(f, "E", SCALES)
    assert isinstance(inv, NeuralSSInverse)
    with pytest.raises(ValueError, match="command channel 'x'"):
        inverse_for(f, "x", SCALES)
    with pytest.raises(ValueError, match="no inverse for a model of kind object"):
        inverse_for(object(), "E", SCALES)
