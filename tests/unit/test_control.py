"""Model inversion for a command (workbench.control): closed forms, root choice, limits, the loop, the plant."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from workbench.control.limits import REACHED, SATURATED, UNREACHABLE, ActuatorLimits
from workbench.control.loop import ModelPlant, track
from workbench.control.polynomial import PolynomialInverse, command_channels, real_roots, solve_polynomial
from workbench.control.static import StaticInverse
from workbench.narx.model import PolynomialNARX
from workbench.systems.damper_plant import DamperPlant, constant_velocity_force
from workbench.systems.mr_damper import simulate as simulate_damper

#: model units = physical / scale (as max-abs scaled identification data)
SCALES = {"E": 2.0, "v": 10.0, "F": 100.0, "diff(E)": 0.25}


def fitted(terms, theta, channels=("E", "v")):
    model = PolynomialNARX("y", [f"x{i + 1}" for i in range(len(channels))], terms, theta)
    return SimpleNamespace(model=model, input_names=tuple(channels), output_name="F")


def affine_model():
    # y(k) = 0.5 y(k-1) + (0.8 + 0.3 v(k-1)) E(k-1) + 0.2 E(k-2) + 0.1 y(k-1) v(k-1): affine in E(k-1), a
    # stable inverse (|0.2 / (0.8 + 0.3 v)| < 1 for |v| <= 1 in model units)
    return fitted(["y(k-1)", "x1(k-1)", "x1(k-1)*x2(k-1)", "x1(k-2)", "y(k-1)*x2(k-1)"], [0.5, 0.8, 0.3, 0.2, 0.1])


def record(n=400, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    v_model = np.sin(2 * np.pi * t / 97.0)
    e_model = 0.5 + 0.3 * np.sin(2 * np.pi * t / 41.0) + 0.05 * rng.standard_normal(n)
    return v_model, e_model


def simulate_physical(f, e_model, v_model, y0):
    """The model's free run in physical units (its inputs scaled as the identification data were)."""
    cols = [e_model if ch == "E" else v_model for ch in f.input_names]
    return f.model.simulate(np.column_stack(cols), y0).y * SCALES["F"]


def test_closed_form_inversion_recovers_the_command_from_the_models_own_output():
    f = affine_model()
    v_model, e_model = record()
    y = simulate_physical(f, e_model, v_model, [0.0, 0.0])
    inv = PolynomialInverse(f, "E", SCALES).bind({"v": v_model * SCALES["v"]})
    assert inv.delay == 1 and inv.degree == 1
    e_phys = e_model * SCALES["E"]
    res = track(inv, ModelPlant(inv, y.size, y[:2]), y, ActuatorLimits(0.0, 5.0), initial_command=e_phys[:2])
    assert np.all(res.status[2:-1] == REACHED)
    np.testing.assert_allclose(res.command[:-1], e_phys[:-1], rtol=0, atol=1e-10)  # the last one has no target
    assert res.metrics["nrmse"] < 1e-12


def test_derived_command_channel_diff_is_expanded():
    # y(k) = 0.6 y(k-1) + 0.5 E(k-1) + 0.4 diff(E)(k-1): diff(E)(k-1) = E(k-1) - E(k-2), affine in E(k-1)
    f = fitted(["y(k-1)", "x1(k-1)", "x2(k-1)"], [0.6, 0.5, 0.4], channels=("E", "diff(E)"))
    _, e_model = record()
    e_phys = e_model * SCALES["E"]
    d_phys = np.concatenate([[0.0], np.diff(e_phys)])
    y = f.model.simulate(np.column_stack([e_model, d_phys / SCALES["diff(E)"]]), [0.0]).y * SCALES["F"]
    inv = PolynomialInverse(f, "E", SCALES).bind({}, n=y.size)
    assert inv.max_lag == 2  # diff(E)(k-1) reads E(k-2)
    res = track(inv, ModelPlant(inv, y.size, y[:2]), y, ActuatorLimits(-10.0, 10.0), initial_command=e_phys[:2])
    np.testing.assert_allclose(res.command[:-1], e_phys[:-1], rtol=0, atol=1e-10)


def test_command_channels_refuse_non_polynomial_dependence():
    assert command_channels(("E", "v", "diff(E)"), "E") == {"E": "plain", "diff(E)": "diff"}
    with pytest.raises(ValueError, match=r"'sign\(E\)'"):
        command_channels(("E", "sign(E)"), "E")
    with pytest.raises(ValueError, match="not an input"):
        command_channels(("v",), "E")
    with pytest.raises(ValueError, match="no term of the command"):
        PolynomialInverse(fitted(["y(k-1)", "x2(k-1)"], [0.5, 1.0]), "E")


