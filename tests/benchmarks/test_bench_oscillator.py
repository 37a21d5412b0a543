"""The oscillator's scale: its data generation and the simulation-error selection on its record.

- the training record of ``data=bouc_wen``: 6 periods (1 transient + 5) of 8192 samples at 750 Hz,
  integrated at 15 kHz (×20: 983,040 Newmark steps, closed-form z step for ν = 1) and decimated
  (target <= 2 s on one core); reference: a numba-compiled loop of 8 scalar multiply-adds per fine step
  (the steps are compiled: ``workbench.systems._newmark``; until they were, the same loop in CPython);
- ``sem`` on its identification record (32,768 samples, ylag 6, xlag 0..6, degree 3: 60 pre-ranked
  candidates, up to 30 terms; target <= 10 s on one core), with the selection checked against the one
  recorded before the first-order screen; reference: a numba-compiled loop of 8 multiply-adds per sample
  per term of the largest model over the record (the free runs are compiled code: docs/design.md, "The
  compiled free run"; until they were, the reference was the same loop in CPython).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from benchtools import compiled_loop_ref

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.data import BoucWenData
from workbench.narx.candidates import candidate_terms
from workbench.narx.sem import sem_select
from workbench.systems.bouc_wen import multisine_record
from workbench.systems.excitations import multisine

pytestmark = pytest.mark.bench

SAMPLES, PERIODS, UPSAMPLE = 8192, 6, 20
STEPS = PERIODS * SAMPLES * UPSAMPLE
LOOP_PER_STEP = 8

#: the selection recorded by the exhaustive search (tests/data/oscillator_sem_selection.json, shared with
#: tests/unit/test_sem_screening.py)
OSCILLATOR_TERMS = json.loads((Path(__file__).parents[1] / "data" / "oscillator_sem_selection.json").read_text())[
    "terms"
]


def test_bench_oscillator_training_record(benchmark, interleaved) -> None:
    ms = multisine(np.random.default_rng(0), n=SAMPLES, fs=750.0, band=(5.0, 150.0), rms=50.0)
    rec = interleaved.run(
        lambda: multisine_record(ms, PERIODS - 1, transient_periods=1, upsample=UPSAMPLE),
        {"compiled_loop": compiled_loop_ref(LOOP_PER_STEP * STEPS)},
        rounds=3,
    )
    info = interleaved.report({"ratio_to_compiled_loop": "compiled_loop"}, fine_steps=STEPS, target_s=2.0)
    benchmark.extra_info["meets_target"] = bool(info["cpu_min_s"] <= 2.0)
    assert rec.y.shape == ((PERIODS - 1) * SAMPLES,) and np.all(np.isfinite(rec.y))


@pytest.fixture(scope="module")
def oscillator():
    ident = BoucWenData().build(0).identification
    return {"y": ident.output, "x1": ident.inputs["u"]}


def test_bench_sem_oscillator(benchmark, interleaved, oscillator) -> None:
    pool = candidate_terms("y", ["x1"], 6, {"min": 0, "max": 6}, 3)
    res = interleaved.run(
        lambda: sem_select(pool, oscillator, "y", ["x1"], n_max=30, prerank=60),
        {"compiled_loop": compiled_loop_ref(8 * 30 * 32_768)},
        rounds=1,
        warmup_rounds=0,
    )
    info = interleaved.report(
        {"ratio_to_compiled_loop": "compiled_loop"},
        n_samples=res.n_samples,
        evaluations=res.n_evaluations,
        target_s=10.0,
    )
    benchmark.extra_info["meets_target"] = bool(info["cpu_min_s"] <= 10.0)
    assert [str(t) for t in res.terms] == OSCILLATOR_TERMS
