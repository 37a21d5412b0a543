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
