"""Speed of model validation: the k-step-ahead prediction over all start points (docs/design.md, "Model
validation"), interleaved with its references.

- ``ratio_to_one_step`` (gated): against k one-step predictions of the same model over the same record,
  the same kind of work (N·k vectorised NumPy evaluations of the one-step map); ~1 when the recursion adds
  nothing to the evaluations it needs.
- ``ratio_to_free_run`` (information, and the target): against one free run of the same model, N compiled
  scalar steps. Target: k-step (k = 20) over 100 000 samples <= 20 x one free run. Not gated: the free run
  is compiled (numba) and the k-step NumPy, so the ratio moves whenever either kind of work does.
"""

from __future__ import annotations

import pytest
from benchtools import Ref

from workbench.narx import PolynomialNARX
from workbench.systems.examples import KNOWN_TERMS, KNOWN_THETA, known_structure_data

N = 100_000
K = 20
TARGET = 20.0


@pytest.fixture(scope="module")
def record():
    ds = known_structure_data(N, seed=1)
    return PolynomialNARX("y", ["x1", "x2", "x3"], KNOWN_TERMS, KNOWN_THETA), ds.input_matrix, ds.output


def one_step_runs(model: PolynomialNARX, U, y) -> None:
    for _ in range(K):
        model.predict_one_step(U, y)


def test_bench_k_step_prediction(benchmark, interleaved, rounds, record) -> None:
    """k-step (k = 20) prediction over 100 000 samples; ref: one free run (``simulate``) of the 4-term model."""
    model, U, y = record
    refs = {
        "one_step": Ref(f"{K} one-step predictions of the same model, {N} samples", lambda: one_step_runs(model, U, y)),
        "free_run": Ref(f"one free run of the same model, {N} samples", lambda: model.simulate(U, y[:1])),
    }
    pred = interleaved.run(lambda: model.predict(U, y, steps=K), refs, rounds=rounds)
    interleaved.report(
        {"ratio_to_one_step": "one_step"},
        n_samples=N,
        steps=K,
        us_per_sample=1e6 * interleaved.target.best_cpu / N,
        target_ratio=TARGET,
    )
    free = interleaved.target.best_cpu / interleaved.refs["free_run"].best_cpu
    benchmark.extra_info.update(free_run_ratio=free, meets_target=free <= TARGET)
    # the check of the result: at the end of the record, 20 steps from the measured outputs = a 20-step free run
    t = N - 1
    run = model.simulate(U[t - K : t + 1], y[t - K : t - K + 1]).y
    assert pred[t] == pytest.approx(run[-1], rel=1e-12, abs=1e-12)
