"""Filters, columns and sorting over the rows of the run index (``runs list --where ... --columns ...``).

A *key* names one value of a run (:class:`Keys` resolves it against the rows, and rejects an unknown one
with the keys it could have meant):

- a run field: ``ref``, ``time``, ``status``, ``run_id``, ``data`` (the Hydra data choice, else the data
  class), ``data_file``, ``fingerprint``, ``commit``, ``dirty``, ``sweep``, ``job``, ``path``, ``error``;
- a metric: ``PIPELINE.SET.METRIC`` (``cluster.random.rrse``, ``cluster.random.loop_area.F-x``), a
  pipeline's own scalars ``PIPELINE.n_parameters`` and its ``PIPELINE.status``;
- a config-group choice (``system``, ``tracking``) or any key of the resolved config, dotted
  (``data.output_noise``, ``catalog.cluster.n_order``, ``seed``).

A filter is ``KEY OP VALUE`` with OP one of ``= != < <= > >=``; ``=`` compares numbers numerically and
anything else as text (``*`` and ``?`` are wildcards: ``commit=8f43*``). A run without the value matches
only ``KEY=null`` (``sweep=null``: single runs; ``sweep!=null``: sweep jobs).
"""

from __future__ import annotations

import difflib
import fnmatch
import json
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from workbench.runs.records import LOCATION_KEYS, flatten, number

FIELDS = (
    "ref",
    "time",
    "status",
    "run_id",
    "data",
    "data_file",
    "data_fingerprint",
    "git_commit",
    "dirty",
    "sweep",
    "job",
    "path",
    "error",
)
ALIASES = {"commit": "git_commit", "fingerprint": "data_fingerprint", "id": "ref", "dir": "path"}
OPS = ("<=", ">=", "!=", "==", "=", "<", ">")
_FILTER = re.compile(r"^\s*([^\s<>=!]+)\s*(<=|>=|!=|==|=|<|>)\s*(.*?)\s*$")


@dataclass(frozen=True)
class Filter:
    """One ``--where`` condition."""

    key: str
    op: str
    value: str
    text: str


def parse_filter(text: str) -> Filter:
    """``"cluster.random.rrse<0.05"`` -> Filter; ValueError naming the filter when it is malformed."""
    m = _FILTER.match(text)
    if not m or not m.group(3):
        raise ValueError(f"malformed filter {text!r}: expected KEY OP VALUE with OP one of {' '.join(OPS[:-2])} < >")
    key, op, value = m.groups()
    op = "=" if op == "==" else op
    if op in ("<", "<=", ">", ">=") and number(value) is None and _float(value) is None:
        raise ValueError(f"malformed filter {text!r}: {op} needs a number, got {value!r}")
    return Filter(key, op, value, text)


def _float(s: str) -> float | None:
    try:
        return float(s)
    except ValueError:
        return None


