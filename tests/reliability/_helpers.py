"""Shared helpers of the reliability tests."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

#: Keys whose values are wall-clock timings (never reproducible): ``*_seconds`` in the summary,
#: ``fit_time_s`` in the RBF training report.
TIMING_SUFFIXES = ("_seconds", "_time_s")
#: Paths (dotted) excluded from the reproducibility comparison besides timings: the commit
#: moves when anyone commits between two runs, and "+dirty" with the working tree.
#: The RBF model's checksum covers its training time.
VOLATILE_PATHS = ("environment.git_commit", "model_checksums.rbf", "model_checksums.neural_ss")


def strip_volatile(doc: Any, path: str = "") -> Any:
    """A copy of a summary/model document without timing keys (``*_seconds``) and volatile paths."""
    if isinstance(doc, dict):
        out = {}
        for k, v in doc.items():
            p = f"{path}.{k}" if path else str(k)
            if str(k).endswith(TIMING_SUFFIXES) or p in VOLATILE_PATHS:
                continue
            out[k] = strip_volatile(v, p)
        return out
    if isinstance(doc, list):
        return [strip_volatile(v, path) for v in doc]
    return doc


def differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Dotted paths where two JSON documents differ (exact float comparison)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            p = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                out.append(f"{p}: only in {'second' if k not in a else 'first'}")
            else:
                out += differences(a[k], b[k], p)
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{i}]")]
    if type(a) is not type(b) or a != b:
        return [f"{path}: {a!r} != {b!r}"]
    return []


class Hang(Exception):
    pass


@contextlib.contextmanager
def no_hang(seconds: float) -> Iterator[None]:
    """Fail (raise Hang) if the block runs longer than ``seconds`` (SIGALRM, main thread)."""

    def handler(signum, frame):
        raise Hang(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
