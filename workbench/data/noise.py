"""Additive Gaussian measurement noise, std a fraction of each channel's std."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from workbench.core.validation import as_generator


def add_noise(
    measured: Mapping[str, np.ndarray],
    fractions: Mapping[str, float],
    rng: np.random.Generator | int,
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Add zero-mean Gaussian noise, std = ``fractions[ch] * std(measured[ch])``.

    Every channel of ``measured`` (in its order) gets its own child generator
    (``Generator.spawn``), so the noise of one channel does not depend on the
    fractions of the others. Returns (noisy channels, absolute noise std per channel).
    """
    unknown = [k for k in fractions if k not in measured]
    if unknown:
        raise ValueError(f"noise given for unknown channel(s) {unknown}; measured channels: {list(measured)}")
    g = as_generator(rng)
    children = g.spawn(len(measured))
    out: dict[str, np.ndarray] = {}
    stds: dict[str, float] = {}
    for child, (key, arr) in zip(children, measured.items()):
        a = np.asarray(arr, dtype=float)
        frac = float(fractions.get(key, 0.0))
        if not (frac >= 0.0 and math.isfinite(frac)):
            raise ValueError(f"noise fraction for {key!r} must be >= 0 and finite, got {frac!r}")
        sd = frac * float(a.std())
        out[key] = a + sd * child.standard_normal(a.shape[0]) if sd > 0 else a.copy()
        stds[key] = sd
    return out, stds


def _noise_fractions(
    measured_names: Sequence[str], output: str, output_noise: float, input_noise: float | Mapping[str, float]
) -> dict[str, float]:
    """Fractions per measured channel: output gets ``output_noise``; a float ``input_noise``
    goes to every other measured channel, a mapping to the channels it names."""
    fr: dict[str, float] = {}
    if isinstance(input_noise, Mapping):
        unknown = [k for k in input_noise if k not in measured_names or k == output]
        if unknown:
            raise ValueError(
                f"input_noise names unknown channel(s) {unknown}; measured input-side channels: "
                f"{[k for k in measured_names if k != output]}"
            )
        fr.update({str(k): float(v) for k, v in input_noise.items()})
    else:
        fr.update({k: float(input_noise) for k in measured_names if k != output})
    fr[output] = float(output_noise)
    for k, v in fr.items():
        if not (v >= 0.0 and math.isfinite(v)):
            raise ValueError(f"noise fraction for {k!r} must be >= 0 and finite, got {v!r}")
    return fr
