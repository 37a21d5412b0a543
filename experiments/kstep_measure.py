"""Measure, per polynomial pipeline on the default damper data: free-run RRSE per validation set, the largest
k-step RRSE over k = 1..100 and the stability verdict (issue 31, "Stability as a verdict").

python experiments/kstep_measure.py SEED [SEED ...]
"""

from __future__ import annotations

import sys
import time

import numpy as np

from workbench.core.metrics import rrse
from workbench.core.validation import divergence_bound
from workbench.data import MRDamperData
from workbench.pipelines import ClassicalPipeline, ClusterPipeline, SEMPipeline

HORIZONS = tuple(range(1, 101))


def measure(seed: int) -> None:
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


if __name__ == "__main__":
    for s in sys.argv[1:] or ["0"]:
        measure(int(s))
