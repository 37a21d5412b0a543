"""Benchmark: 4000 samples of the MR damper at dt = 0.002 s (target <= 0.5 s).

Machines are noisy, so the absolute assertion is loose (<= 1.5 s); ``extra_info``
reports ratios to in-run references of known cost: a 1500 x 455 ``np.linalg.lstsq``
(the size of the paper's candidate regression) and a plain Python loop of 4000 x
(RK4 stages) scalar multiply-adds.
"""
from __future__ import annotations

import time
import timeit

import numpy as np

from workbench.signals import filtered_noise
from workbench.systems import simulate

DT = 0.002
N = 4000


def _inputs() -> tuple[np.ndarray, np.ndarray]:
    g = np.random.default_rng(0)
    x = filtered_noise(N, dt=DT, rng=g, std=0.35)
    e = filtered_noise(N, dt=DT, rng=g, mean=1.1, std=0.4, clip=(0.0, 2.25))
    return x, e


def _best(fn, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=1, repeat=repeat))


def test_bench_simulate_4000_samples(benchmark) -> None:
    x, e = _inputs()
    a = np.random.default_rng(1).standard_normal((1500, 455))
    b = np.random.default_rng(2).standard_normal(1500)
    t_lstsq = _best(lambda: np.linalg.lstsq(a, b, rcond=None))

    def python_loop() -> float:
        s = 0.0
        for k in range(N * 16):  # 4 sub-steps x 4 RK4 stages per sample
            s = s * 0.999 + 1.0
        return s

    t_loop = _best(python_loop)
    result = benchmark.pedantic(simulate, args=(x, e), kwargs={"dt": DT}, rounds=5, iterations=1)
    if benchmark.stats is not None:
        median = float(benchmark.stats.stats.median)
    else:  # --benchmark-disable: time it here
        t0 = time.perf_counter()
        simulate(x, e, dt=DT)
        median = time.perf_counter() - t0
    benchmark.extra_info.update(
        median_s=median,
        substeps=int(result.substeps),
        per_sample_us=1e6 * median / N,
        lstsq_1500x455_s=t_lstsq,
        ratio_to_lstsq=median / t_lstsq,
        python_loop_s=t_loop,
        ratio_to_python_loop=median / t_loop,
    )
    assert result.force.shape == (N,)
    assert median <= 1.5, benchmark.extra_info
