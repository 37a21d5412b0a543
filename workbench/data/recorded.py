"""Recorded data: ``read_csv``/``save_csv`` and the ``CSVData`` builder."""
from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from workbench.core.validation import as_generator
from workbench.data.bundle import DataBundle, _finish, _plain, _seed_info, _split_point, _str_list
from workbench.data.channels import TRANSFORMS, _is_call, make_dataset
from workbench.core.dataset import Dataset
from workbench.data.noise import _noise_fractions, add_noise
from workbench.core.params import constructor_params
from workbench.data.scaling import check_scaling_kind



class _Columns(Mapping):
    """Read-only mapping of CSV columns, converted to float on first access so that only
    the columns actually used are validated (bad values raise ``ValueError``)."""

    def __init__(self, header: list[str], rows: list[list[str]], path: str, first_line: int) -> None:
        self._index = {h: i for i, h in enumerate(header)}
        self._rows = rows
        self._path = path
        self._line0 = first_line
        self._cache: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        if key in self._cache:
            return self._cache[key]
        if key not in self._index:
            raise KeyError(key)
        j = self._index[key]
        out = np.empty(len(self._rows), dtype=float)
        for r, row in enumerate(self._rows):
            cell = row[j].strip()
            try:
                val = float(cell)
            except ValueError:
                raise ValueError(
                    f"{self._path}: column {key!r} has a non-numeric value {cell!r} at data row {r} "
                    f"(line {self._line0 + r})"
                ) from None
            if not math.isfinite(val):
                raise ValueError(
                    f"{self._path}: column {key!r} has a non-finite value {cell!r} at data row {r} "
                    f"(line {self._line0 + r})"
                )
            out[r] = val
        out.setflags(write=False)
        self._cache[key] = out
        return out

    def __iter__(self):
        return iter(self._index)

    @property
    def n_rows(self) -> int:
        return len(self._rows)

    def __len__(self) -> int:
        return len(self._index)


def read_csv(
    path: str | os.PathLike[str], *, columns: Mapping[str, str] | None = None, delimiter: str = ","
) -> "_Columns":
    """Read a CSV with a header row of column names; returns a lazy column mapping.

    ``columns`` renames ``{file name: channel name}``. Rows with a wrong number of
    fields, duplicate names and (on access) non-numeric or non-finite values raise
    ``ValueError`` with the column and row. Blank lines are not allowed inside the data.
    """
    path_s = os.fspath(path)
    try:  # utf-8-sig: a byte-order mark (spreadsheet exports) must not become part of the first name
        with open(path_s, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh, delimiter=delimiter))
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path_s}: not a UTF-8 text file ({exc})") from None
    except csv.Error as exc:  # e.g. a field longer than csv.field_size_limit()
        raise ValueError(f"{path_s}: malformed CSV ({exc})") from None
    if not rows:
        raise ValueError(f"{path_s}: empty file, expected a header row of column names")
    header = [h.strip() for h in rows[0]]
    data = rows[1:]
    while data and not any(c.strip() for c in data[-1]):
        data.pop()  # trailing newline(s) at the end of the file
    for r, row in enumerate(data):
        if len(row) != len(header):
            raise ValueError(
                f"{path_s}: data row {r} (line {r + 2}) has {len(row)} fields, the header has {len(header)}"
            )
    if columns:
        missing = [k for k in columns if k not in header]
        if missing:
            raise ValueError(f"{path_s}: columns to rename {missing} not in the header {header}")
        header = [str(columns.get(h, h)) for h in header]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise ValueError(f"{path_s}: duplicate column name(s) {dup}")
    return _Columns(header, data, path_s, 2)


def save_csv(path: str | os.PathLike[str], columns: Mapping[str, Any], *, delimiter: str = ",") -> Path:
    """Write equal-length columns (header + rows, ``repr`` floats: exact round trip)."""
    names = [str(k) for k in columns]
    arrays = [np.asarray(columns[k], dtype=float) for k in columns]
    n = {a.shape for a in arrays}
    if len(n) != 1 or any(a.ndim != 1 for a in arrays):
        raise ValueError(f"columns must be one-dimensional of equal length, got shapes {[a.shape for a in arrays]}")
    p = Path(path)
    with open(p, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, delimiter=delimiter)
        w.writerow(names)
        for row in zip(*(a.tolist() for a in arrays)):
            w.writerow([repr(v) for v in row])
    return p