def test_the_inverse_reads_the_models_own_record_of_its_units():
    from workbench.control.inverse import inverse_for, model_scales

    f = affine_model()
    f.scales = SimpleNamespace(inputs=("E", "v"), input_scales=(2.0, 10.0), output="F", output_scale=100.0)
    assert model_scales(f) == {"E": 2.0, "v": 10.0, "F": 100.0}
    inv = inverse_for(f, "E")
    assert inv.scale == {"E": 2.0, "v": 10.0, "F": 100.0}
    assert inverse_for(affine_model(), "E").scale == {"E": 1.0, "v": 1.0, "F": 1.0}  # no record: physical
    with pytest.raises(ValueError, match="no inverse for a model of kind"):
        inverse_for(object(), "E")


def test_delay_is_the_smallest_command_lag():
    f = fitted(["y(k-1)", "x1(k-2)", "x1(k-3)*x2(k-1)"], [0.5, 1.0, 0.1])
    inv = PolynomialInverse(f, "E", SCALES)
    assert inv.delay == 2
    v_model, e_model = record()
    y = simulate_physical(f, e_model, v_model, [0.0] * 3)
    inv.bind({"v": v_model * SCALES["v"]})
    res = track(inv, ModelPlant(inv, y.size, y[:3]), y, ActuatorLimits(-5, 5), initial_command=e_model[:3] * 2.0)
    # the command chosen at k sets y(k + 2): the recovered sequence is the simulated one
    np.testing.assert_allclose(res.command[:-2], e_model[:-2] * 2.0, rtol=0, atol=1e-10)


def test_root_choice_on_a_model_quadratic_in_the_command():
    a = (1.0, -2.0, 1.0)  # (w - 1)^2
    assert sorted(real_roots((a[0] - 0.25, a[1], a[2]))) == pytest.approx([0.5, 1.5], abs=1e-15)
    assert solve_polynomial(a, 0.25, 0.0, 3.0, previous=1.4) == (pytest.approx(1.5), REACHED)
    assert solve_polynomial(a, 0.25, 0.0, 3.0, previous=0.2) == (pytest.approx(0.5), REACHED)
    assert solve_polynomial(a, 0.25, 0.0, 1.0, previous=1.4) == (pytest.approx(0.5), REACHED)  # the admissible one
    # no real root: the vertex (closest output) inside the limits is unreachable, at a limit saturated
    assert solve_polynomial(a, -1.0, 0.0, 3.0, previous=0.0) == (pytest.approx(1.0), UNREACHABLE)
    assert solve_polynomial(a, -1.0, 2.0, 3.0, previous=2.5) == (2.0, SATURATED)
    # cubic: w^3 - w = 0 has roots -1, 0, 1
    assert solve_polynomial((0.0, -1.0, 0.0, 1.0), 0.0, -2.0, 2.0, previous=0.8)[0] == pytest.approx(1.0)


def test_quadratic_model_inverse_follows_the_branch_of_the_previous_command():
    # y(k) = 0.3 y(k-1) + E(k-1)^2 - 2 E(k-1) (model units): two roots E = 1 ± sqrt(1 + y - 0.3 y(k-1))
    f = fitted(["y(k-1)", "x1(k-1)^2", "x1(k-1)"], [0.3, 1.0, -2.0], channels=("E",))
    n = 200
    e_model = 1.6 + 0.2 * np.sin(np.arange(n) / 7.0)  # the upper branch
    y = f.model.simulate(e_model[:, None], [0.0]).y * SCALES["F"]
    inv = PolynomialInverse(f, "E", SCALES).bind({}, n=n)
    assert inv.degree == 2
    res = track(inv, ModelPlant(inv, n, y[:1]), y, ActuatorLimits(0.0, 6.0), initial_command=[3.2])
    np.testing.assert_allclose(res.command[:-1], 2.0 * e_model[:-1], atol=1e-9)
    res_low = track(inv, ModelPlant(inv, n, y[:1]), y, ActuatorLimits(0.0, 6.0), initial_command=[0.5])
    assert np.all(res_low.command[1:-1] < 2.0)  # started on the lower branch, it stays there
    assert np.max(np.abs(res_low.output[2:] - y[2:])) < 1e-9  # and tracks just as well


