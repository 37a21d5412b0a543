"""The k-step measurement of issue 31 ("Stability as a verdict"): per polynomial pipeline on the default damper
data, the free-run RRSE per validation set, the largest k-step RRSE over k = 1..100 and whether it stays within
max(1.5 × free-run RRSE, 0.1). Command: ``python experiments/kstep_measure.py SEED [SEED ...]`` (seed 0 when
none is given); one line per seed and pipeline on stdout.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np

from workbench.core.metrics import rrse
from workbench.core.validation import divergence_bound
from workbench.data import MRDamperData
from workbench.pipelines import ClassicalPipeline, ClusterPipeline, SEMPipeline

#: the prediction horizons k (samples)
HORIZONS = tuple(range(1, 101))


def measure(seed: int) -> None:
    """Fit the three polynomial pipelines on the damper data of ``seed`` and print one line each."""
    bundle = MRDamperData().build(seed)
    bound = divergence_bound(bundle.identification.output, 100.0)
    for pipe in (ClassicalPipeline(), ClusterPipeline(), SEMPipeline()):
        t0 = time.perf_counter()
        fitted = pipe.fit(bundle.identification)
        fit_s = time.perf_counter() - t0
        cells, ok = [], True
        for name, ds in bundle.validation.items():
            L = fitted.max_lag
            free = rrse(ds.output, fitted.simulate(ds, bound=bound).y, L)
            pred = fitted.predict_horizons(ds, HORIZONS, bound=bound)
            ks = np.array([rrse(ds.output, pred[k], L) for k in HORIZONS])
            worst = float(np.max(ks))
            target = max(1.5 * free, 0.1)
            ok &= worst <= target
            cells.append(
                f"{name}: free {free:.3g} maxk {worst:.3g} (k={int(np.argmax(ks)) + 1}){'' if worst <= target else ' FAIL'}"
            )
        print(
            f"seed {seed} {pipe.name:10s} n={fitted.polynomial().n_parameters:2d} fit {fit_s:.1f}s "
            f"{'ok' if ok else 'MISS'} | " + " | ".join(cells),
            flush=True,
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Measure every seed given on the command line (integers); exit status 2 with one line for another value."""
    args = list(sys.argv[1:] if argv is None else argv) or ["0"]
    bad = [a for a in args if not a.lstrip("-").isdigit()]
    if bad:
        print(f"kstep_measure: SEED must be an integer, got {bad[0]!r}", file=sys.stderr)
        return 2
    for s in args:
        measure(int(s))
    return 0