class CSVData:
    """Recorded data from a CSV file; ``build(seed) -> DataBundle``.

    The record is split into the identification set (first ``n_identification``
    samples, or ``1 - validation_fraction`` of the record when ``n_identification`` is
    None) and one validation set named ``"recorded"`` (the rest). The sampling step comes
    from ``time_column`` (uniform steps required) or ``dt`` (both given: they must agree).
    ``inputs``/``aux`` are channel expressions (``derive_channel``); noise and scaling as
    in ``MRDamperData`` (noise fractions apply to the columns used, ``seed`` drives it).
    """

    def __init__(
        self,
        path: str,
        time_column: str | None = None,
        dt: float | None = None,
        columns: Mapping[str, str] | None = None,
        inputs: Sequence[str] = ("E", "v", "sign(v)"),
        output: str = "F",
        aux: Sequence[str] = ("x",),
        n_identification: int | None = None,
        validation_fraction: float = 0.5,
        scaling: str = "maxabs",
        output_noise: float = 0.0,
        input_noise: float | Mapping[str, float] = 0.0,
        noise_on_validation: bool = False,
        units: Mapping[str, str] | None = None,
        delimiter: str = ",",
    ) -> None:
        self.path = path
        self.time_column = time_column
        self.dt = dt
        self.columns = columns
        self.inputs = inputs
        self.output = output
        self.aux = aux
        self.n_identification = n_identification
        self.validation_fraction = validation_fraction
        self.scaling = scaling
        self.output_noise = output_noise
        self.input_noise = input_noise
        self.noise_on_validation = noise_on_validation
        self.units = units
        self.delimiter = delimiter

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters as a JSON-friendly dict."""
        return {k: _plain(v) for k, v in constructor_params(self).items()}

    def build(self, seed: int | np.random.Generator = 0) -> DataBundle:
        """Read, validate, split, add noise, derive channels and scale."""
        inputs = _str_list(self.inputs, "inputs")
        aux = _str_list(self.aux, "aux")
        check_scaling_kind(self.scaling)
        cols = read_csv(self.path, columns=dict(self.columns) if self.columns else None, delimiter=self.delimiter)
        n = cols.n_rows
        if n < 2:
            raise ValueError(f"{self.path}: the record has {n} data rows, need at least 2")
        names = list(cols)
        needed = [self.output, *inputs, *aux]
        if self.time_column is not None and self.time_column not in names:
            raise ValueError(f"{self.path}: missing time column {self.time_column!r}; columns: {names}")
        # measured channels: every column except time; resolve expressions against them
        used: list[str] = []
        _collect_columns(needed, [k for k in names if k != self.time_column], used, self.path)
        measured = {k: np.asarray(cols[k]) for k in used}
        # sampling
        if self.time_column is not None:
            t = np.array(cols[self.time_column], dtype=float)
            steps = np.diff(t)
            h = (t[-1] - t[0]) / (n - 1)
            if not h > 0:
                raise ValueError(f"{self.path}: time column {self.time_column!r} is not increasing")
            bad = np.flatnonzero(np.abs(steps - h) > 1e-6 * h)
            if bad.size:
                r = int(bad[0])
                raise ValueError(
                    f"{self.path}: non-uniform time steps in column {self.time_column!r}: step {steps[r]!r} "
                    f"between data rows {r} and {r + 1}, mean step {h!r}"
                )
            if self.dt is not None:
                dt = float(self.dt)
                if not (dt > 0 and math.isfinite(dt)):
                    raise ValueError(f"dt must be positive and finite, got {self.dt!r}")
                if abs(dt - h) > 1e-6 * h:
                    raise ValueError(f"dt={self.dt!r} disagrees with the time column step {h!r}")
        else:
            if self.dt is None:
                raise ValueError("give time_column or dt: the sampling step is unknown")
            dt = float(self.dt)
            if not (dt > 0 and math.isfinite(dt)):
                raise ValueError(f"dt must be positive and finite, got {self.dt!r}")
            t = dt * np.arange(n, dtype=float)
        # split
        if self.n_identification is not None:
            n_id = _split_point(n, self.n_identification, True, f"{self.path}")
        else:
            frac = float(self.validation_fraction)
            if not 0.0 < frac < 1.0:
                raise ValueError(f"validation_fraction must be in (0, 1), got {self.validation_fraction!r}")
            n_id = _split_point(n, n - int(round(frac * n)), True, f"{self.path}")
        fractions = _noise_fractions(list(measured), self.output, self.output_noise, self.input_noise)
        g = as_generator(seed)
        g_id, g_val = g.spawn(2)
        units = dict(self.units or {})
        base_meta = {"source": "CSVData", "seed": _seed_info(seed), "recipe": {"builder": self.get_params()}}

        def dataset(name: str, sl: slice, gen: np.random.Generator, noisy: bool) -> Dataset:
            part = {k: v[sl] for k, v in measured.items()}
            if noisy:
                part, stds = add_noise(part, fractions, gen)
            else:
                stds = {k: 0.0 for k in part}
            meta = dict(base_meta, set=name, how={"kind": "recorded", "samples": [sl.start, sl.stop]},
                        noise={"applied": noisy, "fractions": fractions, "std": stds,
                               "on_validation": bool(self.noise_on_validation)})
            return make_dataset(name, t[sl], part, inputs=inputs, output=self.output, aux=aux,
                                units=units, metadata=meta)

        ident = dataset("identification", slice(0, n_id), g_id, True)
        rec = dataset("recorded", slice(n_id, n), g_val, bool(self.noise_on_validation))
        return _finish(ident, {"recorded": rec}, self.scaling, dict(base_meta))


def _collect_columns(exprs: Sequence[str], available: Sequence[str], used: list[str], where: str) -> None:
    """Columns that the expressions need (in first-use order); missing ones -> ValueError."""
    for expr in exprs:
        e = str(expr).strip()
        if e in available:
            if e not in used:
                used.append(e)
            continue
        if e == "v" and "x" in available:
            _collect_columns(["x"], available, used, where)
            continue
        call = _is_call(e)
        if call is not None and call[0] in TRANSFORMS:
            _collect_columns([call[1]], available, used, where)
            continue
        raise ValueError(
            f"{where}: missing column {e!r} (needed for channel {expr!r}); columns: {list(available)}; "
            f"transforms: {', '.join(f + '(...)' for f in TRANSFORMS)}"
        )
