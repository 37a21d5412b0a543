import numpy as np
import pytest

from workbench.analysis.hysteresis import (
    bounding_structure,
    containment,
    last_cycle,
    local_memory,
    loop_area,
    operating_range,
    parameter_family,
    rih_check,
    stability_interval,
)
from workbench.narx import PolynomialNARX, fixed_points, polynomial_equilibria, static_polynomial
from workbench.systems.examples import example_3_1, example_3_2, sine_drive

# The paper's identified model (19) (data normalised): x1 = E, x2 = v, x3 = sign(v).
MODEL_19 = PolynomialNARX(
    "y",
    ["x1", "x2", "x3"],
    ["y(k-1)", "x3(k-1)", "x2(k-1)*x1(k-1)", "x3(k-1)*x2(k-1)*y(k-1)"],
    [0.8536, 0.0388, 0.6143, -0.4407],
)


def test_example_3_1_equilibria_and_loops():
    m = example_3_1()
    (load,) = m.equilibria({"x": 0.3, "phi": 1.0})
    (unload,) = m.equilibria({"x": 0.3, "phi": -1.0})
    assert load.y == pytest.approx(5.0, abs=1e-12) and unload.y == pytest.approx(-5.0, abs=1e-12)
    assert load.stable and load.eigenvalues[0] == pytest.approx(0.9)
    for omega in (1.0, 0.1):  # the loop is confined by H = {-5, +5} for any ω
        U = sine_drive(omega, n_periods=4)
        y = m.simulate(U, [0.0]).y
        assert np.all(np.abs(y) <= 5.0 + 1e-12)
    slow = m.simulate(sine_drive(0.01, n_periods=3), [0.0]).y
    assert np.max(slow) == pytest.approx(5.0, abs=1e-3) and np.min(slow) == pytest.approx(-5.0, abs=1e-3)


def test_example_3_2_bounding_structure():
    m = example_3_2()
    xs = np.linspace(-1, 1, 21)
    H = bounding_structure(m, {"x": xs}, phi="phi")
    np.testing.assert_allclose(H.branches["loading"].unique_stable, 12.5 + 2.5 * xs**3, atol=1e-10)
    np.testing.assert_allclose(H.branches["unloading"].unique_stable, 2.5 + 2.5 * xs**3, atol=1e-10)
    assert [e.y for e in m.equilibria([1.0, 1.0])] == pytest.approx([15.0])
    assert [e.y for e in m.equilibria([1.0, -1.0])] == pytest.approx([5.0])
    assert [e.y for e in m.equilibria([-1.0, 1.0])] == pytest.approx([10.0])
    assert [e.y for e in m.equilibria([-1.0, -1.0])] == pytest.approx([0.0], abs=1e-12)


def test_rate_independence_of_example_3_2():
    m = example_3_2()
    res = rih_check(m, [0.5, 0.1, 0.02, 0.004], lambda w: sine_drive(w, n_periods=2), phi="phi", x="x", y0=[7.5])
    assert res.converges and res.area_persists
    # H encloses ∮ (12.5 - 2.5) dx over x in [-1, 1] = 10 * 2 = 20
    assert res.areas[-1] == pytest.approx(20.0, rel=0.03)
    assert abs(res.areas[-1] - 20.0) < abs(res.areas[-2] - 20.0)  # the loop converges to H
    assert res.distances[-1] < 0.2 * res.distances[0]


def _random_prop32(rng):
    sy, syp = rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.3)
    return sy, syp, rng.normal(), rng.normal()


