"""``fit`` from NumPy arrays, scikit-learn style, for every pipeline (docs/design.md, "Library use").

A pipeline class that lists :class:`ArrayFit` among its bases keeps its own ``fit(train: Dataset)`` and
gains, around it:

- ``fit(U, y, *, dt=1.0, inputs=None, output="y", units=None, scaling="maxabs")``: U (N, n_inputs) and
  y (N,) in physical units become a record (:meth:`Dataset.from_arrays`), scaled as the data sources scale
  the identification set (max-abs by default, ``scaling="none"`` for none), so that the model equals the
  one the CLI identifies from the same record;
- BLAS/OpenMP threads limited while it runs (:func:`workbench.core.threads.blas_threads`, as the CLI
  does), so a library fit is as fast as the CLI's on a busy machine;
- the fitted model's record of its identification data: channel names, units and scales
  (``fitted.record_identification(train)``), so that it takes and returns physical values.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from workbench.core.threads import blas_threads
from workbench.data import Dataset, Scaling
from workbench.data.scaling import check_scaling_kind

#: the scaling of a record given as arrays (the data sources' default, ``scaling: maxabs``)
DEFAULT_SCALING = "maxabs"


def training_dataset(
    data: Any,
    y: Any = None,
    *,
    dt: float = 1.0,
    inputs: Sequence[str] | None = None,
    output: str = "y",
    units: Mapping[str, str] | None = None,
    scaling: str = DEFAULT_SCALING,
) -> Dataset:
    """The identification Dataset of ``fit``: ``data`` itself when it is a Dataset (``y`` must then be
    None), else :meth:`Dataset.from_arrays` of (``data``, ``y``) scaled by ``scaling``."""
    if isinstance(data, Dataset):
        if y is not None:
            raise ValueError("y: give either a Dataset or the arrays U and y, not both")
        return data
    if y is None:
        raise ValueError("y: fit(U, y) needs the measured output y (N,) with the inputs U (N, n_inputs)")
    ds = Dataset.from_arrays(data, y, dt=dt, inputs=inputs, output=output, units=units, name="identification")
    kind = check_scaling_kind(scaling)
    return Scaling.fit(ds, kind).apply(ds)


def _array_fit_signature() -> inspect.Signature:
    """``(self, data, y=None, *, dt=1.0, inputs=None, output='y', units=None, scaling='maxabs')``: the wrapped
    ``fit``'s own (``functools.wraps`` would show the pipeline's ``(self, train)``)."""
    p = inspect.Parameter
    options = inspect.signature(training_dataset).parameters
    params = [p("self", p.POSITIONAL_OR_KEYWORD)] + [
        v.replace(annotation=inspect.Parameter.empty) if k in ("data", "y") else v for k, v in options.items()
    ]
    return inspect.Signature(params, return_annotation="Fitted")


ARRAY_FIT_SIGNATURE = _array_fit_signature()


def accepting_arrays(fit_dataset: Callable[[Any, Dataset], Any]) -> Callable[..., Any]:
    """``fit(train: Dataset)`` -> ``fit(train | U, y=None, **array_options)`` (module docstring)."""

    @functools.wraps(fit_dataset)
    def fit(self: Any, data: Any, y: Any = None, **options: Any) -> Any:
        if isinstance(data, Dataset) and options:
            raise ValueError(f"{sorted(options)}: options of fit(U, y) from arrays; a Dataset carries its own")
        train = training_dataset(data, y, **options)
        with blas_threads():
            fitted = fit_dataset(self, train)
        record = getattr(fitted, "record_identification", None)
        if record is not None:
            record(train)
        return fitted

    fit.__doc__ = (fit_dataset.__doc__ or "").rstrip() + (
        "\n\n        Also ``fit(U, y, *, dt=1.0, inputs=None, output='y', units=None, scaling='maxabs')`` with "
        "U (N, n_inputs), y (N,)\n        in physical units (``workbench.pipelines.arrays``).\n"
    )
    fit.__signature__ = ARRAY_FIT_SIGNATURE  # type: ignore[attr-defined]  # help() and IDEs, not (train)
    fit._accepts_arrays = True  # type: ignore[attr-defined]
    return fit


class ArrayFit:
    """Mixin: the subclass's ``fit(train)`` also takes arrays, limits BLAS threads and records the
    identification scales in the fitted model (:func:`accepting_arrays`)."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        fit = cls.__dict__.get("fit")
        if fit is not None and not getattr(fit, "_accepts_arrays", False):
            cls.fit = accepting_arrays(fit)  # type: ignore[attr-defined]
