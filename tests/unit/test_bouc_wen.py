"""The Bouc–Wen benchmark oscillator, validated independently of its integrator:
an adaptive ODE solver, the exact linear response for β = 0, and the energy balance."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal
from scipy.integrate import solve_ivp

from workbench.systems import bouc_wen as bw
from workbench.systems import excitations as ex

P = bw.resolve_params("noel_schoukens_2016")
H = 1.0 / 15000
#: (amplitude [N], frequency [Hz], phase [rad]) of a smooth test input, ramped in over 50 ms
TONES = [(60.0, 7.0, 0.3), (40.0, 31.0, 1.1), (30.0, 90.0, 2.0)]


def u_of(t):
    t = np.asarray(t, dtype=float)
    ramp = np.where(t < 0.05, 0.5 - 0.5 * np.cos(np.pi * np.clip(t, 0.0, 0.05) / 0.05), 1.0)
    return ramp * sum(a * np.sin(2 * np.pi * f * t + ph) for a, f, ph in TONES)


def rhs(t, s, p=P):
    """The benchmark ODE written out independently of the integrator (ν = 1)."""
    y, v, z = s
    zdot = p.alpha * v - p.beta * (p.gamma * abs(v) * z + p.delta * v * abs(z))
    return [v, (u_of(t) - p.c_L * v - p.k_L * y - z) / p.m_L, zdot]


@pytest.fixture(scope="module")
def reference():
    """LSODA at rtol 1e-11 over 0.3 s, cross-checked against DOP853."""
    kw = {"rtol": 1e-11, "atol": [1e-16, 1e-14, 1e-11], "dense_output": True}
    sol = solve_ivp(rhs, (0.0, 0.3), [0.0, 0.0, 0.0], method="LSODA", **kw)
    alt = solve_ivp(rhs, (0.0, 0.3), [0.0, 0.0, 0.0], method="DOP853", **{**kw, "rtol": 1e-12})
    t = np.linspace(0, 0.3, 3001)
    a, b = sol.sol(t), alt.sol(t)
    assert np.abs(a[0] - b[0]).max() < 1e-8 * np.abs(a[0]).max()
    return sol


def rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def test_parameters_and_validation():
    assert P.to_dict() == {
        "m_L": 2.0,
        "c_L": 10.0,
        "k_L": 5e4,
        "alpha": 5e4,
        "beta": 1e3,
        "gamma": 0.8,
        "delta": -1.1,
        "nu": 1.0,
    }
    with pytest.raises(ValueError, match="'m_L' must be > 0"):
        bw.resolve_params({"m_L": 0})
    with pytest.raises(ValueError, match="'c_L' must be >= 0"):
        bw.resolve_params({"c_L": -1})
    with pytest.raises(ValueError, match="'nu' must be >= 1"):
        bw.resolve_params({"nu": 0.5})
    with pytest.raises(ValueError, match=r"unknown Bouc–Wen parameter\(s\) \['mass'\]"):
        bw.resolve_params({"mass": 2})
    with pytest.raises(ValueError, match="'alpha' must be a number"):
        bw.resolve_params({"alpha": "x"})
    with pytest.raises(ValueError, match="unknown Bouc–Wen parameter set 'nope'"):
        bw.simulate(np.zeros(10), params="nope")
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.m_L = 3.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="non-finite value"):
        bw.simulate(np.array([0.0, np.nan, 1.0]))
    with pytest.raises(ValueError, match="upsample must be an integer >= 1"):
        bw.simulate(np.zeros(10), upsample=0)
    with pytest.raises(ValueError, match="unknown interpolation"):
        bw.simulate(np.zeros(10), interpolation="linear")


def test_integrator_matches_solve_ivp_with_second_order_convergence(reference):
    errors = []
    for fs in (15000, 30000, 60000):
        t = np.arange(int(0.3 * fs) + 1) / fs
        f = bw.integrate(u_of(t), 1.0 / fs)
        ref = reference.sol(t)
        errors.append((rel(f.y, ref[0]), rel(f.velocity, ref[1]), rel(f.z, ref[2])))
        np.testing.assert_allclose(f.acceleration, (u_of(t) - P.c_L * f.velocity - P.k_L * f.y - f.z) / P.m_L)
    (ey, ev, ez), (ey2, _, ez2), (ey4, _, ez4) = errors
    assert ey < 1e-4 and ev < 2e-4 and ez < 2e-4  # measured 4.9e-5, 9.1e-5 (z) at 15 kHz
    # second order (trapezoidal); the kinks of |ẏ| where ẏ changes sign cost a little
    assert 2.5 < ey / ey2 < 5.0 and 2.5 < ez / ez2 < 5.0 and ey / ey4 > 10 and ez / ez4 > 10


def test_simulate_at_750_hz_matches_solve_ivp(reference):
    dt = 1.0 / 750
    t = np.arange(226) * dt  # 0.3 s
    r = bw.simulate(u_of(t), dt=dt)
    assert r.y.shape == r.velocity.shape == r.z.shape == t.shape
    ref = reference.sol(t)
    inner = slice(0, -25)  # the decimation filters' end transient (the start is at rest)
    assert rel(r.y[inner], ref[0][inner]) < 2e-4  # measured 5.6e-5
    assert rel(r.velocity[inner], ref[1][inner]) < 5e-4  # measured 1.9e-4
    # z has kinks (ż jumps where ẏ changes sign): decimation low-passes it, so compare it filtered
    fine_t = np.arange(226 * 20) * (dt / 20)
    zf = bw.decimate(reference.sol(fine_t)[2], 20)
    assert rel(r.z[inner], zf[inner]) < 5e-4


def test_beta_zero_is_the_linear_oscillator_with_stiffness_k_plus_alpha():
    p = bw.resolve_params({"beta": 0.0})
    t = np.arange(4501) * H
    u = u_of(t)
    f = bw.integrate(u, H, p)
    np.testing.assert_allclose(f.z, p.alpha * f.y, rtol=0, atol=1e-12 * np.abs(f.z).max())
    # the trapezoidal (= Newmark average acceleration) recursion of the linear system, by matrices
    A = np.array([[0.0, 1.0], [-(p.k_L + p.alpha) / p.m_L, -p.c_L / p.m_L]])
    b = np.array([0.0, 1.0 / p.m_L])
    I2 = np.eye(2)
    M1, M0 = I2 - 0.5 * H * A, I2 + 0.5 * H * A
    x = np.zeros((t.size, 2))
    for i in range(1, t.size):
        x[i] = np.linalg.solve(M1, M0 @ x[i - 1] + 0.5 * H * b * (u[i - 1] + u[i]))
    assert rel(f.y, x[:, 0]) < 1e-10 and rel(f.velocity, x[:, 1]) < 1e-10
    # the exact continuous response (input linear between samples, matrix exponential): O(h²) away
    sys = scipy.signal.StateSpace(A, b[:, None], np.eye(2), np.zeros((2, 1)))
    errs = []
    for h in (H, H / 2):
        tt = np.arange(round(0.3 / h) + 1) * h
        fh = bw.integrate(u_of(tt), h, p)
        _, yout, _ = scipy.signal.lsim(sys, u_of(tt), tt)
        errs.append((rel(fh.y, yout[:, 0]), rel(fh.velocity, yout[:, 1])))
    assert errs[0][0] < 5e-4 and errs[0][1] < 5e-4  # measured 2.7e-4 at 15 kHz
    assert 3.5 < errs[0][0] / errs[1][0] < 4.5  # exactly second order on the smooth linear system


def test_mechanical_energy_balance_holds_to_rounding_and_to_quadrature_accuracy():
    """½mẏ² + ½k y² = ∫u ẏ − c∫ẏ² − ∫z ẏ: exact per step with midpoint values (the
    Newmark average-acceleration identity), O(h²) with trapezoidal quadrature."""
    t = np.arange(4501) * H
    f = bw.integrate(u_of(t), H)
    y, v, z, u = f.y, f.velocity, f.z, f.u
    stored = 0.5 * P.m_L * v**2 + 0.5 * P.k_L * y**2

    def mid(a):
        return 0.5 * (a[1:] + a[:-1])

    w_in = np.sum(H * mid(u) * mid(v))
    w_c = np.sum(H * P.c_L * mid(v) ** 2)
    w_z = np.sum(H * mid(z) * mid(v))
    residual = (stored[-1] - stored[0]) - (w_in - w_c - w_z)
    assert abs(residual) < 1e-11 * w_in  # measured ~1e-14 relative
    trap = np.trapezoid
    residual_trap = (stored[-1] - stored[0]) - (trap(u * v, t) - P.c_L * trap(v * v, t) - trap(z * v, t))
    assert abs(residual_trap) < 1e-4 * w_in


def test_steady_state_period_energy_and_hysteresis_loop():
    """Over one steady-state period of a multisine: ∮u dy = c∮ẏ² dt + ∮z dy, with ∮z dy > 0
    (the Bouc–Wen loop dissipates) and the state periodic."""
    ms = ex.multisine(3, n=750, fs=750.0)  # 1 s period, lines 5..150 Hz
    u = ms.sample(6, 20)
    f = bw.integrate(u, H)
    m = 750 * 20
    last, prev = slice(5 * m, 6 * m), slice(4 * m, 5 * m)
    assert rel(f.y[last], f.y[prev]) < 1e-6  # periodic after the transient
    sl = slice(5 * m - 1, 6 * m)  # m steps between samples 5m-1 and 6m-1
    y, v, z, uu = f.y[sl], f.velocity[sl], f.z[sl], f.u[sl]

    def mid(a):
        return 0.5 * (a[1:] + a[:-1])

    w_in = np.sum(mid(uu) * np.diff(y))
    w_c = P.c_L * np.sum(H * mid(v) ** 2)
    w_z = np.sum(mid(z) * np.diff(y))
    d_stored = 0.5 * P.m_L * (v[-1] ** 2 - v[0] ** 2) + 0.5 * P.k_L * (y[-1] ** 2 - y[0] ** 2)
    assert abs(w_in - w_c - w_z - d_stored) < 1e-10 * w_in
    assert w_z > 0 and w_in > 0 and abs(d_stored) < 1e-4 * w_in


def test_decimation_stages_passband_and_stopband():
    assert bw.prime_factors(20) == [5, 2, 2] and bw.prime_factors(7) == [7]
    t = np.arange(20 * 3000) / 15000
    x = np.sin(2 * np.pi * 100.0 * t) + np.sin(2 * np.pi * 5000.0 * t)
    d = bw.decimate(x, 20)
    ref = np.sin(2 * np.pi * 100.0 * t[::20])
    assert d.shape == (3000,)
    assert np.abs(d - ref)[50:-50].max() < 1e-4  # passband exact, 5 kHz removed


def test_periodic_upsampling_is_exact_for_a_multisine():
    ms = ex.multisine(11, n=512, fs=750.0)
    coarse, fine = ms.sample(2), ms.sample(2, 20)
    np.testing.assert_allclose(fine[::20], coarse, atol=1e-12)
    np.testing.assert_allclose(bw.upsample_input(coarse, 20, "periodic"), fine, atol=1e-11)
    fir = bw.upsample_input(coarse, 20, "fir")
    assert np.abs(fir - fine)[2000:-2000].max() < 1e-3 * np.abs(fine).max()


def test_multisine_excitation_spectrum_rms_and_seeds():
    ms = ex.multisine(0)
    u = ms.sample(1)
    assert u.shape == (8192,) and np.sqrt(np.mean(u**2)) == pytest.approx(50.0, rel=1e-12)
    spec = np.abs(np.fft.rfft(u)) / (8192 / 2)
    f = np.fft.rfftfreq(8192, 1 / 750)
    band = (f >= 5) & (f <= 150)
    np.testing.assert_allclose(spec[band], ms.amplitude, rtol=1e-9)  # flat over 5–150 Hz
    assert spec[~band].max() < 1e-12 * ms.amplitude
    assert ms.frequencies[0] >= 5 and ms.frequencies[-1] <= 150 and len(ms.lines) == 1584
    np.testing.assert_array_equal(ex.multisine(0).sample(2), ex.multisine(np.random.default_rng(0)).sample(2))
    assert not np.array_equal(ex.multisine(1).phases, ms.phases)
    with pytest.raises(ValueError, match="rng must be a numpy Generator or an integer seed"):
        ex.multisine(None)
    with pytest.raises(ValueError, match="band must satisfy"):
        ex.multisine(0, band=(5, 400))


def test_sine_sweep():
    sw = ex.sine_sweep(f0=5, f1=150, rate=5, amplitude=50)
    u = sw.sample()
    assert sw.n == 21751 and u.shape == (21751,) and np.abs(u).max() <= 50
    fine = sw.sample(20, extra=3)
    assert fine.shape == ((21751 + 3) * 20,)
    np.testing.assert_allclose(fine[::20][:21751], u, atol=1e-9)
    # instantaneous frequency from zero crossings near t = 10 s: 5 + 5·10 = 55 Hz
    t = np.arange(fine.size) / 15000
    seg = (t > 9.9) & (t < 10.1)
    crossings = np.flatnonzero(np.diff(np.signbit(fine[seg])))
    assert (len(crossings) / 2) / 0.2 == pytest.approx(55.0, rel=0.03)
    with pytest.raises(ValueError, match="f0 < f1 < fs/2"):
        ex.sine_sweep(f0=200, f1=100)


def test_multisine_record_steady_state_output_level_noise_and_determinism():
    ms = ex.multisine(0)
    rec = bw.multisine_record(ms, 1, transient_periods=1, noise_std=bw.TRAINING_NOISE_STD, rng=5)
    assert rec.u.shape == rec.y.shape == rec.z.shape == (8192,)
    np.testing.assert_allclose(rec.u, ms.sample(1), atol=1e-12)
    # the benchmark's output level for RMS 50 N: std(y) ≈ 6.6e-4 m (measured 6.63e-4 with seed 0)
    assert 6.0e-4 < rec.y_clean.std() < 7.2e-4
    noise = rec.y - rec.y_clean
    assert noise.std() == pytest.approx(8e-6, rel=0.05) and abs(noise.mean()) < 5e-7
    again = bw.multisine_record(ex.multisine(0), 1, noise_std=bw.TRAINING_NOISE_STD, rng=5)
    np.testing.assert_array_equal(again.y, rec.y)
    with pytest.raises(ValueError, match="rng must be"):
        bw.multisine_record(ms, 1, noise_std=1e-6)


def test_sweep_record_starts_at_rest():
    sw = ex.sine_sweep(f0=5, f1=60, rate=40)
    rec = bw.sweep_record(sw)
    assert rec.y.shape == (sw.n,) and np.array_equal(rec.y, rec.y_clean)
    direct = bw.simulate(sw.sample(), interpolation="fir")
    assert rel(rec.y[:-30], direct.y[:-30]) < 1e-3  # FIR-upsampled samples vs the exact fine sweep


@pytest.mark.parametrize(("h", "scale"), [(1e-5, 1e4), (1e-3, 100.0), (5e-3, 1.0), (5e-3, 100.0), (1e-3, 1e4)])
def test_compiled_nu1_steps_equal_the_cpython_steps_bit_for_bit(h, scale):
    """Every state of the compiled steps equals the CPython steps' exactly, including steps through the other
    sign regions and Newton's fallback (coarse h, large forces), and a non-converging step is named alike."""
    p = bw.resolve_params("noel_schoukens_2016")
    u = np.random.default_rng(1).standard_normal(20000) * scale
    try:
        ref = np.array(cpython_steps_nu1(u.tolist(), h, p, 0.0, 0.0, 0.0))
    except ArithmeticError as exc:
        at = str(exc).split("sample ")[1].split(" ")[0]
        with pytest.raises(ArithmeticError, match=f"did not converge at sample {at}$"):
            bw._steps_nu1(u, h, p, 0.0, 0.0, 0.0)
        return
    np.testing.assert_array_equal(bw._steps_nu1(u, h, p, 0.0, 0.0, 0.0), ref)


