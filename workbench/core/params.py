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
