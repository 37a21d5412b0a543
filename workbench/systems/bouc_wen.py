"""Bouc–Wen oscillator of the Noël & Schoukens (2016) hysteretic benchmark.

(Longer than most modules: the parameter table, the Newmark/Newton integrator and the benchmark's
interpolation/decimation chain belong together; splitting them would separate a simulator from its
sampling contract.)

A single-degree-of-freedom oscillator with a Bouc–Wen hysteretic force (input
force u [N], output displacement y [m], hysteretic force z [N]; ``docs/design.md``)::

    m_L ÿ + c_L ẏ + k_L y + z = u
    ż = α ẏ − β (γ |ẏ| |z|^(ν−1) z + δ ẏ |z|^ν)

J. P. Noël, M. Schoukens, "Hysteretic benchmark with a dynamic nonlinearity",
Workshop on Nonlinear System Identification Benchmarks, Brussels, 2016;
M. Schoukens, J. P. Noël, IFAC World Congress 2017, 448–453.

Simulation (:func:`simulate`), as the benchmark specifies: the input given at
``dt`` (750 Hz) is upsampled by ``upsample`` (20, i.e. 15 kHz), integrated by
the Newmark average-acceleration method, low-pass filtered and decimated back to
``dt`` by zero-phase FIR stages over the prime factors of ``upsample``
(20 = 2·2·5, :func:`decimate`; Kaiser-window FIRs of 40·q + 1 taps).

Upsampling (a choice; the benchmark generates its excitations at the high
rate): ``interpolation="fir"`` (default) is band-limited polyphase FIR
interpolation (:func:`scipy.signal.resample_poly`, Kaiser window), accurate for
content well below the Nyquist frequency of ``dt`` (the benchmark's excitations
stop at 150 Hz of 375 Hz) except within about 20 samples of the record's ends;
``"periodic"`` is exact trigonometric (FFT) interpolation, for records holding
a whole number of periods of a periodic excitation (a multisine sampled at the
fine rate is exactly this). The excitation generators of
:mod:`workbench.systems.excitations` produce the fine-rate input directly and
call :func:`simulate_fine`.

Integrator (:func:`integrate`): Newmark with γ_N = 1/2, β_N = 1/4 (average
acceleration) for the mechanical part is the trapezoidal rule for (y, ẏ); z is
advanced by the trapezoidal rule too, so the step is the implicit trapezoidal
rule (A-stable, second order) for the state (y, ẏ, z). With v₁ eliminated
(v₁ = A − B z₁, linear), each step solves one scalar equation
z₁ − z₀ − h/2 (ż(v₀, z₀) + ż(v₁, z₁)) = 0 to rounding: for ν = 1 (the benchmark) in closed form
(a quadratic within each sign region of v₁ and z₁; about 1 µs per step, 2× the Newton loop), else by
Newton's method.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from workbench.core.lazy import import_module, lazy
from workbench.core.validation import positive, signal_1d
from workbench.systems.excitations import Multisine, SineSweep, output_noise

scipy_signal = lazy("scipy.signal")  # ~1.1 s to import: only the decimation needs it

__all__ = [
    "PARAMETER_SETS",
    "TRAINING_NOISE_STD",
    "BenchmarkRecord",
    "BoucWenParams",
    "BoucWenResponse",
    "FineResponse",
    "decimate",
    "integrate",
    "multisine_record",
    "prime_factors",
    "resolve_params",
    "simulate",
    "simulate_fine",
    "sweep_record",
    "upsample_input",
]

#: Newton iterations per step before the step is reported as failed.
MAX_NEWTON = 50
#: Newton stops once |Δz| <= NEWTON_TOL·(|z₁| + |z₀|): convergence is quadratic (F is
#: piecewise quadratic in z₁ for ν = 1, F' ≈ 1), so the error left is ~|Δz|² ≪ rounding,
#: and at most ~1e-3·|Δz| where an iterate crosses a kink of |ẏ| or |z|.
NEWTON_TOL = 1e-9
#: integration steps per chunk (between progress calls; the state carries over exactly)
CHUNK = 1 << 16


@dataclass(frozen=True)
class BoucWenParams:
    """Bouc–Wen oscillator parameters (SI units).

    ``m_L`` [kg] > 0, ``c_L`` [N s/m] >= 0, ``k_L`` [N/m] >= 0, ``alpha`` [N/m] > 0,
    ``beta`` [1/m] >= 0, ``gamma``, ``delta`` (dimensionless for ν = 1), ``nu`` >= 1.
    """

    m_L: float
    c_L: float
    k_L: float
    alpha: float
    beta: float
    gamma: float
    delta: float
    nu: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool):
                raise ValueError(f"Bouc–Wen parameter {f.name!r} must be a number, got {value!r}")
            try:
                fv = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"Bouc–Wen parameter {f.name!r} must be a number, got {value!r}") from None
            if not math.isfinite(fv):
                raise ValueError(f"Bouc–Wen parameter {f.name!r} must be finite, got {value!r}")
            object.__setattr__(self, f.name, fv)
        for name in ("m_L", "alpha"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Bouc–Wen parameter {name!r} must be > 0, got {getattr(self, name)}")
        for name in ("c_L", "k_L", "beta"):
            if getattr(self, name) < 0:
                raise ValueError(f"Bouc–Wen parameter {name!r} must be >= 0, got {getattr(self, name)}")
        if self.nu < 1:
            raise ValueError(f"Bouc–Wen parameter 'nu' must be >= 1 (Newton step needs a smooth |z|^nu), got {self.nu}")

    def to_dict(self) -> dict[str, float]:
        """Plain ``{name: float}`` mapping (JSON friendly)."""
        return asdict(self)


PARAMETER_SETS: Mapping[str, BoucWenParams] = {
    "noel_schoukens_2016": BoucWenParams(
        m_L=2.0, c_L=10.0, k_L=5e4, alpha=5e4, beta=1e3, gamma=0.8, delta=-1.1, nu=1.0
    ),
}

_PARAM_NAMES = tuple(f.name for f in fields(BoucWenParams))


def resolve_params(params: str | BoucWenParams | Mapping[str, Any]) -> BoucWenParams:
    """A set name, a ``BoucWenParams`` or a mapping -> ``BoucWenParams``.

    A mapping overrides the ``noel_schoukens_2016`` values key by key; unknown
    set names or keys raise ValueError naming them and the allowed ones.
    """
    if isinstance(params, BoucWenParams):
        return params
    if isinstance(params, str):
        try:
            return PARAMETER_SETS[params]
        except KeyError:
            raise ValueError(f"unknown Bouc–Wen parameter set {params!r}; allowed: {sorted(PARAMETER_SETS)}") from None
    if isinstance(params, Mapping):
        given = {str(k): v for k, v in params.items()}
        unknown = sorted(set(given) - set(_PARAM_NAMES))
        if unknown:
            raise ValueError(f"unknown Bouc–Wen parameter(s) {unknown}; allowed: {list(_PARAM_NAMES)}")
        return BoucWenParams(**{**PARAMETER_SETS["noel_schoukens_2016"].to_dict(), **given})
    raise ValueError(
        f"params must be a parameter-set name {sorted(PARAMETER_SETS)}, a mapping or "
        f"BoucWenParams, got {type(params).__name__}"
    )


@dataclass(frozen=True)
class FineResponse:
    """Integrator output at the fine step ``h``; arrays (n,): ``y`` [m], ``velocity`` [m/s],
    ``acceleration`` [m/s²], ``z`` [N], ``u`` [N] (the input used)."""

    y: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    z: np.ndarray
    u: np.ndarray
    h: float


@dataclass(frozen=True)
class BoucWenResponse:
    """Simulated record sampled at ``dt``; arrays (N,): ``y`` displacement [m],
    ``velocity`` [m/s], ``z`` hysteretic force [N], ``u`` input [N]."""

    y: np.ndarray
    velocity: np.ndarray
    z: np.ndarray
    u: np.ndarray
    dt: float
    upsample: int
    params: BoucWenParams


def integrate(
    u: Any,
    h: float,
    params: str | BoucWenParams | Mapping[str, Any] = "noel_schoukens_2016",
    *,
    y0: float = 0.0,
    v0: float = 0.0,
    z0: float = 0.0,
    progress: Callable[[int], None] | None = None,
) -> FineResponse:
    """Newmark average-acceleration integration at step ``h`` [s] of input ``u`` (n,) [N].

    Returns the states at the input's sample times (see the module docstring for
    the scheme). Initial state (``y0``, ``v0``, ``z0``), at rest by default. For ν = 1 (the
    benchmark) each step's scalar equation is solved in closed form (:func:`_steps_nu1`, compiled), else
    by Newton's method (:func:`_steps_newton`); both to rounding. The steps run in chunks of
    :data:`CHUNK`; ``progress(steps)`` is called after each (steps done in it).
    """
    u = signal_1d(u, "u", min_samples=2)
    h = positive(h, "h")
    p = resolve_params(params)
    n = u.shape[0]
    out = np.empty((4, n))  # y, v, z, acceleration
    state = (float(y0), float(v0), float(z0))
    for lo in range(0, n - 1, CHUNK):  # chunks overlap by one sample: its state starts the next chunk
        hi = min(n, lo + CHUNK + 1)
        if p.nu == 1.0:
            part = _steps_nu1(u[lo:hi], h, p, *state)
        else:
            part = np.array(_steps_newton(u[lo:hi].tolist(), h, p, *state))
        first = 0 if lo == 0 else 1
        out[:, lo + first : hi] = part[:, first:]
        state = (float(out[0, hi - 1]), float(out[1, hi - 1]), float(out[2, hi - 1]))
        if progress is not None:
            progress(hi - 1 - lo)
    return FineResponse(out[0].copy(), out[1].copy(), out[3].copy(), out[2].copy(), u, h)


def _step_constants(h: float, p: BoucWenParams) -> tuple[float, float, float, float]:
    """(h/2, h/(2m), D, B) of the step: v₁ = A - B z₁ with D = 1 + h c/(2m) + h² k/(4m), B = h/(2m D)."""
    h2 = 0.5 * h
    hm = h / (2.0 * p.m_L)
    D = 1.0 + h * p.c_L / (2.0 * p.m_L) + h * h * p.k_L / (4.0 * p.m_L)
    return h2, hm, D, hm / D


def _steps_newton(
    uu: list[float], h: float, p: BoucWenParams, y: float, v: float, z: float
) -> tuple[list[float], list[float], list[float], list[float]]:
    """The trapezoidal steps for any ν >= 1, z₁ by Newton's method (to :data:`NEWTON_TOL`)."""
    m, c, k, al, be, ga, de, nu = p.m_L, p.c_L, p.k_L, p.alpha, p.beta, p.gamma, p.delta, p.nu
    n = len(uu)
    ys, vs, zs, acc = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
    a = (uu[0] - c * v - k * y - z) / m
    ys[0], vs[0], zs[0], acc[0] = y, v, z, a
    h2, hm, D, B = _step_constants(h, p)
    nu1 = nu - 1.0
    eps = NEWTON_TOL
    fabs, copysign = abs, math.copysign
    for i in range(1, n):
        az = fabs(z)
        zn = az**nu1 if nu1 else 1.0
        g0 = al * v - be * (ga * fabs(v) * zn * z + de * v * zn * az)
        A = (v + h2 * a + hm * (uu[i] - k * y - k * h2 * v)) / D
        rhs = z + h2 * g0
        z1 = z + h * g0  # explicit Euler predictor
        for _ in range(MAX_NEWTON):
            v1 = A - B * z1
            az1 = fabs(z1)
            zn1 = az1**nu1 if nu1 else 1.0
            av1 = fabs(v1)
            g1 = al * v1 - be * (ga * av1 * zn1 * z1 + de * v1 * zn1 * az1)
            dgv = al - be * (ga * copysign(1.0, v1) * zn1 * z1 + de * zn1 * az1)
            dgz = -be * nu * zn1 * (ga * av1 + de * v1 * copysign(1.0, z1))
            F = z1 - rhs - h2 * g1
            dz = F / (1.0 - h2 * (dgz - B * dgv))
            z1 -= dz
            if fabs(dz) <= eps * (fabs(z1) + fabs(z)) or dz == 0.0:
                break
        else:
            raise ArithmeticError(f"Bouc–Wen Newton step did not converge at sample {i} (|dz|={fabs(dz):.3g})")
        v1 = A - B * z1
        y1 = y + h2 * (v + v1)
        a = (uu[i] - c * v1 - k * y1 - z1) / m
        y, v, z = y1, v1, z1
        ys[i], vs[i], zs[i], acc[i] = y, v, z, a
    return ys, vs, zs, acc