@pytest.mark.parametrize("seed", range(10))
def test_prop_3_1_and_3_2_closed_forms(seed):
    rng = np.random.default_rng(seed)
    cy = rng.uniform(-0.3, 0.3, 3)
    cp = rng.normal(size=2)
    lin = PolynomialNARX("y", ["phi"], ["y(k-1)", "y(k-2)", "y(k-3)", "phi(k-1)", "phi(k-2)"], [*cy, *cp])
    for p in (1.0, -1.0):
        (e,) = lin.equilibria([p])
        assert e.y == pytest.approx(p * cp.sum() / (1 - cy.sum()), rel=1e-10)
    sy, syp, s0, sphi = _random_prop32(rng)
    m = PolynomialNARX("y", ["phi"], ["y(k-1)", "y(k-1)*phi(k-1)", "1", "phi(k-1)"], [sy, syp, s0, sphi])
    for p in (1.0, -1.0):
        (e,) = m.equilibria([p])
        assert e.y == pytest.approx((p * sphi + s0) / (1 - sy - p * syp), rel=1e-10)
        assert e.eigenvalues[0].real == pytest.approx(sy + syp * p, rel=1e-12)
        assert e.stable == (abs(sy + syp * p) < 1)


@pytest.mark.parametrize("seed", range(5))
def test_equilibria_satisfy_the_static_model(seed):
    rng = np.random.default_rng(100 + seed)
    m = PolynomialNARX(
        "y",
        ["x1", "x2"],
        ["y(k-1)", "y(k-2)^2", "y(k-1)^3", "x1(k-1)*y(k-1)", "x2(k-1)", "1"],
        rng.normal(scale=0.5, size=6),
    )
    u = rng.normal(size=2)
    c = static_polynomial(m, u)
    for e in polynomial_equilibria(m, u):
        F = np.polynomial.polynomial.polyval(e.y, c)
        assert F == pytest.approx(e.y, abs=1e-9 * max(1, abs(e.y)))
        # one step of the model from the equilibrium stays there
        U = np.tile(u, (6, 1))
        assert m.simulate(U, [e.y, e.y], bound=1e300).y[2] == pytest.approx(e.y, abs=1e-9 * max(1, abs(e.y)))


def test_companion_jacobian_against_finite_differences():
    m = PolynomialNARX("y", ["x1"], ["y(k-1)", "y(k-2)", "y(k-1)*y(k-2)", "1"], [0.5, 0.2, -0.1, 0.3])
    for e in m.equilibria([0.0]):
        h = 1e-6
        grad = []
        for lag in (1, 2):
            yy = [e.y, e.y]
            yy[2 - lag] += h  # y0 = [y(k-2), y(k-1)]
            plus = m.simulate(np.zeros((3, 1)), yy).y[2]
            yy[2 - lag] -= 2 * h
            minus = m.simulate(np.zeros((3, 1)), yy).y[2]
            grad.append((plus - minus) / (2 * h))
        C = np.array([grad, [1.0, 0.0]])
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(C)), np.sort_complex(e.eigenvalues), atol=1e-6)


def test_model_19_bounding_structure_and_stability_domain():
    lo, hi = stability_interval(MODEL_19, ["x2", "x3"])
    # |0.8536 - 0.4407 m| < 1  <=>  m in (-0.3322, 4.2019)
    assert lo == pytest.approx((0.8536 - 1) / 0.4407) and hi == pytest.approx((0.8536 + 1) / 0.4407)
    x1, x2 = 0.8, np.linspace(0.05, 1, 8)
    H = bounding_structure(MODEL_19, {"x1": x1, "x2": x2}, phi="x3")
    for name, x3 in (("loading", 1.0), ("unloading", -1.0)):
        expect = (0.0388 * x3 + 0.6143 * x2 * x1) / (1 - 0.8536 + 0.4407 * x3 * x2)
        np.testing.assert_allclose(H.branches[name].y[:, 0], expect, rtol=1e-10)
        np.testing.assert_array_equal(H.branches[name].stable[:, 0], np.abs(0.8536 - 0.4407 * x3 * x2) < 1)
    inside = operating_range(MODEL_19, np.array([[0.5, 0.5, 1.0], [0.5, -0.5, 1.0], [0.5, 0.9, -1.0]]))
    assert inside.tolist() == [True, False, False]  # m = 0.5 in, -0.5 and -0.9 out of (-0.332, 4.20)


