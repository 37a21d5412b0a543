"""Spencer et al. (1997) MR damper: parameters, convergence, physics sanity checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.systems import (
    PARAMETER_SETS,
    MRDamperParams,
    resolve_params,
    simulate,
    z_max,
)
from workbench.systems.mr_damper import auto_substeps, interval_substeps
from workbench.systems.signals import filtered_noise

DT = 0.002
SETS = ["leva_piroddi_2002", "spencer_1997"]


def nrmse(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - ref) ** 2)) / np.std(ref))


def random_record(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    g = np.random.default_rng(seed)
    x = filtered_noise(n, dt=DT, rng=g, cutoff_hz=6.0, std=0.35)
    e = filtered_noise(n, dt=DT, rng=g, cutoff_hz=6.0, mean=1.1, std=0.4, clip=(0.0, 2.25))
    return x, e


def test_parameter_tables_match_design() -> None:
    lp = PARAMETER_SETS["leva_piroddi_2002"]
    assert (lp.c0a, lp.c0b, lp.k0, lp.c1a, lp.c1b, lp.k1, lp.x0) == (20.2, 2.68, 15.0, 350.0, 70.7, 5.37, 0.0)
    assert (lp.alpha_a, lp.alpha_b, lp.gamma, lp.beta, lp.A, lp.n, lp.eta) == (
        44.9,
        638.0,
        39.3,
        39.3,
        47.2,
        2.0,
        251.0,
    )
    sp = PARAMETER_SETS["spencer_1997"]
    assert (sp.c0a, sp.c0b, sp.k0, sp.c1a, sp.c1b, sp.k1, sp.x0) == (21.0, 3.50, 46.9, 283.0, 2.95, 5.00, 14.3)
    assert (sp.alpha_a, sp.alpha_b, sp.gamma, sp.beta, sp.A, sp.n, sp.eta) == (
        140.0,
        695.0,
        363.0,
        363.0,
        301.0,
        2.0,
        190.0,
    )


def test_params_by_name_dataclass_and_mapping_agree() -> None:
    x, e = random_record(300)
    p = PARAMETER_SETS["spencer_1997"]
    f_name = simulate(x, e, dt=DT, params="spencer_1997").force
    f_obj = simulate(x, e, dt=DT, params=p).force
    f_map = simulate(x, e, dt=DT, params=p.to_dict()).force
    np.testing.assert_array_equal(f_name, f_obj)
    np.testing.assert_array_equal(f_name, f_map)
    custom = MRDamperParams(**{**p.to_dict(), "k1": 10.0})
    assert resolve_params(custom).k1 == 10.0


def test_unknown_parameter_set_and_keys_are_errors() -> None:
    with pytest.raises(ValueError, match=r"'leva'.*leva_piroddi_2002.*spencer_1997"):
        resolve_params("leva")
    bad = {**PARAMETER_SETS["leva_piroddi_2002"].to_dict(), "kappa": 1.0}
    with pytest.raises(ValueError, match=r"\['kappa'\].*allowed.*'c0a'"):
        resolve_params(bad)
    partial = PARAMETER_SETS["leva_piroddi_2002"].to_dict()
    del partial["eta"]
    with pytest.raises(ValueError, match=r"missing.*'eta'"):
        resolve_params(partial)
    with pytest.raises(ValueError, match="'gamma'"):
        MRDamperParams(**{**partial, "eta": 1.0, "gamma": float("nan")})


def test_bad_simulation_inputs() -> None:
    x, e = random_record(50)
    with pytest.raises(ValueError, match="dt"):
        simulate(x, e, dt=0.0)
    with pytest.raises(ValueError, match="dt"):
        simulate(x, e, dt=-0.002)
    with pytest.raises(ValueError, match="voltage has 49 samples"):
        simulate(x, e[:-1], dt=DT)
    xn = x.copy()
    xn[7] = np.nan
    with pytest.raises(ValueError, match="x has a non-finite value nan at sample 7"):
        simulate(xn, e, dt=DT)
    with pytest.raises(ValueError, match="substeps"):
        simulate(x, e, dt=DT, substeps=0)


@pytest.mark.parametrize("name,n", [("leva_piroddi_2002", 4000), ("spencer_1997", 1500)])
def test_force_converges_against_4x_finer_step(name: str, n: int) -> None:
    x, e = random_record(n, seed=3)
    r = simulate(x, e, dt=DT, params=name)
    fine = simulate(x, e, dt=DT, params=name, substeps=4 * r.substeps)
    err = nrmse(r.force, fine.force)
    assert err <= 1e-3, (name, r.substeps, err)
    # and the z state is inside its bound, i.e. the step is in RK4's stable range
    assert np.max(np.abs(r.z)) <= z_max(name) * (1 + 1e-9)


def test_sine_convergence_with_analytic_velocity() -> None:
    t = DT * np.arange(1500)
    x = np.sin(2 * np.pi * 3 * t)
    v = 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t)
    e = 0.5 * np.sin(2 * np.pi * 0.5 * t) + 1.6
    r = simulate(x, e, dt=DT, velocity=v)
    fine = simulate(x, e, dt=DT, velocity=v, substeps=4 * r.substeps)
    assert nrmse(r.force, fine.force) <= 1e-3
    np.testing.assert_array_equal(r.velocity, v)
    # the central-difference velocity (default) is consistent with x: the force barely changes
    r_cd = simulate(x, e, dt=DT)
    assert nrmse(r_cd.force, r.force) <= 2e-3


def test_too_few_substeps_is_detectably_wrong() -> None:
    """A sanity check of the convergence test itself: the stiff spencer_1997 set with
    4 sub-steps (RK4 beyond its stability limit) is far off the converged force."""
    x, e = random_record(1000, seed=3)
    coarse = simulate(x, e, dt=DT, params="spencer_1997", substeps=4).force
    fine = simulate(x, e, dt=DT, params="spencer_1997").force
    assert nrmse(coarse, fine) > 1e-2


@pytest.mark.parametrize("name", SETS)
def test_zero_voltage_zero_motion_gives_spring_force(name: str) -> None:
    p = PARAMETER_SETS[name]
    x = np.full(400, 0.7)
    r = simulate(x, np.zeros(400), dt=DT, params=name)
    np.testing.assert_allclose(r.force, p.k1 * (x - p.x0), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(r.z, 0.0)
    np.testing.assert_array_equal(r.y, x)
    assert r.force.shape == r.y.shape == r.z.shape == r.u.shape == r.velocity.shape == (400,)


def _last_cycle(voltage: float, name: str = "leva_piroddi_2002") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n_per = 500  # 1 Hz at 2 ms
    t = DT * np.arange(3 * n_per + 1)
    x = np.sin(2 * np.pi * t)
    v = 2 * np.pi * np.cos(2 * np.pi * t)
    r = simulate(x, np.full(t.shape, voltage), dt=DT, params=name, velocity=v)
    sl = slice(2 * n_per, 3 * n_per + 1)
    a = -((2 * np.pi) ** 2) * np.sin(2 * np.pi * t)  # acceleration: its sign tells the branch
    return v[sl], r.force[sl], a[sl]


def _branch_gap(v: np.ndarray, f: np.ndarray, a: np.ndarray, levels: np.ndarray) -> np.ndarray:
    up, dn = a > 0, a < 0
    iu, idn = np.argsort(v[up]), np.argsort(v[dn])
    fu = np.interp(levels, v[up][iu], f[up][iu])
    fd = np.interp(levels, v[dn][idn], f[dn][idn])
    return fu - fd


@pytest.mark.parametrize("name", SETS)
def test_force_velocity_loop_is_hysteretic_and_grows_with_voltage(name: str) -> None:
    fv_areas, fx_areas, amps = [], [], []
    for volt in (0.0, 1.0, 2.0):
        v, f, a = _last_cycle(volt, name)
        # near zero velocity (pre-yield region) the branches are apart; at high speed
        # the MR damper loop closes (post-yield, viscous), so look at |v| <= 0.2 v_max
        levels = np.linspace(-0.2, 0.2, 9) * np.max(np.abs(v))
        gap = _branch_gap(v, f, a, levels)
        # two distinct branches at the same velocity: a gap of one sign, well above zero
        assert np.all(np.abs(gap) > 0.01 * np.ptp(f)), (name, volt, gap)
        assert np.all(np.sign(gap) == np.sign(gap[0]))
        x = np.sin(2 * np.pi * DT * np.arange(1000, 1501))
        fv_areas.append(abs(float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(v)))))
        fx_areas.append(abs(float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))))  # energy per cycle [N cm]
        amps.append(np.ptp(f))
    assert amps[0] < amps[1] < amps[2], amps
    assert fx_areas[0] < fx_areas[1] < fx_areas[2], fx_areas
    if name == "leva_piroddi_2002":
        # the paper's damper: the force-velocity loop itself widens with voltage
        assert fv_areas[0] < fv_areas[1] < fv_areas[2], fv_areas
    else:
        # spencer_1997: the pre-yield velocity band narrows as the yield force grows,
        # so the F-v loop area shrinks with voltage (a property of that set, not a bug)
        assert fv_areas[0] > fv_areas[2], fv_areas


def test_z_max_formula_and_bound() -> None:
    assert z_max("leva_piroddi_2002") == pytest.approx(math.sqrt(47.2 / 78.6))
    assert z_max("spencer_1997") == pytest.approx(math.sqrt(301 / 726))
    assert PARAMETER_SETS["spencer_1997"].z_max == z_max("spencer_1997")
    x, e = random_record(2000, seed=5)
    for name in SETS:
        r = simulate(3 * x, e, dt=DT, params=name)  # large strokes: z saturates
        zm = z_max(name)
        assert np.max(np.abs(r.z)) <= zm * (1 + 1e-9)
        assert np.max(r.z) >= 0.99 * zm and np.min(r.z) <= -0.99 * zm  # the bound is attained


def test_z_bound_holds_for_a_custom_n() -> None:
    p = MRDamperParams(**{**PARAMETER_SETS["leva_piroddi_2002"].to_dict(), "n": 1.5, "beta": 20.0})
    x, e = random_record(1500, seed=2)
    r = simulate(2 * x, e, dt=DT, params=p)
    zm = (p.A / (p.beta + p.gamma)) ** (1 / p.n)
    assert np.max(np.abs(r.z)) <= zm * (1 + 1e-9)
    assert np.max(np.abs(r.z)) >= 0.95 * zm


def test_auto_substeps_scale_with_stiffness() -> None:
    lp, sp = PARAMETER_SETS["leva_piroddi_2002"], PARAMETER_SETS["spencer_1997"]
    assert auto_substeps(lp, DT, 20.0, 0.0, 2.25) == 4
    assert auto_substeps(sp, DT, 20.0, 0.0, 2.25) > 4 * auto_substeps(lp, DT, 20.0, 0.0, 2.25) - 4
    assert auto_substeps(lp, DT / 10, 20.0, 0.0, 2.25) == 4


@pytest.mark.parametrize("name", SETS)
def test_output_prefix_does_not_depend_on_record_length(name: str) -> None:
    """Issue 16: sub-steps are chosen per interval from samples up to its end, so the first
    4,000 samples of a 40,000-sample record are integrated exactly as the 4,000-sample record
    (before, the whole record's maximum velocity set one sub-step count for every interval)."""
    x, e = random_record(40_000, seed=7)
    x[20_000:] *= 3.0  # faster strokes later on: a global choice would take more sub-steps
    v = np.gradient(x, DT, edge_order=2)
    long = simulate(x, e, dt=DT, params=name, velocity=v)
    short = simulate(x[:4000], e[:4000], dt=DT, params=name, velocity=v[:4000])
    for key in ("force", "y", "z", "u", "dy"):
        np.testing.assert_array_equal(getattr(short, key), getattr(long, key)[:4000], err_msg=key)
    np.testing.assert_array_equal(short.substeps_per_interval, long.substeps_per_interval[:3999])
    assert long.substeps > short.substeps  # the test is not vacuous: the long record needs more
    # with the default (central-difference) velocity only the last sample's one-sided
    # difference differs, so only the last output sample may differ
    d_long = simulate(x, e, dt=DT, params=name)
    d_short = simulate(x[:4000], e[:4000], dt=DT, params=name)
    np.testing.assert_array_equal(d_short.force[:-1], d_long.force[:3999])


def test_interval_substeps_agree_with_the_global_bound_on_steady_data() -> None:
    for name in SETS:
        p = PARAMETER_SETS[name]
        for v, volt in ((0.0, 0.0), (5.0, 1.0), (20.0, 2.25)):
            counts = interval_substeps(p, DT, np.full(50, v), np.full(50, volt), volt)
            assert counts.shape == (49,)
            assert np.all(counts == auto_substeps(p, DT, v, volt, volt)), (name, v, volt)


def test_per_interval_substeps_follow_the_local_velocity() -> None:
    x, e = random_record(3000, seed=1)
    x[1500:] *= 4.0
    r = simulate(x, e, dt=DT, params="spencer_1997")
    n = r.substeps_per_interval
    assert n.shape == (2999,) and n.min() >= 4
    assert n[1500:].mean() > 2 * n[:1499].mean()
    assert r.substeps == n.max()
    fixed = simulate(x, e, dt=DT, params="spencer_1997", substeps=9)
    np.testing.assert_array_equal(fixed.substeps_per_interval, 9)
    # converged against a run at least 4x finer on every interval
    fine = simulate(x, e, dt=DT, params="spencer_1997", substeps=4 * r.substeps)
    assert nrmse(r.force, fine.force) <= 1e-3


def _reference_rk4(x, v, e, dt, counts, p):
    """Straightforward RK4 of the Spencer model (module docstring) with linear interpolation
    of x, v, E inside each interval and ``counts[k]`` sub-steps on interval k."""

    def f(t_x, t_v, t_e, s):
        y, z, u = s
        c0, c1, alpha = p.c0a + p.c0b * u, p.c1a + p.c1b * u, p.alpha_a + p.alpha_b * u
        dy = (alpha * z + c0 * t_v + p.k0 * (t_x - y)) / (c0 + c1)
        r = t_v - dy
        dz = -p.gamma * abs(r) * z * abs(z) ** (p.n - 1) - p.beta * r * abs(z) ** p.n + p.A * r
        return np.array([dy, dz, -p.eta * (u - t_e)])

    s = np.array([x[0], 0.0, e[0]])
    force = [(p.c1a + p.c1b * s[2]) * f(x[0], v[0], e[0], s)[0] + p.k1 * (x[0] - p.x0)]
    for k, m in enumerate(counts):
        h = dt / m
        for j in range(m):
            ins = [
                tuple(a[k] + t * (a[k + 1] - a[k]) for a in (x, v, e))
                for t in ((j + 0.0) / m, (j + 0.5) / m, (j + 1.0) / m)
            ]
            k1 = f(*ins[0], s)
            k2 = f(*ins[1], s + 0.5 * h * k1)
            k3 = f(*ins[1], s + 0.5 * h * k2)
            k4 = f(*ins[2], s + h * k3)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        force.append((p.c1a + p.c1b * s[2]) * f(x[k + 1], v[k + 1], e[k + 1], s)[0] + p.k1 * (x[k + 1] - p.x0))
    return np.array(force)


@pytest.mark.parametrize("n_exp", [2.0, 1.5])
def test_integrator_equals_a_reference_rk4(n_exp: float) -> None:
    p = MRDamperParams(**{**PARAMETER_SETS["spencer_1997"].to_dict(), "n": n_exp})
    x, e = random_record(300, seed=4)
    x = 2 * x
    v = np.gradient(x, DT, edge_order=2)
    r = simulate(x, e, dt=DT, params=p, velocity=v)  # per-interval sub-steps
    ref = _reference_rk4(x, v, e, DT, r.substeps_per_interval.tolist(), p)
    np.testing.assert_allclose(r.force, ref, rtol=1e-10, atol=1e-10 * np.max(np.abs(ref)))
    assert len(set(r.substeps_per_interval.tolist())) > 1  # really varying sub-steps


@pytest.mark.parametrize("name", ["c0a", "c0b", "k0", "c1a", "c1b", "k1", "alpha_a", "alpha_b", "A"])
def test_negative_physical_parameters_are_refused_by_name(name):
    p = {**PARAMETER_SETS["leva_piroddi_2002"].to_dict(), name: -1.0}
    with pytest.raises(ValueError, match=rf"MR damper parameter '{name}' must be >= 0, got -1.0"):
        resolve_params(p)


def test_zero_total_damping_and_a_non_positive_filter_rate_are_refused():
    base = PARAMETER_SETS["leva_piroddi_2002"].to_dict()
    with pytest.raises(ValueError, match=r"c0a \+ c1a > 0 .*got c0a=0.0, c1a=0.0"):
        resolve_params({**base, "c0a": 0.0, "c1a": 0.0})
    with pytest.raises(ValueError, match=r"'eta' \(voltage filter rate\) must be > 0, got 0.0"):
        resolve_params({**base, "eta": 0.0})
