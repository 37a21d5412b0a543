"""Modules imported on first use: SciPy's linear algebra costs ~0.2 s to import, and ``import
workbench.narx`` (or an aggregation, or a config error) should not pay for it before it is needed."""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any


class LazyModule:
    """A stand-in for module ``name`` that imports it on the first attribute access."""

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str) -> Any:
        if self._module is None:
            self._module = importlib.import_module(self._name)
        return getattr(self._module, attr)

    def __repr__(self) -> str:
        return f"LazyModule({self._name!r}, loaded={self._module is not None})"


def lazy(name: str) -> LazyModule:
    """``lazy("scipy.linalg")`` behaves like the module, imported when first used."""
    return LazyModule(name)
