"""The C allocator's treatment of large temporary arrays (docs/design.md, "The C allocator").

glibc's ``malloc`` serves a request of more than ``M_MMAP_THRESHOLD`` bytes (128 KiB at first, raised by
the allocator itself after some frees) with a fresh ``mmap`` and gives it back on ``free``; it also returns
the top of the heap to the system once more than ``M_TRIM_THRESHOLD`` bytes are free there. The numerical
core allocates many arrays of one size, megabytes each, one after another: regressor matrices, Jacobians
and their scaled copies (a 32,768 × 60 Jacobian is 15.7 MB), so every one of them is mapped, faulted in a
page at a time (4 KiB: 3,840 faults and zeroed pages for that one) and unmapped again. On the oscillator's
``experiment=bouc_wen`` run that was 600,000 page faults and 3.1-3.8 s of system time over 16-18 s.

:func:`keep_freed_memory` raises both thresholds (``mallopt``), so such arrays come from the heap and the
memory freed stays there for the next one. The command lines call it at start and a worker process of
``pipeline_jobs`` at its start (``workbench.runs.workers``); a library caller decides for its own
process. It changes where memory comes from, never a value computed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

#: ``mallopt`` parameters (glibc's malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
#: the largest mmap threshold glibc accepts on a 64-bit system (its DEFAULT_MMAP_THRESHOLD_MAX)
MMAP_THRESHOLD = 32 * 1024 * 1024
#: free memory the heap keeps at its top before giving it back
TRIM_THRESHOLD = 256 * 1024 * 1024


def keep_freed_memory(mmap_threshold: int = MMAP_THRESHOLD, trim_threshold: int = TRIM_THRESHOLD) -> bool:
    """Serve allocations below ``mmap_threshold`` bytes from the heap and keep up to ``trim_threshold`` bytes
    freed at its top (glibc ``mallopt``); True when both were set, False where the C library is not glibc
    (nothing changed). A process then holds on to up to ``trim_threshold`` bytes it no longer uses."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and others have no mallopt
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, int(mmap_threshold))) and bool(mallopt(M_TRIM_THRESHOLD, int(trim_threshold)))
