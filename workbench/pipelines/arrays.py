"""``fit`` from NumPy arrays, scikit-learn style, for every pipeline (docs/design.md, "Library use").

A pipeline derives from :class:`ArrayPipeline` and implements ``fit_dataset(train: Dataset) -> Fitted``, which
builds the fitted model complete (its channels' units and scales from ``train`` included). The base class's
``fit`` is the one entry point users call:

- ``fit(U, y=None, *, dt=1.0, inputs=None, output="y", units=None, scaling="maxabs")``: ``U`` a
  :class:`Dataset` (``y`` None, the options left at their defaults), or U (N, n_inputs) and y (N,) in
  physical units that become a record (:meth:`Dataset.from_arrays`), scaled as the data sources scale
  the identification set (max-abs by default, ``scaling="none"`` for none), so that the model equals the
  one the CLI identifies from the same record;
- BLAS/OpenMP threads limited while it runs (:func:`workbench.core.threads.blas_threads`, as the CLI
  does), so a library fit is as fast as the CLI's on a busy machine.

"""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from typing import Any

from workbench.core.threads import blas_threads
from workbench.data import Dataset, Scaling
from workbench.data.scaling import check_scaling_kind
from workbench.pipelines.base import Fitted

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


class ArrayPipeline:
    """Base of the pipelines: :meth:`fit` from a Dataset or from arrays (module docstring); a subclass
    implements :meth:`fit_dataset`."""

    def fit(
        self,
        U: Any,
        y: Any = None,
        *,
        dt: float = 1.0,
        inputs: Sequence[str] | None = None,
        output: str = "y",
        units: Mapping[str, str] | None = None,
        scaling: str = DEFAULT_SCALING,
    ) -> Fitted:
        """Identify a model on the identification record; returns the fitted model (protocol ``Fitted``).

        Parameters
        ----------
        U : Dataset or array_like, shape (N, n_inputs)
            The identification record (a :class:`~workbench.data.Dataset`, scaled or not, used as it is), or
            its inputs in physical units, one column per input channel (N samples).
        y : array_like, shape (N,), optional
            The measured output in physical units; needed with arrays, None with a Dataset.
        dt : float
            Sampling interval of the arrays (s).
        inputs : sequence of str, optional
            The input channels' names in column order (default ``u1, u2, …``).
        output : str
            The output channel's name.
        units : mapping of str to str, optional
            Channel name -> unit, recorded in the model (its equation and files print them).
        scaling : str
            ``maxabs`` (the data sources' default: every channel divided by its largest magnitude) or ``none``.

        The options (``dt`` … ``scaling``) describe arrays: with a Dataset they must keep their defaults (it
        carries its own; ValueError naming the ones given).
        """
        options = {"dt": dt, "inputs": inputs, "output": output, "units": units, "scaling": scaling}
        if isinstance(U, Dataset):
            given = sorted(k for k, v in options.items() if v != ARRAY_OPTION_DEFAULTS[k])
            if given:
                raise ValueError(f"{given}: options of fit(U, y) from arrays; a Dataset carries its own")
        train = training_dataset(U, y, **options)
        with blas_threads():
            return self.fit_dataset(train)

    def fit_dataset(self, train: Dataset) -> Fitted:
        """Identify a model on the identification record ``train`` (the pipeline's own method)."""
        raise NotImplementedError(f"{type(self).__name__} implements no fit_dataset(train)")


#: the defaults of :meth:`ArrayPipeline.fit`'s array options (``dt``, ``inputs``, ``output``, ``units``, ``scaling``)
ARRAY_OPTION_DEFAULTS = {
    k: v.default for k, v in inspect.signature(ArrayPipeline.fit).parameters.items() if v.kind is v.KEYWORD_ONLY
}
