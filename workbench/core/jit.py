"""numba's ``njit`` with its on-disk cache, and a run never lost to that cache.

numba writes a compiled function's machine code beside its module (``__pycache__/*.nbi``, ``*.nbc``);
that write raises (``EFBIG`` under a file-size limit, ``ENOSPC`` on a full disk, an I/O error) out of the
compilation itself, and every pipeline that needs the function would fail. :func:`cached_njit` compiles
with the cache, and when the cache cannot be written compiles again without it (logged once per
function): the same machine code, only not kept for the next process. Imported by the compiled modules
only (numba's import costs ~0.5 s).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from numba import njit

log = logging.getLogger("workbench.core.jit")


def cached_njit(*signature: Any, **options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(*signature, cache=True, **options)``, falling back to ``cache=False`` when numba cannot
    write its cache (an ``OSError`` while saving, see the module docstring).

    Parameters
    ----------
    *signature
        The explicit signature(s), as for ``njit`` (none: compiled on first use).
    **options
        Further ``njit`` options (``nogil``, ...).

    Returns
    -------
    callable
        The decorator.
    """

    def compile_it(func: Callable[..., Any]) -> Any:
        try:
            return njit(*signature, cache=True, **options)(func)
        except OSError as exc:
            log.warning(
                "numba could not write its cache for %s (%s); compiled without the cache", func.__qualname__, exc
            )
            return njit(*signature, **options)(func)

    return compile_it