def test_saturation_rate_limit_and_the_unreachable_mark():
    f = affine_model()
    v_model, e_model = record()
    y = simulate_physical(f, e_model, v_model, [0.0, 0.0])
    inv = PolynomialInverse(f, "E", SCALES).bind({"v": v_model * SCALES["v"]})
    target = y.copy()
    target[100:110] = 1e4  # far beyond what E <= 2 V gives
    res = track(inv, ModelPlant(inv, y.size, y[:2]), target, ActuatorLimits(0.0, 2.0), initial_command=[1.0, 1.0])
    assert np.all(res.command[99:109] == 2.0) and np.all(res.status[99:109] == SATURATED)
    lim = ActuatorLimits(0.0, 2.0, rate=5.0)
    assert lim.interval(1.0, 0.01) == (0.95, 1.05)
    res = track(inv, ModelPlant(inv, y.size, y[:2]), target, lim, initial_command=[1.0, 1.0], dt=0.01)
    assert np.max(np.abs(np.diff(res.command))) <= 0.05 + 1e-12
    # the command has no effect when its coefficient vanishes (E enters only through E·v, v = 0)
    g = fitted(["y(k-1)", "x1(k-1)*x2(k-1)"], [0.5, 1.0])
    inv = PolynomialInverse(g, "E", SCALES).bind({"v": np.zeros(50)})
    w, status = inv.solve(5, 10.0, [1.0] * 50, [0.7] * 50, 0.0, 2.0, previous=0.7)
    assert (w, status) == (0.7, UNREACHABLE)
    with pytest.raises(ValueError, match="limits.rate"):
        ActuatorLimits(0.0, 1.0, rate=-1.0)
    with pytest.raises(ValueError, match="lo must be below hi"):
        ActuatorLimits(1.0, 0.0)


def test_closed_loop_with_the_model_as_plant_tracks_exactly_in_both_modes():
    f = affine_model()
    v_model, e_model = record(seed=3)
    y = simulate_physical(f, e_model, v_model, [0.0, 0.0])
    inv = PolynomialInverse(f, "E", SCALES).bind({"v": v_model * SCALES["v"]})
    for mode in ("feedback", "feedforward"):
        res = track(inv, ModelPlant(inv, y.size, y[:2]), y, ActuatorLimits(0.0, 5.0), mode=mode, initial_command=1.0)
        assert res.metrics["nrmse"] < 1e-12 and res.metrics["saturated_share"] == 0.0
        np.testing.assert_allclose(res.model_output[3:], y[3:], atol=1e-9)


def test_feedforward_divergence_is_reported_not_hidden():
    f = fitted(["y(k-1)", "x1(k-1)", "y(k-1)^2"], [1.0, 1.0, 1.0], channels=("E",))
    inv = PolynomialInverse(f, "E", SCALES).bind({}, n=100)
    target = np.full(100, 1e3)  # the model's output leaves any bound whatever E in [0, 1]
    res = track(
        inv,
        ModelPlant(inv, 100, [50.0]),
        target,
        ActuatorLimits(0.0, 1.0),
        mode="feedforward",
        initial_command=0.0,
        bound=1e6,
    )
    assert res.diverged_at is not None and res.diverged_at < 100


def test_the_stepped_damper_reproduces_simulate_bit_for_bit():
    rng = np.random.default_rng(1)
    n, dt = 600, 0.002
    x = np.cumsum(rng.normal(size=n)) * 0.01
    v = np.gradient(x, dt, edge_order=2)
    e = np.clip(1.1 + 0.6 * rng.normal(size=n), 0.0, 2.25)
    plant = DamperPlant(x, v, dt=dt)
    forces = np.array([plant.step(ek) for ek in e])
    np.testing.assert_array_equal(forces, simulate_damper(x, e, dt=dt, velocity=v).force)
    with pytest.raises(ValueError, match="no sample 600"):
        plant.step(1.0)


def test_static_map_and_its_inverse():
    vs, es = np.linspace(-20.0, 20.0, 9), np.linspace(0.0, 2.25, 10)
    table = constant_velocity_force(vs, es, dt=0.002)
    assert np.all(np.diff(table[-1]) > 0) and np.all(np.diff(table[0]) < 0)  # |F| grows with E, sign of v
    assert table[4] == pytest.approx(np.zeros(10), abs=1e-9)  # v = 0: no force at x = 0
    inv = StaticInverse(vs, es, table)
    target = float(np.interp(1.3, es, table[7]))
    assert inv.command(vs[7], target) == (pytest.approx(1.3), REACHED)
    assert inv.command(vs[7], 1e5) == (2.25, SATURATED)


