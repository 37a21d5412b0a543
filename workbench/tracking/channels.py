"""Which channels a recording plots, read from the data (no system's names hard-coded elsewhere).

``loop_pairs(bundle)``: the (x, y) channel pairs of the loop views; ``multi_valued(bundle)``: the
branch-selector input (the damper's ``sign(v)``). Both are the system's declarations in the ``DataBundle``
(``bundle.loops`` / ``bundle.multi_valued``); recorded data that declares no loop gets the output against
its first inputs. ``plane_name(x, y)`` is the entity-path part of a loop plane (``"F-x"``).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def multi_valued(bundle: Any) -> str | None:
    """The input that selects a branch of a multi-valued map (``bundle.multi_valued``), or None."""
    return bundle.multi_valued


def _default_pairs(bundle: Any) -> tuple[tuple[str, str], ...]:
    """For data that declares no loop: every input that is not the branch selector against the output
    (at most two)."""
    ds = bundle.identification
    y = ds.output_name
    sel = multi_valued(bundle)
    xs = [k for k in ds.inputs if k != sel][:2]
    return tuple((k, y) for k in xs)


def loop_pairs(bundle: Any) -> tuple[tuple[str, str], ...]:
    """(x, y) channel pairs of the loop views: the bundle's declaration, or (none declared)
    :func:`_default_pairs`. Pairs naming a channel the identification set lacks raise ``ValueError``."""
    pairs = tuple((str(a), str(b)) for a, b in bundle.loops) or _default_pairs(bundle)
    chans = bundle.identification.channels
    for a, b in pairs:
        for c in (a, b):
            if c not in chans:
                raise ValueError(f"loop pair ({a!r}, {b!r}): no channel {c!r}; channels: {list(chans)}")
    return pairs


def plane_name(x: str, y: str) -> str:
    """Entity-path name of the (x, y) plane: ``"<y>-<x>"`` (``"F-x"``, ``"F-v"``, ``"y-u"``)."""
    return f"{y}-{x}"


def scale(bundle: Any, name: str) -> float:
    """Physical value of 1 scaled unit of channel ``name`` (1.0 when the channel is not scaled)."""
    try:
        return float(bundle.scaling.scale(name))
    except (AttributeError, KeyError, ValueError):
        return 1.0


def unit(ds: Any, name: str) -> str:
    """The channel's unit ("" when it has none or is dimensionless)."""
    u = (getattr(ds, "units", None) or {}).get(name) or ""
    return "" if u == "1" else str(u)


def with_unit(ds: Any, name: str) -> str:
    """``"F [N]"`` (or ``"sign(v)"`` without a unit)."""
    u = unit(ds, name)
    return f"{name} [{u}]" if u else name


def cycle_channel(bundle: Any) -> str | None:
    """The channel whose last full cycle the loop views show: the x of the first loop pair."""
    pairs = loop_pairs(bundle)
    return pairs[0][0] if pairs else None


def finite_extent(v: np.ndarray) -> float:
    """max |v| over the finite values (1.0 when there are none or it is 0): a display scale."""
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    m = float(np.max(np.abs(v))) if v.size else 0.0
    return m if m > 0 else 1.0