def text_of(v: Any) -> str:
    """A value as the command line writes it (Hydra's override syntax): ``null``, ``true``, ``[a,b]``."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(text_of(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return json.dumps(v, sort_keys=True, separators=(",", ":"), default=str)
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        return repr(v)
    return str(v)


def matches(value: Any, f: Filter) -> bool:
    """Whether ``value`` satisfies ``f`` (a missing value only satisfies ``=null``; ``!=null``: present)."""
    if value is None or f.value == "null":
        return (value is None) == (f.op == "=") if f.value == "null" and f.op in ("=", "!=") else False
    x, t = number(value) if not isinstance(value, str) else _float(value), _float(f.value)
    if f.op in ("<", "<=", ">", ">="):
        if x is None or t is None or math.isnan(x):
            return False
        return {"<": x < t, "<=": x <= t, ">": x > t, ">=": x >= t}[f.op]
    if x is not None and t is not None:
        equal = math.isclose(x, t, rel_tol=1e-9, abs_tol=1e-12) or x == t
    else:
        s = text_of(value)
        equal = s == f.value or (any(c in f.value for c in "*?") and fnmatch.fnmatchcase(s, f.value))
    return equal if f.op == "=" else not equal


class Keys:
    """The keys the rows of an index hold, and a getter per key (ValueError naming an unknown one)."""

    def __init__(self, rows: Sequence[Mapping[str, Any]]):
        self.pipelines: dict[str, set[str]] = {}
        self.metrics: set[str] = set()
        self.pipeline_scalars: set[str] = {"status"}
        self.sets: set[str] = set()
        self.choices: set[str] = set()
        self.config: set[str] = set()
        for r in rows:
            for p, s, m in r["metrics"]:
                self.pipelines.setdefault(p, set())
                if s:
                    self.pipelines[p].add(s)
                    self.sets.add(s)
                    self.metrics.add(m)
                else:
                    self.pipeline_scalars.add(m)
            for p in r["pipelines"]:
                self.pipelines.setdefault(p, set())
            self.choices.update(r["choices"])
            self.config.update(flatten(r["config"]))

    def _unknown(self, name: str, what: str, known: Sequence[str], where: str = "") -> ValueError:
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        listing = ", ".join(sorted(known)[:24]) + (", ..." if len(known) > 24 else "")
        where = f" in {where!r}" if where else ""
        return ValueError(f"unknown {what} {name!r}{where}{hint} (known: {listing or 'none: the index holds no runs'})")

    def getter(self, key: str) -> Callable[[Mapping[str, Any]], Any]:
        """The function row -> value of ``key`` (see the module docstring)."""
        name = ALIASES.get(key, key)
        if name in FIELDS:
            return lambda r: r.get(name)
        parts = key.split(".")
        if parts[0] in self.pipelines:
            return self._metric_getter(key, parts)
        if key.startswith("config."):
            key = key[len("config.") :]
        if key in self.choices and key not in self.config:
            return lambda r: r["choices"].get(key)
        if key in self.config:
            return lambda r: flatten(r["config"]).get(key)
        close = difflib.get_close_matches(key, [*FIELDS, *ALIASES, *self.choices, *self.config], n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ValueError(
            f"unknown key {key!r}{hint}: not a run field ({', '.join(FIELDS)}), a metric PIPELINE.SET.METRIC "
            f"(pipelines: {', '.join(self.pipelines) or 'none indexed'}), a config-group choice "
            f"({', '.join(sorted(self.choices)) or 'none recorded'}) or a key of the runs' configs "
            f"({len(self.config)} keys, e.g. data.output_noise, seed)"
        )

    def _metric_getter(self, key: str, parts: list[str]) -> Callable[[Mapping[str, Any]], Any]:
        p = parts[0]
        if len(parts) == 2:
            m = parts[1]
            if m == "status":
                return lambda r: (r["pipelines"].get(p) or {}).get("status")
            if m in self.pipeline_scalars:
                return lambda r: r["metrics"].get((p, "", m))
            if m in self.sets:
                raise ValueError(f"key {key!r} names a validation set: add the metric ({key}.rrse, {key}.nrmse, ...)")
            raise self._unknown(m, "pipeline value", sorted(self.pipeline_scalars), key)
        s, m = parts[1], ".".join(parts[2:])
        if s not in self.sets:
            raise self._unknown(s, "validation set", sorted(self.sets), key)
        if m not in self.metrics:
            raise self._unknown(m, "metric", sorted(self.metrics), key)
        return lambda r: r["metrics"].get((p, s, m))


def select(rows: Sequence[Mapping[str, Any]], filters: Sequence[str], keys: Keys | None = None) -> list[Mapping]:
    """The rows that satisfy every filter (parsed and resolved first: a bad one raises before any row)."""
    keys = keys or Keys(rows)
    parsed = [parse_filter(f) for f in filters]
    getters = [keys.getter(f.key) for f in parsed]
    for f, g in zip(parsed, getters):
        check_ordered(f, g, rows)
    return [r for r in rows if all(matches(g(r), f) for g, f in zip(getters, parsed))]


#: run fields that hold text: ``<``, ``<=``, ``>``, ``>=`` on them are refused (they would match no row)
TEXT_FIELDS = tuple(f for f in FIELDS if f not in ("job", "dirty"))


def check_ordered(f: Filter, getter: Callable[[Mapping[str, Any]], Any], rows: Sequence[Mapping[str, Any]]) -> None:
    """An ordering filter (``<``, ``<=``, ``>``, ``>=``) needs a numeric key: ValueError naming the key and
    the type of value it holds (``status<5``: text such as 'ok'), where today it would silently match no row."""
    if f.op not in ("<", "<=", ">", ">="):
        return
    name = ALIASES.get(f.key, f.key)
    sample = next((v for v in map(getter, rows) if v is not None and _numeric(v) is None), None)
    if name in TEXT_FIELDS or sample is not None:
        example = f" (e.g. {text_of(sample)!r})" if sample is not None else ""
        raise ValueError(
            f"filter {f.text!r}: {f.key!r} holds {_kind(sample)}{example}, not numbers: {f.op} compares numbers; "
            "use = or != (with * and ? as wildcards)"
        )


def _numeric(v: Any) -> float | None:
    return number(v) if not isinstance(v, str) else _float(v)


def _kind(v: Any) -> str:
    if v is None or isinstance(v, str):
        return "text"
    return {list: "lists", tuple: "lists", dict: "mappings"}.get(type(v), type(v).__name__)


def sort_rows(rows: Sequence[Mapping[str, Any]], sort: Sequence[str], keys: Keys) -> list[Mapping]:
    """Rows sorted by each key of ``sort`` in turn (``-key``: descending); missing values last."""
    out = list(rows)
    for key in reversed(list(sort)):
        desc = key.startswith("-")
        g = keys.getter(key.lstrip("-"))

        def k(r: Mapping[str, Any], g: Callable = g) -> tuple:
            v = g(r)
            x = number(v) if not isinstance(v, str) else None
            return (x is None, x if x is not None else text_of(v))

        present = [r for r in out if g(r) is not None]
        missing = [r for r in out if g(r) is None]
        out = sorted(present, key=k, reverse=desc) + missing
    return out


def config_differences(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The dotted config keys whose values differ among ``rows`` (locations excluded), sorted."""
    flats = [flatten({k: v for k, v in r["config"].items() if k not in LOCATION_KEYS}) for r in rows]
    keys = sorted({k for f in flats for k in f})
    return [k for k in keys if len({text_of(f.get(k)) for f in flats}) > 1]


