"""Input signals and multi-valued functions phi(dx).

- ``filtered_noise``: low-pass filtered white Gaussian noise (FIR designed with
  ``scipy.signal.firwin``, Blackman–Harris window), scaled to a mean/std and clipped,
  as in the identification data of Martins & Aguirre (2016), section 4.
- ``sine`` / ``sine_rate``: sinusoids and their analytic derivatives.
- ``loading_unloading`` / ``loading_unloading_rate``: the quasi-static signal of
  Martins & Aguirre (2016), section 2: monotone up over half a period, monotone down
  over the other half.
- ``sign_phi`` and ``MultiValued``: phi(dx) functions (Definition 2.7 of the paper).

Every random generator takes a ``numpy.random.Generator`` or an int seed; the same
seed gives a bit-identical signal. All arrays are float64 of shape (N,).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.core.validation import as_generator, integer, positive

__all__ = [
    "as_generator",
    "time_vector",
    "default_numtaps",
    "lowpass_fir",
    "filtered_noise",
    "sine",
    "sine_rate",
    "loading_unloading",
    "loading_unloading_rate",
    "sign_phi",
    "MultiValued",
]


def _count(value: Any, name: str, minimum: int = 1) -> int:
    """``value`` as an int >= ``minimum`` (:func:`workbench.core.validation.integer`)."""
    return integer(value, name, minimum)


def time_vector(n: int, dt: float, t0: float = 0.0) -> np.ndarray:
    """``t0 + dt * arange(n)``, shape (n,)."""
    n = _count(n, "n", 0)
    dt = positive(dt, "dt")
    return float(t0) + dt * np.arange(n, dtype=float)


def default_numtaps(cutoff_hz: float, dt: float) -> int:
    """Default FIR length: ``2*round(4*fs/cutoff) + 1`` (odd, linear phase).

    The Blackman–Harris main lobe is 8 bins wide, so the transition band is about
    ``8*fs/numtaps = cutoff`` wide (from ~cutoff/2 to ~3*cutoff/2). For the paper's
    6 Hz at fs = 500 Hz this gives 667 taps.
    """
    fs = 1.0 / positive(dt, "dt")
    cutoff_hz = positive(cutoff_hz, "cutoff_hz")
    return 2 * int(round(4.0 * fs / cutoff_hz)) + 1


def lowpass_fir(cutoff_hz: float, dt: float, numtaps: int | None = None) -> np.ndarray:
    """Low-pass FIR taps (numtaps,), Blackman–Harris window, unit DC gain.

    Raises ``ValueError`` for a non-positive dt, a cut-off <= 0 or >= Nyquist (0.5/dt).
    """
    dt = positive(dt, "dt")
    cutoff = positive(cutoff_hz, "cutoff_hz")
    nyq = 0.5 / dt
    if cutoff >= nyq:
        raise ValueError(f"cutoff_hz={cutoff_hz!r} must be below the Nyquist frequency {nyq:g} Hz (dt={dt!r})")
    taps = default_numtaps(cutoff, dt) if numtaps is None else _count(numtaps, "numtaps", 3)
    from scipy.signal import firwin  # scipy.signal costs ~0.6 s to import: only where a filter is designed

    return firwin(taps, cutoff, window="blackmanharris", fs=1.0 / dt)


def filtered_noise(
    n: int,
    *,
    dt: float,
    rng: np.random.Generator | int,
    cutoff_hz: float = 6.0,
    mean: float = 0.0,
    std: float = 1.0,
    clip: Sequence[float] | None = None,
    numtaps: int | None = None,
    standardize_from: int = 0,
) -> np.ndarray:
    """Low-pass filtered white Gaussian noise, shape (n,).

    ``n + numtaps - 1`` standard normal draws are filtered by ``lowpass_fir`` keeping
    only the fully overlapped ('valid') part (no filter start-up transient); the result
    is standardised to exactly ``mean`` and ``std`` over samples ``standardize_from:``
    (e.g. the part kept after a discarded transient), then clipped to
    ``clip = (low, high)`` if given (clipping moves the realised mean/std slightly).
    """
    n = _count(n, "n", 1)
    if (
        isinstance(standardize_from, bool)
        or not isinstance(standardize_from, (int, np.integer))
        or not (0 <= standardize_from < n - 1)
    ):
        raise ValueError(f"standardize_from must be an integer in [0, n-2] = [0, {n - 2}], got {standardize_from!r}")
    h = lowpass_fir(cutoff_hz, dt, numtaps)
    try:
        mean_f, std_f = float(mean), float(std)
    except (TypeError, ValueError):
        raise ValueError(f"mean and std must be numbers, got mean={mean!r}, std={std!r}") from None
    if not math.isfinite(mean_f):
        raise ValueError(f"mean must be finite, got {mean!r}")
    if not (std_f >= 0.0 and math.isfinite(std_f)):
        raise ValueError(f"std must be non-negative and finite, got {std!r}")
    if clip is not None:
        if len(clip) != 2:
            raise ValueError(f"clip must be (low, high), got {clip!r}")
        lo, hi = float(clip[0]), float(clip[1])
        if not lo < hi:
            raise ValueError(f"clip must satisfy low < high, got {clip!r}")
    g = as_generator(rng)
    white = g.standard_normal(n + h.shape[0] - 1)
    y = np.convolve(white, h, mode="valid")
    ref = y[int(standardize_from) :]
    s = ref.std()
    y = mean_f + std_f * (y - ref.mean()) / s if s > 0 else np.full(n, mean_f)
    if clip is not None:
        y = np.clip(y, lo, hi)
    return y


def sine(t: Any, *, frequency_hz: float, amplitude: float = 1.0, phase: float = 0.0, offset: float = 0.0) -> np.ndarray:
    """``offset + amplitude*sin(2*pi*frequency_hz*t + phase)``, shape of ``t``."""
    f = positive(frequency_hz, "frequency_hz")
    t = np.asarray(t, dtype=float)
    return float(offset) + float(amplitude) * np.sin(2.0 * np.pi * f * t + float(phase))


def sine_rate(t: Any, *, frequency_hz: float, amplitude: float = 1.0, phase: float = 0.0) -> np.ndarray:
    """Analytic time derivative of ``sine``: ``2*pi*f*amplitude*cos(2*pi*f*t + phase)``."""
    f = positive(frequency_hz, "frequency_hz")
    t = np.asarray(t, dtype=float)
    w = 2.0 * np.pi * f
    return float(amplitude) * w * np.cos(w * t + float(phase))


_SHAPES = ("cosine", "triangle")


def loading_unloading(
    t: Any, *, period: float, amplitude: float = 1.0, offset: float = 0.0, shape: str = "cosine"
) -> np.ndarray:
    """Quasi-static loading–unloading signal, shape of ``t``.

    Over each period it rises monotonically from ``offset - amplitude`` to
    ``offset + amplitude`` (first half) and falls back (second half).
    ``shape="cosine"``: ``offset - amplitude*cos(2*pi*t/period)`` (smooth velocity);
    ``shape="triangle"``: constant-rate ramps (velocity jumps at the turning points).
    """
    T = positive(period, "period")
    t = np.asarray(t, dtype=float)
    if shape == "cosine":
        return float(offset) - float(amplitude) * np.cos(2.0 * np.pi * t / T)
    if shape == "triangle":
        ph = np.mod(t / T, 1.0)
        return float(offset) + float(amplitude) * (1.0 - 4.0 * np.abs(ph - 0.5))
    raise ValueError(f"unknown loading-unloading shape {shape!r}; allowed: {list(_SHAPES)}")


def loading_unloading_rate(t: Any, *, period: float, amplitude: float = 1.0, shape: str = "cosine") -> np.ndarray:
    """Analytic time derivative of ``loading_unloading`` (triangle: +-4A/T, +4A/T at the turning points' left)."""
    T = positive(period, "period")
    t = np.asarray(t, dtype=float)
    if shape == "cosine":
        return float(amplitude) * (2.0 * np.pi / T) * np.sin(2.0 * np.pi * t / T)
    if shape == "triangle":
        ph = np.mod(t / T, 1.0)
        return np.where(ph < 0.5, 4.0 * float(amplitude) / T, -4.0 * float(amplitude) / T)
    raise ValueError(f"unknown loading-unloading shape {shape!r}; allowed: {list(_SHAPES)}")


def sign_phi(dx: Any) -> np.ndarray:
    """phi(dx) = sign(dx) with sign(0) = 0, float array of the shape of ``dx``."""
    return np.sign(np.asarray(dx, dtype=float))


@dataclass(frozen=True)
class MultiValued:
    """General multi-valued function of Definition 2.7 (Martins & Aguirre 2016).

    ``phi(dx) = up`` for ``dx > eps``, ``down`` for ``dx < -eps``, ``rest`` otherwise.
    ``MultiValued(1, -1, 0, 0)`` equals ``sign_phi``.
    """

    up: float = 1.0
    down: float = -1.0
    rest: float = 0.0
    eps: float = 0.0

    def __post_init__(self) -> None:
        for name in ("up", "down", "rest", "eps"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"MultiValued.{name} must be finite, got {v!r}")
            object.__setattr__(self, name, v)
        if self.eps < 0:
            raise ValueError(f"MultiValued.eps must be >= 0, got {self.eps!r}")

    def __call__(self, dx: Any) -> np.ndarray:
        d = np.asarray(dx, dtype=float)
        return np.where(d > self.eps, self.up, np.where(d < -self.eps, self.down, self.rest))

    @property
    def values(self) -> tuple[float, float, float]:
        """(up, down, rest): the values phi can take (one equilibrium per value)."""
        return (self.up, self.down, self.rest)