def _steps_nu1(u: np.ndarray, h: float, p: BoucWenParams, y: float, v: float, z: float) -> np.ndarray:
    """The trapezoidal steps for ν = 1, z₁ in closed form, compiled (:mod:`workbench.systems._newmark`):
    the states (4, n) y, v, z and the acceleration from (y, v, z) at u[0].

    Within a sign region s_v = sgn v₁, s_z = sgn z₁, ż = v (α - κ z) with κ = β (γ s_v + δ s_z), so
    F(z₁) = z₁ - z₀ - h/2 (ż₀ + (A - B z₁)(α - κ z₁)) is a quadratic q₂ z₁² + q₁ z₁ + q₀ with
    q₂ = -h/2 B κ, q₁ = 1 + h/2 (A κ + B α), q₀ = -(z₀ + h/2 (ż₀ + A α)); its root near -q₀/q₁ is
    -2 q₀ / (q₁ + sqrt(q₁² - 4 q₂ q₀)) (no cancellation). The region is guessed from the explicit Euler
    predictor and checked; a step whose guess is inconsistent (a sign change of v or z within it) tries
    the other regions, and falls back to Newton's method if none is consistent (ArithmeticError naming the
    sample if that does not converge either).
    """
    steps_nu1 = import_module("workbench.systems._newmark").steps_nu1  # numba: with the first oscillator record

    h2, hm, D, B = _step_constants(h, p)
    out = np.empty((4, u.shape[0]))
    consts = (p.m_L, p.c_L, p.k_L, p.alpha, p.beta, p.gamma, p.delta)
    uc = np.ascontiguousarray(u, dtype=float)
    at = steps_nu1(uc, h2, hm, D, B, *consts, y, v, z, NEWTON_TOL, MAX_NEWTON, out[0], out[1], out[2], out[3])
    if at >= 0:
        raise ArithmeticError(f"Bouc–Wen Newton step did not converge at sample {at}")
    return out


