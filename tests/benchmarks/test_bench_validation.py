"""Speed of model validation: the k-step-ahead prediction over all start points, interleaved with its
reference, one free run of the same model over the same record (docs/design.md, "Model validation").

Target: k-step (k = 20) over 100 000 samples <= 20 x one free run (``ratio_to_free_run``; the work is
N·k vectorised one-step evaluations, the reference N compiled scalar steps).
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


def test_bench_k_step_prediction(benchmark, interleaved, rounds, record) -> None:
    """k-step (k = 20) prediction over 100 000 samples; ref: one free run (``simulate``) of the 4-term model."""
    model, U, y = record
    pred = interleaved.run(
        lambda: model.predict(U, y, steps=K),
        {"free_run": Ref(f"one free run of the same model, {N} samples", lambda: model.simulate(U, y[:1]))},
        rounds=rounds,
    )
    info = interleaved.report(
        {"ratio_to_free_run": "free_run"},
        n_samples=N,
        steps=K,
        us_per_sample=1e6 * interleaved.target.best_cpu / N,
        target_ratio=TARGET,
    )
    benchmark.extra_info["meets_target"] = info["ratio_to_free_run"] <= TARGET
    # the check of the result: at the end of the record, 20 steps from the measured outputs = a 20-step free run
    t = N - 1
    run = model.simulate(U[t - K : t + 1], y[t - K : t - K + 1]).y
    assert pred[t] == pytest.approx(run[-1], rel=1e-12, abs=1e-12)
