"""Model files: ``load_model(path)`` and ``save_model(fitted, path)`` for every pipeline's fitted model
(docs/design.md, "Model files"). The RBF model (torch) is imported only when a file holds one, so reading a
polynomial model stays light."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from workbench.core.io import read_json, verify_checksum, write_checked_json
from workbench.pipelines.base import Fitted
from workbench.pipelines.polynomial_fitted import FITTED_KIND, PolynomialFitted

#: ``kind`` of the RBF-NARX model document (``workbench.rbf.fitted.MODEL_KIND``, kept here so that reading
#: a polynomial model imports no torch)
RBF_KIND = "RBFNARX"
#: ``kind`` of the neural state-space model document (``workbench.neural.fitted.MODEL_KIND``; torch imported on use)
NEURAL_SS_KIND = "NeuralSS"
#: every model kind a model file may hold
MODEL_KINDS = (FITTED_KIND, RBF_KIND, NEURAL_SS_KIND)


def load_model(path: str | os.PathLike[str], *, scales: Mapping[str, Any] | None = None, device: str = "cpu") -> Fitted:
    """One model file (a ``PolynomialFitted``, ``RBFNARX`` or ``NeuralSS`` document) as a fitted model that takes and
    returns physical values.

    ``scales``: for a file of format version 1 (which holds no channel scales), the data block of its run's
    summary (``summary["data"]``; :func:`workbench.load_run` passes it); such a file is refused without it,
    with how to re-create it. ``device``: where an RBF model runs. Every error is a ValueError naming the
    file (FileNotFoundError for a missing one).
    """
    path = Path(path)
    if not path.exists():  # a FIFO or device exists: read_json names what it is
        raise FileNotFoundError(f"model file {path} does not exist")
    doc = read_json(path)
    kind = doc.get("kind") if isinstance(doc, dict) else None
    try:
        if kind == FITTED_KIND:
            model = PolynomialFitted.from_dict(doc, scales=scales)
            verify_checksum(doc)  # required (kind and version first, for their own messages)
            return model
        if kind == RBF_KIND:
            from workbench.rbf.fitted import RBFFitted

            return RBFFitted.load(path, device=device, scales=scales)  # checks its required checksum
        if kind == NEURAL_SS_KIND:
            from workbench.neural.fitted import NeuralSSFitted

            return NeuralSSFitted.load(path)  # checks its required checksum
    except ValueError as exc:
        raise ValueError(exc if str(path) in str(exc) else f"{path}: {exc}") from None
    raise ValueError(f"{path}: not a model file (kind={kind!r}; expected one of {list(MODEL_KINDS)})")


def save_model(fitted: Fitted, path: str | os.PathLike[str], *, metadata: Mapping[str, Any] | None = None) -> Path:
    """Write ``fitted`` to ``path`` as one JSON file, atomically (``fitted.save``; ``run`` = ``metadata``),
    carrying its required checksum (``core.io.write_checked_json``, the file-level envelope whatever the
    document holds); returns the path written."""
    saved = fitted.save(path, metadata=metadata)
    written = Path(saved[0] if isinstance(saved, tuple) else saved)
    write_checked_json(written, read_json(written), indent=1)
    return written
