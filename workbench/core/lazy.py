"""Modules imported on first use: SciPy's linear algebra costs ~0.2 s to import, and ``import
workbench.narx`` (or an aggregation, or a config error) should not pay for it before it is needed."""

from __future__ import annotations

import importlib
import resource
from types import ModuleType
from typing import Any


class LazyModule:
    """A stand-in for module ``name`` that imports it on the first attribute access."""

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str) -> Any:
        if self._module is None:
            self._module = import_module(self._name)
        return getattr(self._module, attr)

    def __repr__(self) -> str:
        return f"LazyModule({self._name!r}, loaded={self._module is not None})"


def lazy(name: str) -> LazyModule:
    """``lazy("scipy.linalg")`` behaves like the module, imported when first used."""
    return LazyModule(name)


def import_module(name: str) -> ModuleType:
    """``importlib.import_module(name)``; a shared library that fails to load (numba's ``libllvmlite.so``:
    "Could not find/load shared object file") under an address-space limit (``ulimit -v``) is a MemoryError
    saying so, with the limit, instead of a message about a missing file."""
    try:
        return importlib.import_module(name)
    except OSError as exc:
        limit = resource.getrlimit(resource.RLIMIT_AS)[0]
        if limit == resource.RLIM_INFINITY or "shared object" not in str(exc):
            raise
        raise MemoryError(
            f"{name}: a compiled library could not be loaded within the process's memory limit "
            f"(ulimit -v {limit // 1024} kB; numba's compiler needs several GB of address space): raise the "
            f"limit (ulimit -v unlimited) ({exc})"
        ) from exc
