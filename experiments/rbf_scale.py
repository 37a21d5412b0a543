"""RBF at scale (issue 14, part 6): fit time and free-run accuracy of the RBF-NARX on 40,960 samples.

The data come from a second-order hysteretic recursion of this script's own (a Bouc–Wen oscillator,
m ÿ + c ẏ + k y + z = u, ż = α ẏ − β(γ |ẏ| z + δ ẏ |z|), with the Noël–Schoukens 2016 parameters,
integrated by RK4 with 4 sub-steps per sample at 750 Hz; not the workbench's Bouc–Wen simulator). The
input is a random-phase multisine 5–150 Hz at RMS 50 N; the output is the displacement with 1 % white
noise on the identification record. The test set is a fresh multisine realisation (8,192 samples).

    PYTHONPATH=$PWD python experiments/rbf_scale.py --n-id 40960 [key=value ...]

prints the fit time (wall and process CPU), the training report and the free-run RRSE on the test set.
"""
from __future__ import annotations

import argparse
import json
import logging
import time

import numpy as np
from threadpoolctl import threadpool_limits

from workbench.analysis.metrics import rrse
from workbench.data import Dataset

FS = 750.0
M, C, K, ALPHA, BETA, GAMMA, DELTA = 2.0, 10.0, 5e4, 5e4, 1e3, 0.8, -1.1


def multisine(n: int, seed: int, period: int = 8192, rms: float = 50.0, band: tuple[float, float] = (5.0, 150.0)) -> np.ndarray:
    """Random-phase multisine of ``period`` samples, flat amplitude over ``band`` [Hz], repeated to (n,)."""
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(period, 1.0 / FS)
    spec = np.zeros(f.size, dtype=complex)
    sel = (f >= band[0]) & (f <= band[1])
    spec[sel] = np.exp(2j * np.pi * rng.uniform(size=sel.sum()))
    u = np.fft.irfft(spec, n=period)
    u *= rms / np.sqrt(np.mean(u ** 2))
    return np.tile(u, n // period + 1)[:n]


def bouc_wen(u: np.ndarray, substeps: int = 4) -> np.ndarray:
    """Displacement y (n,) of the Bouc–Wen oscillator driven by force u (n,) (zero-order hold, RK4)."""
    h = 1.0 / (FS * substeps)

    def f(s: np.ndarray, uk: float) -> np.ndarray:
        y, v, z = s
        return np.array([v, (uk - K * y - C * v - z) / M, ALPHA * v - BETA * (GAMMA * abs(v) * z + DELTA * v * abs(z))])

    s = np.zeros(3)
    out = np.empty(u.size)
    for k, uk in enumerate(u):
        out[k] = s[0]
        for _ in range(substeps):
            k1 = f(s, uk)
            k2 = f(s + 0.5 * h * k1, uk)
            k3 = f(s + 0.5 * h * k2, uk)
            k4 = f(s + h * k3, uk)
            s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return out


def record(n: int, seed: int, name: str, noise: float = 0.01) -> Dataset:
    """A multisine record of n samples (first period's transient kept) with ``noise`` × std(y) output noise."""
    u = multisine(n + 1000, seed)
    y = bouc_wen(u)[1000:]
    u = u[1000:]
    if noise:
        y = y + noise * np.std(y) * np.random.default_rng(seed + 100).standard_normal(n)
    # fixed scales (the same for every record): force in 100 N, displacement in 0.1 mm
    return Dataset(name=name, t=np.arange(n) / FS, inputs={"u": u / 100.0}, output=y / 1e-4, output_name="y")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-id", type=int, default=40960)
    ap.add_argument("--history", action="store_true", help="also print the loss history (JSON)")
    ap.add_argument("params", nargs="*", help="RBFPipeline key=value (JSON values)")
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    from workbench.pipelines.rbf import RBFPipeline

    kw = {k: json.loads(v) for k, v in (p.split("=", 1) for p in a.params)}
    train = record(a.n_id, 0, "identification")
    test = record(8192, 1, "test", noise=0.0)
    with threadpool_limits(limits=1):
        t0, c0 = time.perf_counter(), time.process_time()
        f = RBFPipeline(**kw).fit(train)
        fit_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    sim = f.simulate(test)
    one = f.predict_one_step(test)
    if a.history:
        print(json.dumps({"history": {k: v.tolist() for k, v in f.loss_history_.items()}}))
    print(json.dumps({"n_id": a.n_id, "params": kw, "fit_s": round(fit_s, 1), "cpu_s": round(cpu_s, 1), "training": f.training_.__dict__,
                      "test_free_run_rrse": rrse(test.output, sim.y, f.max_lag),
                      "test_one_step_rrse": rrse(test.output, one, f.max_lag), "diverged": sim.diverged}))


if __name__ == "__main__":
    main()
