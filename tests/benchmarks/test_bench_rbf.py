"""Benchmarks of the RBF-NARX baseline: one training epoch and a 2500-sample free run.

Each records in ``benchmark.extra_info`` the ratio of its mean time to an in-run
reference (a float64 torch matmul of comparable size, timed in the same process),
so numbers from different machines can be compared.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from workbench.data import Dataset
from workbench.pipelines.rbf import RBFPipeline

N_ID, N_VAL = 1500, 2500


def _record(n: int, seed: int, name: str) -> Dataset:
    """Damper-like record: three inputs (E, v, sign(v)) and a hysteretic first-order output, (n,)."""
    rng = np.random.default_rng(seed)
    k = np.ones(25) / 25
    v = np.convolve(rng.standard_normal(n + 24), k, mode="valid")
    v /= np.max(np.abs(v))
    E = np.convolve(rng.standard_normal(n + 24), k, mode="valid")
    E = 0.5 + 0.5 * E / np.max(np.abs(E))
    s = np.sign(v)
    y = np.zeros(n)
    for i in range(1, n):
        y[i] = 0.85 * y[i - 1] + 0.05 * s[i - 1] + 0.6 * v[i - 1] * E[i - 1] - 0.4 * s[i - 1] * v[i - 1] * y[i - 1]
    return Dataset(name=name, t=np.arange(n) * 0.002, inputs={"E": E, "v": v, "sign(v)": s}, output=y,
                   output_name="F")


def _reference_seconds(repeats: int = 20) -> float:
    """Mean time of a (1500 x 64) @ (64 x 64) float64 matmul chain, the in-run reference."""
    a = torch.randn(1500, 64, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    b = torch.randn(64, 64, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    for _ in range(3):
        a @ b
    t0 = time.perf_counter()
    for _ in range(repeats):
        for _ in range(10):
            a @ b
    return (time.perf_counter() - t0) / repeats


@pytest.fixture(scope="module")
def fitted():
    return RBFPipeline(epochs=5, free_run_epochs=1, log_every=0).fit(_record(N_ID, 0, "id"))


def _ratio(benchmark) -> None:
    ref = _reference_seconds()
    benchmark.extra_info["reference_s"] = ref
    benchmark.extra_info["reference"] = "10 x torch float64 matmul (1500x64)@(64x64)"
    benchmark.extra_info["ratio_to_reference"] = benchmark.stats.stats.mean / ref


def test_bench_one_step_epoch(benchmark) -> None:
    """One teacher-forced epoch (plus its held-out evaluation) on 1500 identification samples."""
    train = _record(N_ID, 0, "id")
    pipe = RBFPipeline(epochs=1, free_run_epochs=0, log_every=0)
    f = benchmark.pedantic(pipe.fit, args=(train,), rounds=5, iterations=1, warmup_rounds=1)
    assert f.training_.epochs_one_step == 1
    _ratio(benchmark)


def test_bench_free_run_epoch(benchmark) -> None:
    """Initialisation + one teacher-forced + one free-run (TBPTT) epoch; minus the one-step benchmark: the free-run epoch."""
    train = _record(N_ID, 0, "id")
    pipe = RBFPipeline(epochs=1, free_run_epochs=1, log_every=0)
    f = benchmark.pedantic(pipe.fit, args=(train,), rounds=3, iterations=1, warmup_rounds=1)
    assert f.training_.epochs_free_run == 1
    _ratio(benchmark)


def test_bench_free_run_simulation(benchmark, fitted) -> None:
    """Free-run simulation of a 2500-sample validation record."""
    val = _record(N_VAL, 1, "val")
    r = benchmark(fitted.simulate, val)
    assert not r.diverged and r.y.shape == (N_VAL,)
    _ratio(benchmark)
