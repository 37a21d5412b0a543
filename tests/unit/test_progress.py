"""The progress helper: lines at a steady rate, none for short work, and an ETA within ±30 % of the truth
from 20 % of a synthetic workload with jittered item costs on (a fake clock: deterministic)."""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest

from workbench.core.progress import Progress, format_seconds


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("shape", ["flat", "jitter", "units"])
def test_eta_is_within_30_percent_after_20_percent_of_the_work(seed, shape, caplog) -> None:
    """Items cost 0.05-0.15 s at random (``jitter``, ``flat`` the same each); ``units``: item i costs in
    proportion to i + 1 and reports i + 1 work units (a growing model), so the rate stays steady. Checked
    from 20 % to 90 % of the work; over the last items the time left is that of a few random costs."""
    rng = np.random.default_rng(seed)
    n = 200
    if shape == "flat":
        cost, units = np.full(n, 0.1), np.ones(n)
    elif shape == "jitter":
        cost, units = rng.uniform(0.05, 0.15, n), np.ones(n)
    else:
        units = np.arange(1, n + 1, dtype=float)
        cost = 0.002 * units * rng.uniform(0.7, 1.3, n)
    clock = FakeClock()
    p = Progress("work", units.sum(), logging.getLogger("test.progress"), clock=clock)
    truth_end = cost.sum()
    worst = 0.0
    for c, u in zip(cost, units):
        clock.t += c
        p.advance(u)
        if 0.2 * p.total <= p.done <= 0.9 * p.total:  # the last items: the time left is one item's luck
            truth = truth_end - clock.t
            worst = max(worst, abs(p.eta() - truth) / truth)
    assert worst <= 0.30


def test_lines_at_a_steady_rate_with_done_total_and_eta(caplog) -> None:
    clock = FakeClock()
    log = logging.getLogger("test.progress.lines")
    with caplog.at_level(logging.INFO, logger="test.progress.lines"):
        p = Progress("sem", 100, log, unit="steps", first_s=2.0, every_s=5.0, clock=clock)
        for _ in range(100):
            clock.t += 0.5  # 50 s of work
            p.advance(1, detail="mse 0.1")
        p.finish("30 terms")
    lines = [r.getMessage() for r in caplog.records]
    # first at 2 s, then every 5 s: 2, 7, ..., 47 -> 10 lines, and the closing one
    assert len(lines) == 11
    assert lines[0].startswith("sem: 4/100 steps (4 %), elapsed 2.0 s, ETA 48.0 s; mse 0.1")
    assert lines[-1] == "sem: done in 50.0 s; 30 terms"


def test_short_work_is_silent(caplog) -> None:
    clock = FakeClock()
    with caplog.at_level(logging.INFO, logger="test.progress.quiet"):
        p = Progress("quick", 10, logging.getLogger("test.progress.quiet"), clock=clock)
        for _ in range(10):
            clock.t += 0.1
            p.advance()
        p.finish()
    assert caplog.records == []


def test_real_clock_workload() -> None:
    """A real workload of 40 items of 7.5 ms (wall clock): the ETA at 25 % is within 30 % of the time left."""
    p = Progress("busy", 40, logging.getLogger("test.progress.real"))

    def item() -> None:
        t = time.perf_counter()
        while time.perf_counter() - t < 0.0075:
            pass
        p.advance()

    for _ in range(10):
        item()
    eta, t0 = p.eta(), time.perf_counter()
    for _ in range(30):
        item()
    truth = time.perf_counter() - t0
    assert abs(eta - truth) / truth <= 0.30


def test_bad_total_and_formats() -> None:
    with pytest.raises(ValueError, match="positive finite"):
        Progress("x", 0, logging.getLogger("t"))
    assert format_seconds(12.34) == "12.3 s"
    assert format_seconds(245) == "4 min 05 s"
    assert format_seconds(3720) == "1 h 02 min"
    assert format_seconds(float("nan")) == "?"