def test_fixed_points_numeric_matches_polynomial():
    m = PolynomialNARX("y", ["x1"], ["y(k-1)^2", "1"], [1.0, 0.2])
    step = lambda yb: yb**2 + 0.2
    num = fixed_points(step, (-2, 2), lag_gradient=lambda yb: np.array([2 * yb]))
    poly = m.equilibria([0.0])
    assert [e.y for e in num] == pytest.approx([e.y for e in poly], abs=1e-10)
    assert [e.stable for e in num] == [e.stable for e in poly] == [True, False]
    assert fixed_points(step, (5, 6), lag_gradient=lambda yb: np.array([2 * yb])) == []  # none in bracket


def test_bad_requests_give_clear_errors():
    m = PolynomialNARX("y", ["x1"], ["y(k-1)"], [0.5])
    with pytest.raises(ValueError, match="no multi-valued input 'sign'"):
        bounding_structure(m, {}, phi="sign")
    with pytest.raises(ValueError, match="non-finite value at point 1"):
        bounding_structure(MODEL_19, {"x1": [0.1, np.nan], "x2": [0.1, 0.2]}, phi="x3")
    with pytest.raises(ValueError, match="bracket must be finite"):
        fixed_points(lambda v: v, (1.0, 1.0), lag_gradient=lambda v: np.zeros(1))
    with pytest.raises(ValueError, match="every ȳ is an equilibrium"):
        PolynomialNARX("y", ["x1"], ["y(k-1)"], [1.0]).equilibria([0.0])
    assert PolynomialNARX("y", ["x1"], ["y(k-1)", "1"], [1.0, 1.0]).equilibria([0.0]) == []


def test_loops_area_and_local_memory():
    t = np.linspace(0, 2 * np.pi, 2001)
    assert loop_area(np.cos(t), np.sin(t)) == pytest.approx(np.pi, rel=1e-5)
    x = np.sin(np.linspace(0, 6 * np.pi, 3001))
    cyc = last_cycle(x)
    assert x[cyc][0] == pytest.approx(1.0, abs=1e-4) and x[cyc][-1] == pytest.approx(1.0, abs=1e-4)
    assert containment(np.array([0.0, 1.0, 2.0]), np.zeros(3), np.ones(3)) == pytest.approx(2 / 3)
    y = np.zeros_like(x)
    yhat = y.copy()
    from workbench.analysis.hysteresis import reversal_points

    for r in reversal_points(x):
        yhat[r : r + 10] = 1.0
    lm = local_memory(y, yhat, x, window=10)
    assert lm.rmse_far == 0.0 and lm.rmse_near == 1.0


def test_parameter_family_changes_the_loop():
    U = np.column_stack(
        [0.8 * np.ones(1000), np.sin(np.linspace(0, 4 * np.pi, 1000)), np.sign(np.sin(np.linspace(0, 4 * np.pi, 1000)))]
    )  # x3 = sign(x2)
    fam = parameter_family(MODEL_19, "x3(k-1)", [0.0, 0.0388, 0.1], U, [0.0])
    assert fam.shape == (3, 1000)
    assert np.array_equal(fam[1], MODEL_19.simulate(U, [0.0]).y)
    assert np.max(np.abs(fam[2] - fam[0])) > 0.1


def test_branch_distance_zero_on_the_structure_and_shrinking_with_omega():
    from workbench.analysis.hysteresis import active_branch, branch_distance

    m = example_3_2()
    xs = np.linspace(-1, 1, 9)
    phi = np.where(np.arange(9) % 2 == 0, 1.0, -1.0)
    H = bounding_structure(m, {"x": xs}, phi="phi")
    target = active_branch(H, phi)
    np.testing.assert_allclose(target, np.where(phi > 0, 12.5, 2.5) + 2.5 * xs**3, atol=1e-12)
    assert branch_distance(target, H, phi) == 0.0
    assert np.isnan(active_branch(H, np.zeros(9))).all()  # φ = 0 selects no branch
    dist = []
    for w in (0.3, 0.03, 0.003):  # the slower the input, the closer the loop to H (Property 3.1)
        U = sine_drive(w, n_periods=2)
        y = m.simulate(U, [7.5]).y
        dist.append(branch_distance(y, bounding_structure(m, {"x": U[:, 0]}, phi="phi"), U[:, 1]))
    assert dist[0] > dist[1] > dist[2] and dist[2] < 0.2 * dist[0]
