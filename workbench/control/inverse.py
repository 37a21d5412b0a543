"""The inverse of a fitted model for its command, by the model's kind (torch only loaded for the torch models)."""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

from workbench.control.loop import CommandInverse
from workbench.control.polynomial import PolynomialInverse
from workbench.narx.model import PolynomialNARX
from workbench.pipelines.io import NEURAL_SS_KIND, RBF_KIND

#: model ``kind`` -> the module and class of its inverse; imported when such a model is inverted, so that
#: inverting a polynomial model never loads torch
TORCH_INVERSES = {
    RBF_KIND: ("workbench.control.rbf", "RBFInverse"),
    NEURAL_SS_KIND: ("workbench.control.neural", "NeuralSSInverse"),
}


def inverse_for(fitted: Any, command: str, scales: Mapping[str, float] | None = None) -> CommandInverse:
    """``PolynomialInverse`` for a fitted polynomial model (it has ``model``: a ``PolynomialNARX``),
    ``RBFInverse`` for an RBF-NARX model, ``NeuralSSInverse`` for a neural state-space model (by the model's
    ``kind``, :data:`TORCH_INVERSES`); ValueError for any other kind (it names the kind).

    ``scales``: channel -> scale (model value = physical / scale); None: the model's own record of its units
    where it carries one (``fitted.scales`` with ``inputs``, ``input_scales``, ``output``, ``output_scale``),
    else physical units.
    """
    if scales is None:
        scales = model_scales(fitted)
    if isinstance(getattr(fitted, "model", None), PolynomialNARX):
        return PolynomialInverse(fitted, command, scales)
    kind = getattr(fitted, "kind", None)
    if kind in TORCH_INVERSES:
        module, name = TORCH_INVERSES[kind]
        return getattr(importlib.import_module(module), name)(fitted, command, scales)
    raise ValueError(
        f"no inverse for a model of kind {type(fitted).__name__} (polynomial NARX, RBF-NARX and the neural "
        "state-space model have one)"
    )


def model_scales(fitted: Any) -> dict[str, float]:
    """channel -> scale from a fitted model's record of its units (``fitted.scales``), {} without one."""
    rec = getattr(fitted, "scales", None)
    if rec is None or not hasattr(rec, "input_scales"):
        return {}
    out = {str(n): float(s) for n, s in zip(rec.inputs, rec.input_scales)}
    out[str(rec.output)] = float(rec.output_scale)
    return out
