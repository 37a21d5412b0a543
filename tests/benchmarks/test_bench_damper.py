"""Benchmarks of the MR damper integration (``workbench.systems.mr_damper.simulate``).

The integrator is a CPython loop over scalar floats (RK4 sub-steps), so the
reference is a plain CPython loop of ``16 x N`` scalar multiply-adds (16 = 4
sub-steps x 4 RK4 stages per sample, the default parameters' count), timed in
the same rounds; ratio = min / min (the same statistic for both).

- ``leva_piroddi_2002`` (the paper's parameters), 4000 samples at dt = 0.002 s;
- ``spencer_1997`` (stiffer: ~25-36 sub-steps) at 40 000 samples, the long-record
  case of issue 16 (target: 400 000 samples <= 10 s, i.e. <= 25 us/sample),
  with the per-sample cost in ``extra_info``.
"""

from __future__ import annotations

import numpy as np
from benchtools import python_loop_ref

from workbench.systems.mr_damper import simulate

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.systems.signals import filtered_noise

DT = 0.002
N = 4000
N_LONG = 40_000
LONG_ROUNDS = 3
LOOP_PER_SAMPLE = 16


def _inputs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Displacement [cm] and voltage [V] records, (n,) each (the data recipe's filtered noise)."""
    g = np.random.default_rng(0)
    x = filtered_noise(n, dt=DT, rng=g, std=0.35)
    e = filtered_noise(n, dt=DT, rng=g, mean=1.1, std=0.4, clip=(0.0, 2.25))
    return x, e


def _substeps(result) -> float:
    s = np.asarray(result.substeps, dtype=float)
    return float(s.mean()) if s.size else float("nan")


def _check(result, n: int) -> None:
    assert result.force.shape == (n,)
    assert np.all(np.isfinite(result.force))


def test_bench_damper_4000_samples(benchmark, interleaved, rounds) -> None:
    """leva_piroddi_2002, 4000 samples; ref: a Python loop of 16 x 4000 multiply-adds."""
    x, e = _inputs(N)
    res = interleaved.run(
        lambda: simulate(x, e, dt=DT), {"python_loop": python_loop_ref(LOOP_PER_SAMPLE * N)}, rounds=rounds
    )
    interleaved.report(
        {"ratio_to_python_loop": "python_loop"},
        n_samples=N,
        params="leva_piroddi_2002",
        substeps=_substeps(res),
        us_per_sample=1e6 * interleaved.target.best_cpu / N,
    )
    _check(res, N)


def test_bench_damper_spencer_long(benchmark, interleaved, rounds) -> None:
    """spencer_1997, 40 000 samples: per-sample cost; ref: a Python loop of 16 x 40 000 multiply-adds."""
    x, e = _inputs(N_LONG)
    res = interleaved.run(
        lambda: simulate(x, e, dt=DT, params="spencer_1997"),
        {"python_loop": python_loop_ref(LOOP_PER_SAMPLE * N_LONG)},
        rounds=min(rounds, LONG_ROUNDS),
        warmup_rounds=0,
    )
    us = 1e6 * interleaved.target.best_cpu / N_LONG
    interleaved.report(
        {"ratio_to_python_loop": "python_loop"},
        n_samples=N_LONG,
        params="spencer_1997",
        substeps=_substeps(res),
        us_per_sample=us,
        target_us_per_sample=25.0,
        meets_target=us <= 25.0,
    )
    _check(res, N_LONG)
