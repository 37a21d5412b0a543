"""Benchmarks of the RBF-NARX baseline, each part timed on its own, interleaved with a torch reference.

Data: a damper-like record (three inputs E, v, sign(v); a hysteretic first-order
output), 1500 identification samples, ylag = xlag = 1 (D = 4 regressors), 40
centres, minibatches of 64, windows of 150 with TBPTT 50 (the defaults).

- ``test_bench_rbf_kmeans``: the initialisation's k-means++ / Lloyd on the 1199
  standardised training regressors; reference: a NumPy loop of 20 Lloyd steps
  (distance matrix, argmin, means) of the same size.
- ``test_bench_rbf_one_step_epoch``: the cost of one teacher-forced epoch
  *without* the initialisation: ``fit(epochs=1 + K)`` and ``fit(epochs=1)`` are
  timed in the same rounds and ``epoch = (min(long) - min(short)) / K``
  (K = 10; early stopping cannot trigger, patience is 80). Reference: the same
  epoch written by hand in torch (forward, backward, Adam on plain tensors of
  the network's shapes).
- ``test_bench_rbf_free_run_epoch``: likewise one free-run (TBPTT) epoch:
  ``fit(epochs=1, free_run_epochs=1 + K)`` minus ``fit(epochs=1,
  free_run_epochs=1)`` over K = 4 (the one-step part and the phase-2 set-up
  cancel). Reference: the same epochs written by hand, the recursion as numba
  forward and adjoint kernels behind a torch autograd Function (as the
  workbench's, ``workbench.rbf.recursion``), loss, autograd and Adam in torch
  (``torch_refs.py``; checked against the torch loop of the recursion);
  ``ratio_to_compiled_epoch``. Until the recursion was compiled the reference
  was that torch loop (``ratio_to_torch_epoch``).
- ``test_bench_rbf_simulation``: free run of a 2500-sample record; reference:
  the hand-written recursion of 2500 steps compiled by numba (no grad;
  ``ratio_to_compiled``, formerly the torch loop, ``ratio_to_torch``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from benchtools import Ref
from torch_refs import (
    N_TRAIN,
    C,
    D,
    check_compiled_recursion,
    compiled_free_run_epochs,
    compiled_simulation,
    torch_one_step_epochs,
)

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.data import Dataset
from workbench.pipelines.rbf import RBFPipeline, kmeans
from workbench.rbf.parts import FreeRun, OneStep, Runtime

N_ID, N_VAL = 1500, 2500
K_ONE_STEP, K_FREE_RUN = 10, 4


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
    return Dataset(name=name, t=np.arange(n) * 0.002, inputs={"E": E, "v": v, "sign(v)": s}, output=y, output_name="F")


def _standardised_regressors(ds: Dataset) -> np.ndarray:
    """[y(k-1), E(k-1), v(k-1), sign(v)(k-1)] for k = 1..N-1, standardised on the training rows: (N_TRAIN, D)."""
    X = np.column_stack([ds.output[:-1]] + [ds.inputs[n][:-1] for n in ("E", "v", "sign(v)")])[:N_TRAIN]
    sd = X.std(axis=0)
    return (X - X.mean(axis=0)) / np.where(sd > 0, sd, 1.0)


def lloyd_reference(X: np.ndarray, k: int, n_iter: int = 20) -> np.ndarray:
    """Plain NumPy Lloyd iterations from the first k points (no seeding, no convergence test): (k, D)."""
    Cm = X[:k].copy()
    for _ in range(n_iter):
        lab = np.argmin(np.sum((X[:, None, :] - Cm[None]) ** 2, axis=2), axis=1)
        for i in range(k):
            m = lab == i
            if m.any():
                Cm[i] = X[m].mean(axis=0)
    return Cm


@pytest.fixture(scope="module")
def train() -> Dataset:
    return _record(N_ID, 0, "id")


@pytest.fixture(scope="module")
def fitted(train):
    return RBFPipeline(one_step=OneStep(epochs=5), free_run=FreeRun(epochs=1), runtime=Runtime(log_every=0)).fit(train)


def test_bench_rbf_kmeans(benchmark, interleaved, rounds, train) -> None:
    """k-means of the initialisation (40 centres, 1199 x 4); ref: 20 plain NumPy Lloyd steps of that size."""
    Z = _standardised_regressors(train)
    centres = interleaved.run(
        lambda: kmeans(Z, C, seed=0),
        {"lloyd": Ref(f"20 NumPy Lloyd steps ({Z.shape[0]}x{Z.shape[1]}, k={C})", lambda: lloyd_reference(Z, C))},
        rounds=rounds,
    )
    interleaved.report({"ratio_to_lloyd": "lloyd"}, n_points=Z.shape[0], n_centers=C)
    assert centres.shape == (C, D) and np.all(np.isfinite(centres))
    np.testing.assert_array_equal(centres, kmeans(Z, C, seed=0))  # deterministic


def _epoch_report(benchmark, interleaved, k: int, ref: str) -> float:
    """CPU seconds per epoch = (min(long fit) - min(short fit)) / k; stores it, the wall-time one and the ratio
    to the reference ``ref``'s epoch (``ratio_to_<ref>_epoch``)."""
    t, short, r = interleaved.target, interleaved.refs["short_fit"], interleaved.refs[ref]
    epoch_wall, epoch, ref_cpu = (t.best - short.best) / k, (t.best_cpu - short.best_cpu) / k, r.best_cpu / k
    interleaved.report(
        {},
        epochs_differenced=k,
        epoch_wall_s=epoch_wall,
        epoch_cpu_s=epoch,
        **{f"{ref}_epoch_cpu_s": ref_cpu, f"ratio_to_{ref}_epoch": epoch / ref_cpu},
    )
    return epoch