def prime_factors(n: int) -> list[int]:
    """Prime factors of ``n`` >= 1 in descending order: 20 -> [5, 2, 2]."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"upsample must be an integer >= 1, got {n!r}")
    out, d, n = [], 2, int(n)
    while d * d <= n:
        while n % d == 0:
            out.append(d)
            n //= d
        d += 1
    if n > 1:
        out.append(n)
    return sorted(out, reverse=True)


#: Kaiser-window parameter of the interpolation and decimation FIR filters (passband
#: ripple and stopband attenuation about 1e-5 / -86 dB; scipy's default Hamming
#: window has a 0.2 % passband ripple, visible against solve_ivp).
KAISER_BETA = 8.6
#: Filter half-length per unit of rate change: 40·q + 1 taps for a factor q stage.
HALF_LENGTH = 20


def _lowpass(q: int) -> np.ndarray:
    """Linear-phase low-pass FIR (2·HALF_LENGTH·q + 1 taps), cutoff at 1/q of the Nyquist frequency."""
    return scipy_signal.firwin(2 * HALF_LENGTH * q + 1, 1.0 / q, window=("kaiser", KAISER_BETA))


def decimate(x: Any, factor: int) -> np.ndarray:
    """Low-pass and downsample (n,) -> (ceil(n/factor),) in zero-phase FIR stages.

    One stage per prime factor q, the smallest first (20: 2, 2, 5), each a
    zero-phase Kaiser-window FIR (:func:`_lowpass`, cutoff at the stage's output
    Nyquist frequency) applied by :func:`scipy.signal.resample_poly` (what
    ``scipy.signal.decimate(x, q, ftype=dlti(fir), zero_phase=True)`` does); output sample j is fine
    sample ``factor·j``. The record is zero-extended at both ends, so the first
    and last ~ HALF_LENGTH samples of the output carry filter transients.
    """
    out = np.asarray(x, dtype=float)
    for q in sorted(prime_factors(factor)):
        out = scipy_signal.resample_poly(out, 1, q, window=_lowpass(q))
    return out


def upsample_input(u: Any, factor: int, interpolation: str = "fir") -> np.ndarray:
    """Input at the fine rate, (n·factor,): sample ``factor·j`` is at the time of ``u[j]``.

    ``"fir"``: :func:`scipy.signal.resample_poly` with the Kaiser-window FIR of
    :func:`_lowpass` (band-limited; zero-extended beyond the record's ends);
    ``"periodic"``: FFT interpolation, exact for a whole number of periods of a
    band-limited periodic signal (u[j] preserved exactly up to rounding).
    """
    u = signal_1d(u, "u", min_samples=2)
    prime_factors(factor)
    if factor == 1:
        return u.copy()
    if interpolation == "fir":
        return scipy_signal.resample_poly(u, factor, 1, window=_lowpass(factor))
    if interpolation == "periodic":
        n = u.shape[0]
        U = np.fft.rfft(u)
        if n % 2 == 0:  # split the Nyquist bin so the interpolant is real and symmetric
            U[-1] *= 0.5
        return np.fft.irfft(U, n * factor) * factor
    raise ValueError(f"unknown interpolation {interpolation!r}; allowed: ['fir', 'periodic']")


def simulate_fine(
    u_fine: Any,
    *,
    dt: float = 1 / 750,
    params: str | BoucWenParams | Mapping[str, Any] = "noel_schoukens_2016",
    upsample: int = 20,
    n_out: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> BoucWenResponse:
    """Integrate a fine-rate input (step ``dt/upsample``) and decimate to ``dt``.

    ``n_out`` keeps the first ``n_out`` decimated samples (default all); ``progress``: see
    :func:`integrate`. The
    decimation filters see zeros beyond the record: the last ~20 samples at
    ``dt`` are filter transients unless the input was extended past ``n_out``.
    """
    dt = positive(dt, "dt")
    prime_factors(upsample)
    p = resolve_params(params)
    fine = integrate(u_fine, dt / upsample, p, progress=progress)
    n = -(-fine.y.shape[0] // upsample)
    n_out = n if n_out is None else int(n_out)
    if not 1 <= n_out <= n:
        raise ValueError(f"n_out must be in 1..{n}, got {n_out}")
    out = [decimate(s, upsample)[:n_out] for s in (fine.y, fine.velocity, fine.z)]
    return BoucWenResponse(out[0], out[1], out[2], fine.u[::upsample][:n_out].copy(), dt, int(upsample), p)


def simulate(
    u: Any,
    *,
    dt: float = 1 / 750,
    params: str | BoucWenParams | Mapping[str, Any] = "noel_schoukens_2016",
    upsample: int = 20,
    interpolation: str = "fir",
) -> BoucWenResponse:
    """Simulate the benchmark oscillator for input force ``u`` (N,) [N] sampled at ``dt`` [s].

    Upsample by ``upsample`` (``interpolation``: see the module docstring),
    integrate at ``dt/upsample`` from rest, decimate back; returns y, velocity, z (N,).
    """
    u = signal_1d(u, "u", min_samples=2)
    fine = upsample_input(u, upsample, interpolation)
    res = simulate_fine(fine, dt=dt, params=params, upsample=upsample, n_out=u.shape[0])
    return BoucWenResponse(res.y, res.velocity, res.z, u.copy(), res.dt, res.upsample, res.params)


#: Output noise std [m] of the benchmark's training data.
TRAINING_NOISE_STD = 8e-6
#: Samples (at ``dt``) simulated past a record's end and dropped, so that the
#: decimation filters' end transients (about 25 samples for 20 = 2·2·5) fall outside it.
GUARD = 64


@dataclass(frozen=True)
class BenchmarkRecord:
    """A benchmark-like record at ``dt``; arrays (N,): input ``u`` [N], measured ``y`` [m]
    (``y_clean`` + noise of std ``noise_std``), ``y_clean``, ``velocity`` [m/s], ``z`` [N]."""

    u: np.ndarray
    y: np.ndarray
    y_clean: np.ndarray
    velocity: np.ndarray
    z: np.ndarray
    dt: float
    noise_std: float
    description: str


def _noisy(res: BoucWenResponse, keep: slice, noise_std: float, rng: Any, description: str) -> BenchmarkRecord:
    y = res.y[keep]
    noise = output_noise(y.shape[0], noise_std, rng) if noise_std > 0 else np.zeros_like(y)
    return BenchmarkRecord(
        res.u[keep].copy(),
        y + noise,
        y.copy(),
        res.velocity[keep].copy(),
        res.z[keep].copy(),
        res.dt,
        float(noise_std),
        description,
    )


def multisine_record(
    excitation: Any,
    n_periods: int,
    *,
    transient_periods: int = 1,
    noise_std: float = 0.0,
    rng: Any = None,
    params: str | BoucWenParams | Mapping[str, Any] = "noel_schoukens_2016",
    upsample: int = 20,
    progress: Callable[[int], None] | None = None,
) -> BenchmarkRecord:
    """Steady-state response to ``n_periods`` periods of a :class:`~workbench.systems.excitations.Multisine`.

    The exact fine-rate multisine is simulated from rest over ``transient_periods``
    + ``n_periods`` periods (+ :data:`GUARD` samples), decimated, and the transient
    periods and the guard are dropped: N = n_periods·excitation.n samples.
    Output noise of std ``noise_std`` (:data:`TRAINING_NOISE_STD` for training
    data) needs an explicit ``rng`` (Generator or seed). ``progress``: see :func:`integrate`.
    """
    if not isinstance(excitation, Multisine):
        raise ValueError(f"excitation must be a Multisine, got {type(excitation).__name__}")
    if (
        isinstance(transient_periods, bool)
        or not isinstance(transient_periods, (int, np.integer))
        or transient_periods < 0
    ):
        raise ValueError(f"transient_periods must be an integer >= 0, got {transient_periods!r}")
    dt = 1.0 / excitation.fs
    total = transient_periods + n_periods
    fine = excitation.sample(total + 1, upsample)[: (total * excitation.n + GUARD) * upsample]
    res = simulate_fine(fine, dt=dt, params=params, upsample=upsample, n_out=total * excitation.n, progress=progress)
    keep = slice(transient_periods * excitation.n, total * excitation.n)
    return _noisy(
        res,
        keep,
        noise_std,
        rng,
        f"multisine {n_periods} x {excitation.n} samples, {transient_periods} transient period(s) dropped",
    )


def sweep_record(
    sweep: Any,
    *,
    noise_std: float = 0.0,
    rng: Any = None,
    params: str | BoucWenParams | Mapping[str, Any] = "noel_schoukens_2016",
    upsample: int = 20,
    progress: Callable[[int], None] | None = None,
) -> BenchmarkRecord:
    """Response from rest to a :class:`~workbench.systems.excitations.SineSweep` (exact at the
    fine rate, continued for :data:`GUARD` samples past the end, which are dropped); ``progress``: see
    :func:`integrate`."""
    if not isinstance(sweep, SineSweep):
        raise ValueError(f"sweep must be a SineSweep, got {type(sweep).__name__}")
    res = simulate_fine(
        sweep.sample(upsample, extra=GUARD),
        dt=1.0 / sweep.fs,
        params=params,
        upsample=upsample,
        n_out=sweep.n,
        progress=progress,
    )
    return _noisy(
        res,
        slice(0, sweep.n),
        noise_std,
        rng,
        f"sine sweep {sweep.f0:g}-{sweep.f1:g} Hz at {sweep.rate:g} Hz/s, {sweep.amplitude:g} N",
    )
