"""The base of every pipeline part (docs/design.md, "Pipelines"), and the parameter protocol of a class composed
of parts.

A part is a frozen dataclass checked when it is built: a ``Literal`` field accepts only its listed values, and a
bad value raises ValueError whose message starts with the field's name (the application prefixes the config
path, e.g. ``catalog.rbf.free_run.epochs``). The polynomial pipelines' parts live in
:mod:`workbench.pipelines.parts`, the RBF network's in :mod:`workbench.rbf.parts`, the neural state-space model's
in :mod:`workbench.pipelines.neural_ss`; the base sits here, in the bottom layer, so that every layer can define
parts.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from workbench.core.params import constructor_params, params_repr, set_constructor_params
from workbench.core.validation import literal_fields


@dataclass(frozen=True)
class Part:
    """A typed, immutable pipeline part: ``Literal`` fields and :meth:`check` run when it is built."""

    def __post_init__(self) -> None:
        literal_fields(self)
        self.check()

    def check(self) -> None:
        """Value checks beyond the ``Literal`` fields (ValueError starting with the field name)."""

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """``{field: value}`` in declaration order (scikit-learn's ``get_params``)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def replace(self, **params: Any) -> Part:
        """A copy with ``params`` changed and checked; an unknown name -> ValueError listing the fields."""
        allowed = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(params) - set(allowed))
        if unknown:
            raise ValueError(f"{type(self).__name__}: unknown parameter(s) {unknown}; allowed: {allowed}")
        return dataclasses.replace(self, **params)


def plain_part(part: Part) -> dict[str, Any]:
    """``part.get_params()`` with tuples as lists (JSON values)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in part.get_params().items()}


class ComposedParams:
    """``get_params``/``set_params``/``__repr__`` of a class whose constructor takes parts (scikit-learn style:
    ``__init__`` stores its arguments under their own names).

    ``get_params(deep=True)`` lists every part's fields as ``part__field`` beside the parts;
    ``set_params(part__field=value)`` replaces the part by a checked copy; ``type(p)(**p.get_params(deep=False))``
    is an equal object (scikit-learn's ``clone``).
    """

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters in signature order; ``deep``: also ``part__field`` for every part's field."""
        params = constructor_params(self)
        if deep:
            for key, value in list(params.items()):
                if isinstance(value, Part):
                    params.update({f"{key}__{k}": v for k, v in value.get_params().items()})
        return params

    def set_params(self, **params: Any) -> Any:
        """Set constructor parameters by name and part fields as ``part__field`` (unknown names and bad values
        -> ValueError naming them); returns ``self``."""
        nested: dict[str, dict[str, Any]] = {}
        unknown = sorted(k for k in params if "__" in k and k not in self.get_params(deep=True))
        if unknown:
            raise ValueError(
                f"{type(self).__name__}: unknown parameter(s) {unknown}; allowed: {list(self.get_params())}"
            )
        for key, value in params.items():
            part, sep, sub = key.partition("__")
            if sep:
                nested.setdefault(part, {})[sub] = value
        set_constructor_params(self, {k: v for k, v in params.items() if "__" not in k})
        for part, sub in nested.items():
            try:
                setattr(self, part, getattr(self, part).replace(**sub))
            except ValueError as exc:
                raise ValueError(f"{part}__{exc}") from None
        return self

    def plain_params(self) -> dict[str, Any]:
        """``get_params(deep=False)`` as JSON values: each part as a ``{field: value}`` object."""
        return {k: plain_part(v) if isinstance(v, Part) else v for k, v in self.get_params(deep=False).items()}

    def __repr__(self) -> str:
        return params_repr(self)