def test_bench_rbf_one_step_epoch(benchmark, interleaved, rounds, train) -> None:
    """One teacher-forced epoch (with its held-out evaluation), k-means and initialisation excluded."""
    short = RBFPipeline(one_step=OneStep(epochs=1), free_run=FreeRun(epochs=0), runtime=Runtime(log_every=0))
    long = RBFPipeline(
        one_step=OneStep(epochs=1 + K_ONE_STEP), free_run=FreeRun(epochs=0), runtime=Runtime(log_every=0)
    )
    f = interleaved.run(
        lambda: long.fit(train),
        {
            "short_fit": Ref("fit(epochs=1, free_run_epochs=0)", lambda: short.fit(train)),
            "torch": torch_one_step_epochs(K_ONE_STEP),
        },
        rounds=rounds,
    )
    epoch = _epoch_report(benchmark, interleaved, K_ONE_STEP, "torch")
    # k-means, ridge output layer, set-up: the short fit less its one epoch (CPU s)
    benchmark.extra_info["init_cpu_s"] = interleaved.refs["short_fit"].best_cpu - epoch
    assert f.training_.epochs_one_step == 1 + K_ONE_STEP and f.training_.success
    assert epoch > 0, benchmark.extra_info


def test_bench_rbf_free_run_epoch(benchmark, interleaved, rounds, train) -> None:
    """One free-run (TBPTT) epoch with its held-out free run; the one-step part and the set-up cancel."""
    check_compiled_recursion()
    short = RBFPipeline(one_step=OneStep(epochs=1), free_run=FreeRun(epochs=1), runtime=Runtime(log_every=0))
    long = RBFPipeline(
        one_step=OneStep(epochs=1), free_run=FreeRun(epochs=1 + K_FREE_RUN), runtime=Runtime(log_every=0)
    )
    f = interleaved.run(
        lambda: long.fit(train),
        {
            "short_fit": Ref("fit(epochs=1, free_run_epochs=1)", lambda: short.fit(train)),
            "compiled": compiled_free_run_epochs(K_FREE_RUN),
        },
        rounds=max(3, math.ceil(rounds / 2)),
    )
    epoch = _epoch_report(benchmark, interleaved, K_FREE_RUN, "compiled")
    assert f.training_.epochs_free_run == 1 + K_FREE_RUN and f.training_.success
    assert epoch > 0, benchmark.extra_info


def test_bench_rbf_simulation(benchmark, interleaved, rounds, fitted) -> None:
    """Free-run simulation of a 2500-sample validation record; ref: the hand-written recursion (numba)."""
    val = _record(N_VAL, 1, "val")
    r = interleaved.run(lambda: fitted.simulate(val), {"compiled": compiled_simulation(N_VAL)}, rounds=rounds)
    interleaved.report(
        {"ratio_to_compiled": "compiled"}, n_samples=N_VAL, us_per_sample=1e6 * interleaved.target.best_cpu / N_VAL
    )
    assert not r.diverged and r.y.shape == (N_VAL,)
