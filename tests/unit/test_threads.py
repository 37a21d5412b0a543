"""``core.threads.blas_threads``: a library loaded inside a run is limited too (docs/design.md, "Layers")."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy  # noqa: F401
    from threadpoolctl import threadpool_info
    from workbench.core.threads import blas_threads

    def openmp():
        return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "openmp"})

    assert "torch" not in sys.modules
    with blas_threads(1):
        import torch  # loaded inside the run, as the RBF pipeline does on first use
        before = openmp()
        with blas_threads():  # what every fit and evaluation enters
            inner = openmp()
            inner_torch = torch.get_num_threads()
        after_inner = openmp()
    print(before, inner, inner_torch, after_inner, openmp())
    """
)


def run_fresh(script: str, threads_variable: str) -> subprocess.CompletedProcess:
    """``script`` in a fresh interpreter with ``threads_variable`` = 2 (the libraries' own default on any machine),
    asserted to exit 0."""
    env = {**os.environ, threads_variable: "2"}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    return out


def test_a_library_loaded_inside_the_outer_block_is_limited_by_the_next_inner_block():
    """torch's OpenMP pool, loaded after the run's outer limit began, runs one thread inside the next
    nested block and for the rest of the outer one; the outer block's end restores the machine's count."""
    out = run_fresh(SCRIPT, "OMP_NUM_THREADS")
    # torch's pool before the inner block, inside it, torch's own count, after it, after the outer block
    assert out.stdout.strip() == "[2] [1] 1 [1] [2]", out.stdout


SCIPY_SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy  # noqa: F401
    from threadpoolctl import threadpool_info
    from workbench.core.threads import blas_threads

    assert "scipy.linalg" not in sys.modules
    with blas_threads(1):
        from scipy.linalg import blas  # first used inside a fit, as narx.reduction does
        print(sorted({i["num_threads"] for i in threadpool_info() if i["internal_api"] == "openblas"}))
    """
)


def test_scipys_openblas_first_used_inside_a_fit_runs_one_thread_at_once():
    """SciPy's OpenBLAS (apart from NumPy's) is limited from the outermost block's start, not from the next
    inner block: with two threads its products fought the other pipelines' process for the cores."""
    out = run_fresh(SCIPY_SCRIPT, "OPENBLAS_NUM_THREADS")
    assert out.stdout.strip() == "[1]", out.stdout
