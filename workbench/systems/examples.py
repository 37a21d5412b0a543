"""Known systems for tests and demonstrations.

- :func:`known_structure_data`: the structure of the paper's identified model (19)
  driven by synthetic inputs, for exact structure-recovery checks;
- :func:`example_3_1`, :func:`example_3_2`: the models of Martins & Aguirre (2016),
  Examples 3.1 and 3.2, with x = sin(ωk) and φ = sign(Δx);
- :func:`narmax_coloured_noise`: a NARMAX system whose LS estimate is biased.
"""

from __future__ import annotations

import numpy as np

from workbench.core.dataset import Dataset
from workbench.narx.model import PolynomialNARX

#: Terms and parameters of the known-structure system (the form of the paper's eq. (19)).
KNOWN_TERMS = ("y(k-1)", "x3(k-1)", "x1(k-1)*x2(k-1)", "y(k-1)*x2(k-1)*x3(k-1)")
KNOWN_THETA = (0.85, 0.04, 0.6, -0.44)


def _lowpass(rng: np.random.Generator, n: int, cutoff: float = 0.5, taps: int = 31) -> np.ndarray:
    from scipy.signal import firwin, lfilter  # heavy import, only when test data are made

    x = lfilter(firwin(taps, cutoff), 1.0, rng.standard_normal(n + taps))[taps:]
    return x / np.max(np.abs(x))


def known_structure_data(
    n: int = 1500, seed: int | np.random.Generator = 0, noise_std: float = 0.005, transient: int = 100
) -> Dataset:
    """y(k) = 0.85 y(k-1) + 0.04 x3(k-1) + 0.6 x1(k-1)x2(k-1) - 0.44 x3(k-1)x2(k-1)y(k-1) + e(k).

    x1, x2: low-pass Gaussian (FIR, cut-off half the Nyquist frequency), max-abs 1;
    x3 = sign of such a signal;
    e: white Gaussian with std ``noise_std``. Returns a Dataset of n samples
    with inputs named x1, x2, x3 and output y.
    """
    rng = np.random.default_rng(seed)
    m = n + transient
    x1, x2 = _lowpass(rng, m), _lowpass(rng, m)
    x3 = np.sign(_lowpass(rng, m))
    e = noise_std * rng.standard_normal(m)
    y = np.zeros(m)  # equation error: e enters the recursion
    for k in range(1, m):
        y[k] = (
            0.85 * y[k - 1]
            + 0.04 * x3[k - 1]
            + 0.6 * x1[k - 1] * x2[k - 1]
            - 0.44 * x3[k - 1] * x2[k - 1] * y[k - 1]
            + e[k]
        )
    s = slice(transient, None)
    return Dataset(
        "known_structure",
        np.arange(n, dtype=float),
        {"x1": x1[s], "x2": x2[s], "x3": x3[s]},
        y[s],
        output_name="y",
        metadata={"system": "known_structure", "noise_std": noise_std},
    )


def sign_phi_of(x: np.ndarray) -> np.ndarray:
    """φ(k) = sign(x(k) - x(k-1)) with φ(0) = 0."""
    return np.sign(np.diff(np.asarray(x, dtype=float), prepend=x[0]))


def example_3_1() -> PolynomialNARX:
    """y(k) = 0.9 y(k-1) + 0.5 φ(k-1): ȳ = ±5 (Example 3.1)."""
    return PolynomialNARX("y", ["x", "phi"], ["y(k-1)", "phi(k-1)"], [0.9, 0.5])


def example_3_2() -> PolynomialNARX:
    """y(k) = 0.9 y(k-1) + 0.5 φ(k-1) + 0.25 x(k-1)^3 + 0.75: ȳ = 12.5 + 2.5x̄³ / 2.5 + 2.5x̄³."""
    return PolynomialNARX("y", ["x", "phi"], ["y(k-1)", "phi(k-1)", "x(k-1)^3", "1"], [0.9, 0.5, 0.25, 0.75])


def sine_drive(omega: float, n_periods: float = 3.0, amplitude: float = 1.0) -> np.ndarray:
    """Inputs (N, 2) = [x, φ] with x(k) = A sin(ωk), φ = sign(Δx), over ``n_periods``."""
    n = int(np.ceil(n_periods * 2 * np.pi / omega)) + 1
    x = amplitude * np.sin(omega * np.arange(n))
    return np.column_stack([x, sign_phi_of(x)])


def narmax_coloured_noise(n: int = 3000, seed: int | np.random.Generator = 0, noise_std: float = 0.5) -> Dataset:
    """y(k) = 0.5 y(k-1) + u(k-1) + e(k) + 0.8 e(k-1): LS on [y(k-1), u(k-1)] is biased."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    e = noise_std * rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.5 * y[k - 1] + u[k - 1] + e[k] + 0.8 * e[k - 1]
    return Dataset(
        "narmax", np.arange(n, dtype=float), {"x1": u}, y, output_name="y", metadata={"system": "narmax_coloured_noise"}
    )