def test_closed_form_nu1_equals_newtons_method_to_its_tolerance():
    """The compiled closed form and the general Newton path (ν = 1 given to it) integrate the same record."""
    p = bw.resolve_params("noel_schoukens_2016")
    u = 40.0 * np.sin(np.linspace(0.0, 60.0, 30001)) + np.random.default_rng(2).standard_normal(30001)
    h = 1.0 / 15000.0
    closed = bw._steps_nu1(u, h, p, 0.0, 0.0, 0.0)
    newton = np.array(bw._steps_newton(u.tolist(), h, p, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(closed, newton, rtol=1e-7, atol=1e-12 * np.abs(newton).max())


# -- the ν = 1 steps as they were written in CPython before they were compiled: the reference of the
# -- compiled kernel (workbench.systems._newmark), which must reproduce them bit for bit


def cpython_steps_nu1(
    uu: list[float], h: float, p: bw.BoucWenParams, y: float, v: float, z: float
) -> tuple[list[float], list[float], list[float], list[float]]:
    """The trapezoidal steps for ν = 1, z₁ in closed form.

    Within a sign region s_v = sgn v₁, s_z = sgn z₁, ż = v (α - κ z) with κ = β (γ s_v + δ s_z), so
    F(z₁) = z₁ - z₀ - h/2 (ż₀ + (A - B z₁)(α - κ z₁)) is a quadratic q₂ z₁² + q₁ z₁ + q₀ with
    q₂ = -h/2 B κ, q₁ = 1 + h/2 (A κ + B α), q₀ = -(z₀ + h/2 (ż₀ + A α)); its root near -q₀/q₁ is
    -2 q₀ / (q₁ + sqrt(q₁² - 4 q₂ q₀)) (no cancellation). The region is guessed from the explicit Euler
    predictor and checked; a step whose guess is inconsistent (a sign change of v or z within it) tries
    the other regions, and falls back to Newton's method (:func:`_newton_z`) if none is consistent.
    """
    m, c, k, al, be, ga, de = p.m_L, p.c_L, p.k_L, p.alpha, p.beta, p.gamma, p.delta
    n = len(uu)
    ys, vs, zs, acc = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
    a = (uu[0] - c * v - k * y - z) / m
    ys[0], vs[0], zs[0], acc[0] = y, v, z, a
    h2, hm, D, B = bw._step_constants(h, p)
    kappa = {(sv, sz): be * (ga * sv + de * sz) for sv in (1.0, -1.0) for sz in (1.0, -1.0)}
    k_pp, k_pm, k_mp, k_mm = kappa[1.0, 1.0], kappa[1.0, -1.0], kappa[-1.0, 1.0], kappa[-1.0, -1.0]
    # A = (v + h/2 a + h/(2m) (u - k y - k h/2 v)) / D, expanded
    cv, ca, cu, cy = (1.0 - hm * k * h2) / D, h2 / D, hm / D, hm * k / D
    h2B, h2al, Bal = h2 * B, h2 * al, B * al
    sqrt, nan = math.sqrt, math.nan
    for i in range(1, n):
        g0 = al * v - be * (ga * (v if v >= 0.0 else -v) * z + de * v * (z if z >= 0.0 else -z))
        ui = uu[i]
        A = v * cv + a * ca + ui * cu - y * cy
        q0 = -(z + h2 * g0 + h2al * A)
        zp = z + h * g0
        sv = 1.0 if A - B * zp >= 0.0 else -1.0
        if zp >= 0.0:
            sz, kp = 1.0, (k_pp if sv > 0.0 else k_mp)
        else:
            sz, kp = -1.0, (k_pm if sv > 0.0 else k_mm)
        q1 = 1.0 + h2 * (A * kp + Bal)
        disc = q1 * q1 + 4.0 * h2B * kp * q0
        z1 = -2.0 * q0 / (q1 + sqrt(disc)) if disc >= 0.0 and q1 > 0.0 else nan
        v1 = A - B * z1
        if not (z1 * sz >= 0.0 and v1 * sv >= 0.0):  # the guessed region was wrong (or NaN)
            z1 = cpython_other_regions(A, B, q0, h2, al, kappa, (sv, sz))
            if z1 is None:
                z1 = cpython_newton_z(A, B, z + h2 * g0, zp, h2, p, i)
            v1 = A - B * z1
        y1 = y + h2 * (v + v1)
        a = (ui - c * v1 - k * y1 - z1) / m
        y, v, z = y1, v1, z1
        ys[i], vs[i], zs[i], acc[i] = y, v, z, a
    return ys, vs, zs, acc


def cpython_other_regions(
    A: float, B: float, q0: float, h2: float, al: float, kappa: dict, tried: tuple
) -> float | None:
    """The closed-form root in the first sign region (other than ``tried``) that is consistent, else None."""
    for region, kp in kappa.items():
        if region == tried:
            continue
        sv, sz = region
        q2 = -h2 * B * kp
        q1 = 1.0 + h2 * (A * kp + B * al)
        disc = q1 * q1 - 4.0 * q2 * q0
        if disc < 0.0 or q1 <= 0.0:
            continue
        z1 = -2.0 * q0 / (q1 + math.sqrt(disc))
        if z1 * sz >= 0.0 and (A - B * z1) * sv >= 0.0:
            return z1
    return None


def cpython_newton_z(A: float, B: float, rhs: float, z1: float, h2: float, p: bw.BoucWenParams, i: int) -> float:
    """z₁ of one step by Newton's method from ``z1`` (ν = 1): F(z₁) = z₁ - rhs - h/2 ż(A - B z₁, z₁)."""
    al, be, ga, de = p.alpha, p.beta, p.gamma, p.delta
    fabs, copysign = abs, math.copysign
    for _ in range(bw.MAX_NEWTON):
        v1 = A - B * z1
        g1 = al * v1 - be * (ga * fabs(v1) * z1 + de * v1 * fabs(z1))
        dgv = al - be * (ga * copysign(1.0, v1) * z1 + de * fabs(z1))
        dgz = -be * (ga * fabs(v1) + de * v1 * copysign(1.0, z1))
        dz = (z1 - rhs - h2 * g1) / (1.0 - h2 * (dgz - B * dgv))
        z1 -= dz
        if fabs(dz) <= bw.NEWTON_TOL * fabs(z1) or dz == 0.0:
            return z1
    raise ArithmeticError(f"Bouc–Wen Newton step did not converge at sample {i} (|dz|={fabs(dz):.3g})")
