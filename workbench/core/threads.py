"""BLAS/OpenMP thread limits as a context (docs/design.md, "Layers"): what the CLI does for a whole run,
the library does around each ``fit`` and ``simulate``.

The workbench's linear algebra is matrix-vector work on tall, thin matrices and tiny torch tensors: extra
BLAS threads only add synchronisation, and on a busy machine they fight other processes for the cores (a
library fit took 1.2–4.7 s with the default threads and 0.24 s with one on a loaded two-core machine).
:func:`blas_threads` limits the threads of every loaded BLAS and OpenMP library (threadpoolctl) for the
duration of a ``with`` block and restores them after: no global side effect. Inside an outer
:func:`blas_threads` block (the CLI's run, or a user's own choice) inner blocks change nothing, so the
outermost setting wins.
"""

from __future__ import annotations

import contextlib
import contextvars
import sys
from collections.abc import Iterator
from typing import Any

from threadpoolctl import ThreadpoolController

#: BLAS/OpenMP threads inside the library's fits and simulations, and the CLI's ``blas_threads`` default
DEFAULT_BLAS_THREADS = 1

#: the outermost block's state: its limit, the module count when its limits were last applied, and the
#: ExitStack that restores them when it ends
_active: contextvars.ContextVar[_Outer | None] = contextvars.ContextVar("workbench_blas_threads", default=None)
_controller: dict[str, Any] = {}


class _Outer:
    """State of the outermost :func:`blas_threads` block."""

    def __init__(self, limit: int, stack: contextlib.ExitStack) -> None:
        self.limit, self.stack, self.n_modules = limit, stack, len(sys.modules)


def _thread_controller() -> ThreadpoolController:
    """A cached ThreadpoolController (building one inspects every loaded library: ~1 ms), rebuilt when
    modules were imported since (a library loaded later, e.g. torch's OpenMP, is then seen)."""
    n = len(sys.modules)
    if _controller.get("n_modules") != n:
        _controller["controller"] = ThreadpoolController()
        _controller["n_modules"] = n
    return _controller["controller"]


def _load_scipy_blas() -> None:
    """Load SciPy's own OpenBLAS (``scipy.linalg``; a library apart from NumPy's) before the outermost block
    limits the loaded libraries. Loaded later, inside a fit, it kept one thread per core until the next inner
    block: the refinement's Gram products (``narx.reduction``) ran two threads against the other pipelines'
    process and took 36 s instead of 17 (``experiment=bouc_wen``, 2026-12-25)."""
    import scipy.linalg  # noqa: F401


@contextlib.contextmanager
def blas_threads(limit: int | None = DEFAULT_BLAS_THREADS) -> Iterator[None]:
    """Limit BLAS and OpenMP threads to ``limit`` inside the block (None: leave them as they are).

    Nested blocks keep the outermost limit, and extend it to the libraries loaded since it began (torch
    imported on first use inside a run: its OpenMP pool would otherwise keep one thread per core, and two
    threads of tiny torch operations on a busy two-core machine made an RBF evaluation 5× slower); the
    outermost block restores every library it limited when it ends. ``limit`` must be a positive integer
    (ValueError naming it).
    """
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ValueError(f"blas_threads: limit must be a positive integer or None, got {limit!r}")
    outer = _active.get()
    if outer is not None:
        if outer.n_modules != len(sys.modules):  # libraries loaded since: limited until the outer block ends
            outer.stack.enter_context(_thread_controller().limit(limits=outer.limit))
            outer.n_modules = len(sys.modules)
        yield
        return
    if limit is None:
        yield
        return
    _load_scipy_blas()
    with contextlib.ExitStack() as stack:
        stack.enter_context(_thread_controller().limit(limits=limit))
        token = _active.set(_Outer(limit, stack))
        try:
            yield
        finally:
            _active.reset(token)
