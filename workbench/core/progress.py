"""Progress lines with an honest ETA for work a user waits on (docs/design.md, "Progress").

One INFO line at a steady rate (every ``every_s`` seconds, the first once the work has run for
``first_s``), each with done/total, the elapsed time and an ETA; work that finishes before
``first_s`` logs nothing. The ETA is measured, never guessed: the rate is the work done so far per
second of elapsed time, so ETA = (total - done) / rate, refreshed at every line. Work whose items differ
in cost reports it in *work units* proportional to the cost (``advance(units)``), so the rate stays
steady: e.g. a free run of n terms over N samples counts N·n units.

    >>> import logging
    >>> p = Progress("data", total=100, logger=logging.getLogger("demo"))
    >>> for _ in range(100):
    ...     p.advance()
    >>> p.done
    100.0
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

#: seconds of work before the first progress line (shorter work stays silent)
FIRST_S = 2.0
#: seconds between progress lines
EVERY_S = 5.0


def format_seconds(s: float) -> str:
    """``12.3 s``, ``4 min 05 s``, ``1 h 02 min``; ``?`` when not finite."""
    if not math.isfinite(s):
        return "?"
    if s < 60:
        return f"{s:.1f} s"
    if s < 3600:
        m, sec = divmod(int(round(s)), 60)
        return f"{m} min {sec:02d} s"
    h, m = divmod(int(round(s / 60)), 60)
    return f"{h} h {m:02d} min"


class Progress:
    """Progress of ``total`` work units (> 0) named ``what``, logged on ``logger`` at INFO.

    ``advance(units)`` adds finished work; ``set_total`` corrects the total when the work turns out
    shorter (a search that stops early); ``finish(note)`` logs a closing line if any progress line was
    logged (so a long wait always ends with its duration). ``unit`` names what is counted in the lines
    (e.g. ``"steps"``); ``scale`` converts units for display (done/total are shown divided by it).
    ``clock`` is injectable for tests.
    """

    def __init__(
        self,
        what: str,
        total: float,
        logger: logging.Logger,
        *,
        unit: str = "",
        scale: float = 1.0,
        first_s: float = FIRST_S,
        every_s: float = EVERY_S,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        if not (math.isfinite(total) and total > 0):
            raise ValueError(f"progress total must be a positive finite number, got {total!r}")
        self.what, self.total, self.logger, self.unit, self.scale = what, float(total), logger, unit, float(scale)
        self.first_s, self.every_s, self.clock = float(first_s), float(every_s), clock
        self.t0 = clock()
        self.done = 0.0
        self.next_at = self.t0 + self.first_s
        self.lines = 0
        self.detail = ""

    def elapsed(self) -> float:
        """Seconds since the work started."""
        return self.clock() - self.t0

    def eta(self) -> float:
        """Seconds left at the rate measured so far (NaN before any work is done)."""
        if self.done <= 0:
            return math.nan
        return max(self.total - self.done, 0.0) * self.elapsed() / self.done

    def set_total(self, total: float) -> None:
        """Correct the total (never below the work done)."""
        self.total = max(float(total), self.done, 1e-300)

    def advance(self, units: float = 1.0, detail: str = "") -> None:
        """``units`` more work done; logs a line when one is due. ``detail`` is appended to the line."""
        self.done = min(self.done + float(units), self.total)
        if detail:
            self.detail = detail
        now = self.clock()
        if now >= self.next_at:
            self._log(now)
            self.next_at = now + self.every_s

    def _log(self, now: float) -> None:
        self.lines += 1
        pct = 100.0 * self.done / self.total
        unit = f" {self.unit}" if self.unit else ""
        self.logger.info(
            "%s: %s/%s%s (%.0f %%), elapsed %s, ETA %s%s",
            self.what,
            _num(self.done / self.scale),
            _num(self.total / self.scale),
            unit,
            pct,
            format_seconds(now - self.t0),
            format_seconds(self.eta()),
            f"; {self.detail}" if self.detail else "",
        )

    def finish(self, note: str = "") -> None:
        """Closing line (only after a progress line was logged): the duration and ``note``."""
        if self.lines:
            self.logger.info("%s: done in %s%s", self.what, format_seconds(self.elapsed()), f"; {note}" if note else "")


def _num(x: float) -> str:
    return f"{x:.0f}" if abs(x - round(x)) < 1e-9 or abs(x) >= 100 else f"{x:.3g}"
