"""Benchmark excitations: random-phase multisines and linear sine sweeps.

Multisine (Noël & Schoukens 2016; Pintelon & Schoukens, *System
Identification: a Frequency Domain Approach*, 2012, ch. 2): one period of
``n`` samples at ``fs``; the lines k = ceil(f_lo·n/fs) .. floor(f_hi·n/fs)
(f_k = k·fs/n) carry equal amplitudes and independent phases uniform on
[0, 2π); every other line is zero; the period is scaled to the given RMS
exactly. Being band-limited below fs/2, the same sum of sines evaluated at
any multiple of fs is its exact (trigonometric) interpolation
(:meth:`Multisine.sample`).

Sine sweep (for testing): u(t) = A sin(2π (f0 t + r t²/2)), instantaneous
frequency f0 + r·t from ``f0`` to ``f1`` at ``rate`` r [Hz/s], sampled at
t = j/fs, j = 0..n-1 with n = floor((f1 - f0)/r · fs) + 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.core.validation import integer, positive

__all__ = ["Multisine", "SineSweep", "as_generator", "multisine", "output_noise", "sine_sweep"]


def as_generator(rng: Any) -> np.random.Generator:
    """An explicit ``numpy.random.Generator`` or integer seed -> Generator (None is an error)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, bool) or not isinstance(rng, (int, np.integer)):
        raise ValueError(f"rng must be a numpy Generator or an integer seed, got {rng!r}")
    return np.random.default_rng(int(rng))


def _count(v: Any, name: str) -> int:
    """``v`` as an int >= 1 (:func:`workbench.core.validation.integer`)."""
    return integer(v, name, 1)


@dataclass(frozen=True)
class Multisine:
    """One multisine period: ``lines`` (L,) excited DFT bins, ``amplitude`` per line
    (of the cosine, [N]), ``phases`` (L,) [rad]; ``n`` samples per period at ``fs`` [Hz]."""

    n: int
    fs: float
    lines: np.ndarray
    amplitude: float
    phases: np.ndarray

    @property
    def frequencies(self) -> np.ndarray:
        """Excited frequencies (L,) [Hz]."""
        return self.lines * self.fs / self.n

    def sample(self, n_periods: int = 1, upsample: int = 1) -> np.ndarray:
        """``n_periods`` periods at ``fs·upsample``, shape (n_periods·n·upsample,); exact.

        Sample ``upsample·j`` equals sample j of the ``upsample=1`` signal.
        """
        n_periods, upsample = _count(n_periods, "n_periods"), _count(upsample, "upsample")
        m = self.n * upsample
        spec = np.zeros(m // 2 + 1, dtype=complex)
        spec[self.lines] = 0.5 * m * self.amplitude * np.exp(1j * self.phases)
        period = np.fft.irfft(spec, m)
        return np.tile(period, n_periods)

    def rms(self) -> float:
        """RMS of the signal [N] (Parseval: amplitude·sqrt(L/2))."""
        return self.amplitude * math.sqrt(len(self.lines) / 2.0)


def multisine(
    rng: Any, *, n: int = 8192, fs: float = 750.0, band: tuple[float, float] = (5.0, 150.0), rms: float = 50.0
) -> Multisine:
    """Random-phase multisine with a flat amplitude spectrum over ``band`` [Hz], RMS ``rms``.

    ``rng``: Generator or seed (same seed -> bit-identical phases). Defaults: the
    benchmark's 8192 samples per period at 750 Hz, 5–150 Hz, 50 N RMS.
    """
    gen = as_generator(rng)
    n = _count(n, "n")
    fs = positive(fs, "fs")
    rms = positive(rms, "rms")
    lo, hi = (float(band[0]), float(band[1])) if len(band) == 2 else (math.nan, math.nan)
    if not (0.0 < lo < hi < fs / 2):
        raise ValueError(f"band must satisfy 0 < f_lo < f_hi < fs/2 = {fs / 2:g}, got {band!r}")
    lines = np.arange(math.ceil(lo * n / fs), math.floor(hi * n / fs) + 1)
    if lines.size == 0:
        raise ValueError(f"band {band!r} holds no DFT line of a {n}-sample period at {fs:g} Hz")
    phases = gen.uniform(0.0, 2.0 * math.pi, lines.size)
    amplitude = rms / math.sqrt(lines.size / 2.0)
    return Multisine(n, fs, lines, amplitude, phases)


@dataclass(frozen=True)
class SineSweep:
    """Linear sweep A·sin(2π(f0 t + r t²/2)) for t = j/fs, j = 0..n-1 (see the module docstring)."""

    f0: float
    f1: float
    rate: float
    amplitude: float
    fs: float

    @property
    def n(self) -> int:
        """Samples of the sweep at ``fs`` from ``f0`` to ``f1`` [Hz] at ``rate`` [Hz/s]."""
        return math.floor((self.f1 - self.f0) / self.rate * self.fs) + 1

    def sample(self, upsample: int = 1, extra: int = 0) -> np.ndarray:
        """The sweep at ``fs·upsample`` over (n + ``extra``) samples of ``fs``, continued
        analytically past its end for ``extra`` > 0; shape ((n + extra)·upsample,)."""
        upsample = _count(upsample, "upsample")
        integer(extra, "extra", 0)
        t = np.arange((self.n + int(extra)) * upsample) / (self.fs * upsample)
        return self.amplitude * np.sin(2.0 * math.pi * (self.f0 * t + 0.5 * self.rate * t * t))


def sine_sweep(
    *, f0: float = 5.0, f1: float = 150.0, rate: float = 5.0, amplitude: float = 50.0, fs: float = 750.0
) -> SineSweep:
    """Linear sine sweep from ``f0`` to ``f1`` [Hz] at ``rate`` [Hz/s], amplitude [N].

    Defaults: 5–150 Hz at 5 Hz/s (29 s, 21,751 samples at 750 Hz), 50 N peak.
    """
    f0, f1, rate = positive(f0, "f0"), positive(f1, "f1"), positive(rate, "rate")
    amplitude, fs = positive(amplitude, "amplitude"), positive(fs, "fs")
    if not f0 < f1 < fs / 2:
        raise ValueError(f"sweep needs f0 < f1 < fs/2 = {fs / 2:g}, got f0={f0}, f1={f1}")
    return SineSweep(f0, f1, rate, amplitude, fs)


def output_noise(n: int, std: float, rng: Any) -> np.ndarray:
    """Zero-mean white Gaussian noise (n,) of standard deviation ``std`` (>= 0)."""
    gen = as_generator(rng)
    std = float(std)
    if not (std >= 0.0 and math.isfinite(std)):
        raise ValueError(f"noise std must be >= 0 and finite, got {std!r}")
    return std * gen.standard_normal(int(n))
