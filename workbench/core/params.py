"""Constructor parameters of the config-mirrored classes (scikit-learn's ``get_params`` convention).

``__init__`` stores its arguments under their own names; :func:`constructor_params`
reads them back in signature order, so a Hydra config and ``get_params()`` list the same keys.
"""

from __future__ import annotations

import inspect
from typing import Any


def constructor_params(obj: Any) -> dict[str, Any]:
    """``{name: value}`` for every parameter of ``type(obj).__init__`` (``self`` excluded), in order."""
    names = [n for n in inspect.signature(type(obj).__init__).parameters if n != "self"]
    return {n: getattr(obj, n) for n in names}


def set_constructor_params(obj: Any, params: dict[str, Any]) -> Any:
    """Set constructor parameters of ``obj`` by name (scikit-learn's ``set_params``); returns ``obj``."""
    allowed = [n for n in inspect.signature(type(obj).__init__).parameters if n != "self"]
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise ValueError(f"{type(obj).__name__}: unknown parameter(s) {unknown}; allowed: {allowed}")
    for k, v in params.items():
        setattr(obj, k, v)
    return obj


def params_repr(obj: Any) -> str:
    """scikit-learn's estimator repr: ``ClassName(key=value, ...)`` with the parameters that differ from
    the constructor's defaults (all defaults: ``ClassName()``)."""
    sig = inspect.signature(type(obj).__init__).parameters
    changed = []
    for name, value in constructor_params(obj).items():
        default = sig[name].default
        try:
            same = default is not inspect.Parameter.empty and bool(default == value)
        except (TypeError, ValueError):  # arrays and other values without a truth value
            same = False
        if not same:
            changed.append(f"{name}={value!r}")
    return f"{type(obj).__name__}({', '.join(changed)})"


class ConstructorParams:
    """``get_params``/``set_params``/``__repr__`` from the constructor's signature (scikit-learn style:
    ``__init__`` stores its arguments under their own names)."""

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters (scikit-learn convention)."""
        return constructor_params(self)

    def set_params(self, **params: Any) -> Any:
        """Set constructor parameters by name (unknown names -> ValueError listing the allowed ones)."""
        return set_constructor_params(self, params)

    def __repr__(self) -> str:
        return params_repr(self)
