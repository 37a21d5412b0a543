"""The inverse of a fitted model for its command, by the model's kind (torch only loaded for an RBF model)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from workbench.control.loop import CommandInverse
from workbench.control.polynomial import PolynomialInverse
from workbench.narx.model import PolynomialNARX


def inverse_for(fitted: Any, command: str, scales: Mapping[str, float] | None = None) -> CommandInverse:
    """``PolynomialInverse`` for a fitted polynomial model (it has ``model``: a ``PolynomialNARX``),
    ``RBFInverse`` for an ``RBFFitted``; ValueError for any other kind (it names the kind).

    ``scales``: channel -> scale (model value = physical / scale); None: the model's own record of its units
    where it carries one (``fitted.scales`` with ``inputs``, ``input_scales``, ``output``, ``output_scale``),
    else physical units.
    """
    if scales is None:
        scales = model_scales(fitted)
    if isinstance(getattr(fitted, "model", None), PolynomialNARX):
        return PolynomialInverse(fitted, command, scales)
    if type(fitted).__name__ == "RBFFitted":  # torch is imported only for an RBF model
        from workbench.control.rbf import RBFInverse

        return RBFInverse(fitted, command, scales)
    raise ValueError(f"no inverse for a model of kind {type(fitted).__name__} (polynomial NARX and RBF-NARX have one)")


def model_scales(fitted: Any) -> dict[str, float]:
    """channel -> scale from a fitted model's record of its units (``fitted.scales``), {} without one."""
    rec = getattr(fitted, "scales", None)
    if rec is None or not hasattr(rec, "input_scales"):
        return {}
    out = {str(n): float(s) for n, s in zip(rec.inputs, rec.input_scales)}
    out[str(rec.output)] = float(rec.output_scale)
    return out
