"""The activations of the residual networks f and h (docs/design.md, "Neural state-space baseline"): their names,
the compiled kernels' codes, and NumPy forms of each with its slope. No torch here: the pipeline validates a
name without importing it.

- ``tanh``: bounded (a tanh state map cannot make a run with a stable A unbounded), saturates outside the data,
  smooth everywhere;
- ``relu``: max(s, 0); its networks are piecewise linear and extrapolate linearly, slope 1 where s > 0 and 0
  elsewhere (torch's convention at s = 0).

The pipeline's defaults (tanh in the state map f, relu in the output map h) are in
``workbench.pipelines.neural_ss.Networks``.
"""

from __future__ import annotations

import numpy as np

#: the names, in the order of the kernels' codes (:func:`code`)
ACTIVATIONS = ("tanh", "relu")


def check(name: object, key: str = "activation") -> str:
    """``name`` when it is one of :data:`ACTIVATIONS`; else ValueError naming ``key`` and the allowed names."""
    if not isinstance(name, str) or name not in ACTIVATIONS:
        raise ValueError(f"{key} must be one of {list(ACTIVATIONS)}, got {name!r}")
    return name


def code(name: str) -> int:
    """The compiled kernels' code of ``name`` (its position in :data:`ACTIVATIONS`)."""
    return ACTIVATIONS.index(check(name))


def unit_codes(f: str, n_f: int, h: str, n_h: int) -> np.ndarray:
    """The codes (n_f + n_h,) int64 of the stacked hidden units of f (``n_f`` of activation ``f``) and h (``n_h``
    of ``h``), in the compiled rollout's order (f's units first)."""
    return np.array([code(f)] * n_f + [code(h)] * n_h, dtype=np.int64)


def value(name: str, s: np.ndarray) -> np.ndarray:
    """The activation of the pre-activations ``s`` (any shape)."""
    return np.tanh(s) if check(name) == "tanh" else np.maximum(s, 0.0)


def slope(name: str, a: np.ndarray) -> np.ndarray:
    """The derivative at the pre-activations whose activations are ``a`` (:func:`value`): 1 − a² for tanh,
    1 where a > 0 else 0 for relu."""
    return 1.0 - a * a if check(name) == "tanh" else (a > 0.0).astype(float)
