"""The C allocator keeps large temporary arrays (``workbench.core.allocator``): after
:func:`keep_freed_memory`, arrays of one size allocated one after another reuse the heap instead of being
mapped and faulted in afresh (page faults counted by the kernel, in a fresh process each)."""

from __future__ import annotations

import subprocess
import sys

import pytest

SCRIPT = """
import resource, sys
import numpy as np
from workbench.core.allocator import keep_freed_memory
kept = keep_freed_memory() if sys.argv[1] == "keep" else None
faults = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_minflt
a = np.ones((32768, 60)); del a  # a Jacobian's size, 15.7 MB: 3,840 pages
before = faults()
for _ in range(20):  # two at a time and freed together, as a Jacobian and its right-hand side
    a, b = np.ones((32768, 60)), np.ones((32768, 60)); a *= 2.0; del a, b
print(kept, faults() - before)
"""


def _faults(mode: str) -> tuple[str, int]:
    out = subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True, timeout=120, check=True)
    kept, n = out.stdout.split()
    return kept, int(n)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_arrays_of_one_size_reuse_the_heap_once_freed_memory_is_kept() -> None:
    kept, with_keep = _faults("keep")
    _, default = _faults("default")
    assert kept == "True"
    assert with_keep < 3840  # less than one array's pages over the 20 pairs
    # glibc's default gives the heap's top back and grows it again: ~20,000 faults measured, 5 arrays' pages
    assert default > 5 * 3840