def run_value(row: Mapping[str, Any], key: str) -> Any:
    """The value of ``key`` in a run: a config-group choice (``data`` -> ``csv_damper``), else the dotted
    config key's value (a mapping for a key above the leaves), None where the run has none."""
    if key in (row.get("choices") or {}):
        return row["choices"][key]
    node: Any = row.get("config") or {}
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _under(key: str, prefixes: Sequence[str]) -> bool:
    return any(key == p or key.startswith(p + ".") for p in prefixes)


def overridden_keys(rows: Sequence[Mapping[str, Any]]) -> list[str] | None:
    """The keys the command lines of ``rows`` set (config keys and config groups, locations excluded), in the
    order first given; None when no run has a Hydra record of its command line (a run without one, made by
    the library, set nothing: its values are its config's)."""
    if not any(r.get("overrides") is not None for r in rows):
        return None
    keys = dict.fromkeys(k for r in rows for k in r.get("overrides") or {} if not _under(k, LOCATION_KEYS))
    return list(keys)


def varying_keys(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The keys that tell ``rows`` apart: what a comparison groups by and a listing shows.

    - A key whose value follows another's (an interpolation in Hydra's record, ``catalog.rbf.seed: ${seed}``)
      is no axis of its own, unless a command line set it.
    - Where every run recorded its command line, the keys it set whose values differ come first (a swept
      ``seed``, ``data.output_noise``, a group such as ``data``). When a group's choice differs, the keys it
      brought are its consequences and not listed; otherwise every other differing config key is (a default
      that changed between commits, say).
    - Without any record of the command lines: the config keys that differ, less the interpolated ones.
    """
    set_by_user = overridden_keys(rows)
    derived = sorted({k for r in rows for k in r.get("derived") or []} - set(set_by_user or ()))
    differ = [k for k in config_differences(rows) if not _under(k, derived)]
    if not set_by_user:
        return differ
    swept = [k for k in set_by_user if len({text_of(run_value(r, k)) for r in rows}) > 1]
    groups = [k for k in swept if any(k in (r.get("choices") or {}) for r in rows)]
    if groups:
        return sorted(swept)
    return sorted(swept) + [k for k in differ if not _under(k, swept)]


def default_columns(rows: Sequence[Mapping[str, Any]], max_config: int = 6) -> list[str]:
    """``ref time status data commit``, the keys that tell ``rows`` apart (:func:`varying_keys`, at most
    ``max_config``; a ``catalog.*`` key only where a command line set it, the ``data`` choice is a column of
    its own), per pipeline its free-run RRSE on the first validation set, and for every pipeline that is not a
    linear baseline its ratio to the best one there (``ratio_to_linear``)."""
    cols = ["ref", "time", "status", "data", "commit"]
    set_by_user = set(overridden_keys(rows) or ())
    varying = [k for k in varying_keys(rows) if k != "data" and (k in set_by_user or not k.startswith("catalog."))]
    cols += varying[:max_config]
    seen: dict[str, str] = {}
    ratios: dict[str, str] = {}
    for r in rows:
        for p, s, m in r["metrics"]:
            if s and m == "rrse" and p not in seen:
                seen[p] = s
    for r in rows:
        for p, s, m in r["metrics"]:
            if s == seen.get(p) and m == "ratio_to_linear" and not r["metrics"].get((p, "", "linear_baseline")):
                ratios.setdefault(p, s)
    return cols + [f"{p}.{s}.rrse" for p, s in seen.items()] + [f"{p}.{s}.ratio_to_linear" for p, s in ratios.items()]


def table_rows(rows: Sequence[Mapping[str, Any]], columns: Sequence[str], keys: Keys) -> list[dict[str, Any]]:
    """``[{column: value}]`` for the chosen columns."""
    getters = [keys.getter(c) for c in columns]
    return [{c: g(r) for c, g in zip(columns, getters)} for r in rows]
