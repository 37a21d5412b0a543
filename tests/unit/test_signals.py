"""Input signals: filtered noise, sines, loading-unloading, phi functions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from workbench.systems.signals import (
    MultiValued,
    as_generator,
    default_numtaps,
    filtered_noise,
    loading_unloading,
    loading_unloading_rate,
    lowpass_fir,
    sign_phi,
    sine,
    sine_rate,
    time_vector,
)

DT = 0.002


def test_same_seed_bit_identical_and_generator_equals_seed() -> None:
    a = filtered_noise(3000, dt=DT, rng=7, mean=1.1, std=0.4, clip=(0, 2.25))
    b = filtered_noise(3000, dt=DT, rng=7, mean=1.1, std=0.4, clip=(0, 2.25))
    c = filtered_noise(3000, dt=DT, rng=np.random.default_rng(7), mean=1.1, std=0.4, clip=(0, 2.25))
    assert a.tobytes() == b.tobytes() == c.tobytes()
    assert not np.array_equal(a, filtered_noise(3000, dt=DT, rng=8, mean=1.1, std=0.4, clip=(0, 2.25)))


def test_mean_std_exact_without_clip_and_clip_respected() -> None:
    x = filtered_noise(4000, dt=DT, rng=1, std=0.35)
    assert x.mean() == pytest.approx(0.0, abs=1e-12)
    assert x.std() == pytest.approx(0.35, rel=1e-12)
    x2 = filtered_noise(4500, dt=DT, rng=1, std=0.35, standardize_from=500)
    assert x2[500:].std() == pytest.approx(0.35, rel=1e-12) and x2[500:].mean() == pytest.approx(0, abs=1e-12)
    e = filtered_noise(4000, dt=DT, rng=2, mean=1.1, std=0.4, clip=(0.0, 2.25))
    assert e.min() >= 0.0 and e.max() <= 2.25
    assert e.mean() == pytest.approx(1.1, abs=0.02) and e.std() == pytest.approx(0.4, abs=0.02)


def test_spectrum_is_low_pass_at_the_cutoff() -> None:
    x = filtered_noise(40000, dt=DT, rng=3, cutoff_hz=6.0)
    f, pxx = sps.welch(x, fs=1 / DT, nperseg=4096)
    total = pxx.sum()
    assert pxx[f <= 6.0].sum() / total > 0.9
    assert pxx[f >= 12.0].sum() / total < 1e-6  # Blackman-Harris stop band (~-92 dB side lobes)


def test_fir_design() -> None:
    assert default_numtaps(6.0, DT) == 667
    h = lowpass_fir(6.0, DT)
    assert h.shape == (667,)
    assert h.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(h, h[::-1], atol=0)  # linear phase
    np.testing.assert_array_equal(h, sps.firwin(667, 6.0, window="blackmanharris", fs=500.0))
    assert lowpass_fir(20.0, DT, numtaps=101).shape == (101,)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"cutoff_hz": 250.0}, r"cutoff_hz=250.0.*Nyquist frequency 250 Hz"),
        ({"cutoff_hz": 400.0}, r"cutoff_hz=400.0"),
        ({"cutoff_hz": 0.0}, r"cutoff_hz.*0.0"),
        ({"dt": 0.0}, r"dt.*0.0"),
        ({"dt": -0.002}, r"dt.*-0.002"),
        ({"std": -1.0}, r"std.*-1.0"),
        ({"clip": (2.0, 1.0)}, r"clip"),
        ({"numtaps": 1}, r"numtaps.*1"),
    ],
)
def test_bad_noise_arguments(kwargs: dict, match: str) -> None:
    args = {"dt": DT, "rng": 0, **kwargs}
    with pytest.raises(ValueError, match=match):
        filtered_noise(100, **args)


def test_bad_rng() -> None:
    with pytest.raises(ValueError, match="seed"):
        as_generator(-1)
    with pytest.raises(ValueError, match="Generator or an int seed"):
        as_generator("abc")  # type: ignore[arg-type]


def test_sine_and_rate() -> None:
    t = time_vector(1001, 0.001)
    assert t[-1] == pytest.approx(1.0)
    x = sine(t, frequency_hz=3.0, amplitude=2.0, offset=0.5, phase=0.3)
    np.testing.assert_allclose(x, 0.5 + 2.0 * np.sin(6 * np.pi * t + 0.3))
    v = sine_rate(t, frequency_hz=3.0, amplitude=2.0, phase=0.3)
    np.testing.assert_allclose(np.gradient(x, t)[1:-1], v[1:-1], atol=2e-3 * np.abs(v).max())


@pytest.mark.parametrize("shape", ["cosine", "triangle"])
def test_loading_unloading_monotone_up_then_down(shape: str) -> None:
    period = 4.0
    t = time_vector(2001, period / 2000)
    x = loading_unloading(t, period=period, amplitude=1.5, offset=0.2, shape=shape)
    half = 1000
    assert x[0] == pytest.approx(0.2 - 1.5) and x[half] == pytest.approx(0.2 + 1.5)
    assert np.all(np.diff(x[: half + 1]) > 0)
    assert np.all(np.diff(x[half:]) < 0)
    v = loading_unloading_rate(t, period=period, amplitude=1.5, shape=shape)
    inner = np.r_[1 : half - 1, half + 2 : 2000]
    np.testing.assert_allclose(np.gradient(x, t)[inner], v[inner], atol=1e-3 * np.abs(v).max())
    with pytest.raises(ValueError, match="period"):
        loading_unloading(t, period=0.0)
    with pytest.raises(ValueError, match="'square'"):
        loading_unloading(t, period=1.0, shape="square")


def test_sign_phi_and_multivalued() -> None:
    dx = np.array([-2.0, -1e-9, 0.0, 1e-9, 3.0])
    np.testing.assert_array_equal(sign_phi(dx), [-1, -1, 0, 1, 1])
    np.testing.assert_array_equal(MultiValued()(dx), sign_phi(dx))
    m = MultiValued(up=2.0, down=-0.5, rest=0.25, eps=1e-6)
    np.testing.assert_array_equal(m(dx), [-0.5, 0.25, 0.25, 0.25, 2.0])
    assert m.values == (2.0, -0.5, 0.25)
    with pytest.raises(ValueError, match="eps"):
        MultiValued(eps=-1.0)