def test_rbf_newton_inverse_matches_a_grid_search():
    torch = pytest.importorskip("torch")
    from workbench.control.rbf import RBFInverse
    from workbench.rbf.fitted import RBFFitted
    from workbench.rbf.inverse import newton_command
    from workbench.rbf.network import RBFNet

    g = torch.Generator().manual_seed(0)
    D, C = 4, 6  # y(k-1), E(k-1), v(k-1), sign(v)(k-1)
    net = RBFNet(
        torch.randn(C, D, generator=g, dtype=torch.float64),
        torch.zeros(C, D, dtype=torch.float64),
        torch.randn(C, generator=g, dtype=torch.float64),
        torch.tensor(0.1, dtype=torch.float64),
        torch.randn(D, generator=g, dtype=torch.float64) * 0.3,
    )
    f = RBFFitted(
        input_names=("E", "v", "sign(v)"),
        output_name="F",
        ylag=1,
        xlag=1,
        net=net,
        x_mean=np.zeros(D),
        x_std=np.ones(D),
        y_mean=0.0,
        y_std=1.0,
        y_range=(-3.0, 3.0),
    )
    grid = np.linspace(-1.0, 2.0, 30001)
    rng = np.random.default_rng(0)
    for _ in range(20):
        row = rng.normal(size=D) * 0.8
        rows = np.repeat(row[None, :], grid.size, axis=0)
        rows[:, 1] = grid
        out = f.one_step(rows)
        for target in (out[rng.integers(grid.size)], out.max() + 0.5):
            w, r = newton_command(f, row, 1, float(target), -1.0, 2.0, start=float(rng.uniform(-1, 2)))
            best = np.min(np.abs(out - target))
            assert abs(r) <= best + 1e-6  # never worse than the grid's best
            row_w = row.copy()
            row_w[1] = w
            assert float(f.one_step(row_w[None, :])[0]) - target == pytest.approx(r, abs=1e-12)
            if best < 1e-4:
                assert abs(r) <= 1e-9  # a reachable target is reached (the default tolerance)
    inv = RBFInverse(f, "E", {"E": 2.0, "F": 100.0, "v": 1.0, "sign(v)": 1.0}).bind(
        {"v": np.ones(10), "sign(v)": np.ones(10)}
    )
    assert inv.delay == 1 and inv.column == 1
    y = [50.0] * 10
    c = [1.0] * 10
    target = inv.predict(5, y, c)
    c[4] = math.nan  # the unknown
    w, status = inv.solve(5, target, y, c, 0.0, 4.0, previous=1.0)
    assert status == REACHED
    c[4] = w
    assert inv.predict(5, y, c) == pytest.approx(target, abs=1e-7)


def test_rbf_command_map_value_and_derivative_equal_the_network_and_autograd():
    """The Newton iteration's hand-written f(w) − target and df/dw equal the network's forward pass and
    torch autograd of it, for several commands at once, with and without the linear part."""
    torch = pytest.importorskip("torch")
    from workbench.rbf.fitted import RBFFitted
    from workbench.rbf.inverse import CommandMap
    from workbench.rbf.network import RBFNet

    g = torch.Generator().manual_seed(1)
    D, C = 4, 7
    for linear in (True, False):
        net = RBFNet(
            torch.randn(C, D, generator=g, dtype=torch.float64),
            0.3 * torch.randn(C, D, generator=g, dtype=torch.float64),
            torch.randn(C, generator=g, dtype=torch.float64),
            torch.tensor(0.2, dtype=torch.float64),
            torch.randn(D, generator=g, dtype=torch.float64) if linear else None,
        )
        x_mean, x_std = np.array([0.1, -0.2, 0.3, 0.0]), np.array([1.5, 0.7, 2.0, 1.0])
        f = RBFFitted(
            input_names=("E", "v", "sign(v)"), output_name="F", ylag=1, xlag=1, net=net,
            x_mean=x_mean, x_std=x_std, y_mean=3.0, y_std=2.5, y_range=(-9.0, 9.0),
        )  # fmt: skip
        cm = CommandMap(f, 1)
        row = np.array([0.4, 0.0, -0.8, 1.0])
        w = np.linspace(-1.0, 2.0, 9)
        r, dr = cm.residual(*cm._split(row), 1.25, w)
        wt = torch.tensor(w, requires_grad=True)
        z = (torch.tensor(np.repeat(row[None], w.size, 0)) - torch.tensor(x_mean)) / torch.tensor(x_std)
        z = torch.cat([z[:, :1], ((wt - x_mean[1]) / x_std[1])[:, None], z[:, 2:]], dim=1)
        out = 3.0 + 2.5 * net(z)
        (grad,) = torch.autograd.grad(out.sum(), wt)
        np.testing.assert_allclose(r, out.detach().numpy() - 1.25, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(dr, grad.numpy(), rtol=1e-12, atol=1e-13)
