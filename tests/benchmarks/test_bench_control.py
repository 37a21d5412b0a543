"""Speed of the model inversion for a command (``workbench.control``), interleaved with its reference.

Problem: the classical pipeline's model on the default damper data sized by AIC (seed 0: ≤ 40 terms, affine in
the command E(k−1); ``selection.choice: criterion``, the default before issue 31: the held-out choice's 24-term model
has E(k−1)² terms, a quadratic inverse, another kind of work than the baseline's), inverted at every sample of the ``random`` validation record (2500 steps) on the
recorded forces and voltages: the cost of one ``PolynomialInverse.solve`` (generated coefficient code +
closed-form root + limits). Reference (the same kind of work, CPython): a plain loop of one scalar
multiply-add per model term per sample over the record, the size of the generated CPython free-run step
that was the reference until the free run was compiled (docs/design.md, "The compiled free run"; the free
run, now ~100x faster, is no longer work of the same kind). Target (absolute, ``extra_info`` only):
≤ 5 µs per inverted step.
"""

from __future__ import annotations

import numpy as np
import pytest
from benchtools import Ref, python_loop_ref

from workbench.control.polynomial import PolynomialInverse
from workbench.data import MRDamperData
from workbench.pipelines.classical import ClassicalPipeline

TARGET_US = 5.0


@pytest.fixture(scope="module")
def inversion_problem():
    bundle = MRDamperData().build(0)
    fitted = ClassicalPipeline().set_params(selection__choice="criterion").fit(bundle.identification)
    ds = bundle.validation["random"]
    val = bundle.scaling.invert(ds)
    inv = PolynomialInverse(fitted, "E", bundle.scaling.scales).bind(
        {"v": val.inputs["v"], "sign(v)": val.inputs["sign(v)"]}
    )
    return fitted, ds, inv, val.output.tolist(), val.inputs["E"].tolist()


def test_bench_inverse_step(benchmark, interleaved, rounds, inversion_problem) -> None:
    """One inverted step of a ≤ 40-term polynomial model vs a CPython loop of one multiply-add per term and sample."""
    fitted, ds, inv, y, c = inversion_problem
    n, d = len(y), inv.delay
    steps = range(inv.max_lag, n - d)
    U, y0 = ds.input_matrix, ds.output[: fitted.max_lag]

    def invert():
        solve = inv.solve
        return [solve(k + d, y[k + d], y, c, 0.0, 2.25, c[k - 1])[0] for k in steps]

    out = interleaved.run(
        invert,
        {
            "python_loop": python_loop_ref(fitted.model.n_parameters * n),
            "simulate": Ref(
                f"PolynomialNARX.simulate, {n} samples (compiled; information)", lambda: fitted.model.simulate(U, y0)
            ),
        },
        rounds=rounds,
    )
    per_step = interleaved.target.best_cpu / len(steps)
    info = interleaved.report(
        {"ratio_to_python_loop": "python_loop"},
        n_terms=fitted.model.n_parameters,
        n_steps=len(steps),
        us_per_step=1e6 * per_step,
        simulate_us_per_step=1e6 * interleaved.refs["simulate"].best_cpu / n,
        target_us_per_step=TARGET_US,
    )
    benchmark.extra_info["meets_target"] = info["us_per_step"] <= TARGET_US
    assert fitted.model.n_parameters <= 40 and inv.degree == 1
    # the recorded voltage is recovered where it is within the limits (the model is not the plant: to its error)
    e = np.asarray(c[inv.max_lag : n - d])
    assert np.sqrt(np.mean((np.asarray(out) - e) ** 2)) < 0.5
