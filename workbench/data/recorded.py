"""Recorded data: ``read_csv``/``save_csv`` and the ``CSVData`` builder (docs/design.md, "Module map")."""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.files import open_input
from workbench.core.io import atomic_write
from workbench.core.params import constructor_params
from workbench.core.parts import Part, plain_part
from workbench.core.validation import as_generator
from workbench.data.bundle import DataBundle, _finish, _plain, _seed_info, _split_point, _str_list, check_parts
from workbench.data.channels import TRANSFORMS, _is_call, make_dataset
from workbench.data.noise import _noise_fractions, add_noise
from workbench.data.scaling import SCALING_KINDS, check_scaling_kind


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


#: the largest CSV file read (bytes): about 10^7 rows of a few columns (the rows are held as text first)
MAX_CSV_BYTES = 512 * 2**20


def read_csv(
    path: str | os.PathLike[str], *, columns: Mapping[str, str] | None = None, delimiter: str = ","
) -> _Columns:
    """Read a CSV with a header row of column names; returns a lazy column mapping.

    ``columns`` renames ``{file name: channel name}``. Rows with a wrong number of
    fields, duplicate names and (on access) non-numeric or non-finite values raise
    ``ValueError`` with the column and row. Blank lines are not allowed inside the data.
    """
    path_s = os.fspath(path)
    check_delimiter(delimiter)
    try:  # utf-8-sig: a byte-order mark (spreadsheet exports) must not become part of the first name
        with open_input(path_s, MAX_CSV_BYTES, "CSV file") as raw:  # a FIFO or /dev/zero: refused, not read
            fh = io.TextIOWrapper(raw, newline="", encoding="utf-8-sig")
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


def check_delimiter(delimiter: Any) -> str:
    """``delimiter`` if it is one character (what :mod:`csv` accepts); else ValueError."""
    if not isinstance(delimiter, str) or len(delimiter) != 1 or delimiter in ('"', "\n", "\r"):
        raise ValueError(f"delimiter must be a single character other than a quote or a newline, got {delimiter!r}")
    return delimiter


def save_csv(path: str | os.PathLike[str], columns: Mapping[str, Any], *, delimiter: str = ",") -> Path:
    """Write equal-length columns (header + rows, ``repr`` floats: exact round trip)."""
    names = [str(k) for k in columns]
    arrays = [np.asarray(columns[k], dtype=float) for k in columns]
    n = {a.shape for a in arrays}
    if len(n) != 1 or any(a.ndim != 1 for a in arrays):
        raise ValueError(f"columns must be one-dimensional of equal length, got shapes {[a.shape for a in arrays]}")
    check_delimiter(delimiter)
    buf = io.StringIO(newline="")
    w = csv.writer(buf, delimiter=delimiter)
    w.writerow(names)
    for row in zip(*(a.tolist() for a in arrays)):
        w.writerow([repr(v) for v in row])
    return atomic_write(path, buf.getvalue())  # never through a link (core.files.check_output_path)


@dataclass(frozen=True)
class CSVFile(Part):
    """How :class:`CSVData` reads every file (identification and validation alike).

    Parameters
    ----------
    time_column : str or None
        The column of sample times, s (uniform steps required; excluded from the channels). None: ``dt`` gives the
        step, the time starts at 0.
    dt : float or None
        Sampling step, s (> 0). With ``time_column`` both must agree; one of them is required.
    delimiter : str
        The field delimiter, one character (not a quote or a newline).
    columns : {str: str} or None
        Renames ``{file column: channel name}`` applied when reading.
    units : {str: str} or None
        ``{channel: unit}`` of the record's channels (or the columns their expressions read): reaches every Dataset
        (``Dataset.units``) and the summary.
    """

    time_column: str | None = None
    dt: float | None = None
    delimiter: str = ","
    columns: Mapping[str, str] | None = None
    units: Mapping[str, str] | None = None

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        check_delimiter(self.delimiter)
        if self.dt is not None:
            _positive_dt(self.dt)
        for key in ("columns", "units"):
            value = getattr(self, key)
            if value is not None and not isinstance(value, Mapping):
                raise ValueError(f"{key} must map names to names ({{name: name}}), got {value!r}")


@dataclass(frozen=True)
class CSVSets(Part):
    """How :class:`CSVData` makes the identification and validation sets of the records.

    Parameters
    ----------
    n_identification : int or None
        Samples of the identification file that identify (>= 1); the rest of it is the validation set
        ``"recorded"``. None: the whole file when validation files are given, else ``1 - validation_fraction``
        of it.
    validation_fraction : float
        Share of the identification file held out as ``"recorded"`` when ``n_identification`` is None and no
        validation file is given, in (0, 1).
    noise_on_validation : bool
        Add the measurement noise (``output_noise``, ``input_noise``) to the validation sets too.
    scaling : {"maxabs", "none"}
        Max-abs per channel fitted on the identification set and applied to every set, or none.
    """

    n_identification: int | None = None
    validation_fraction: float = 0.5
    noise_on_validation: bool = False
    scaling: str = "maxabs"

    def check(self) -> None:
        """ValueError naming the field for a bad value (``n_identification`` against the file when built)."""
        frac = self.validation_fraction
        if isinstance(frac, bool) or not isinstance(frac, (int, float)) or not 0.0 < float(frac) < 1.0:
            raise ValueError(f"validation_fraction must be in (0, 1), got {frac!r}")
        if not isinstance(self.noise_on_validation, bool):
            raise ValueError(f"noise_on_validation must be true or false, got {self.noise_on_validation!r}")
        try:
            check_scaling_kind(self.scaling)
        except ValueError:
            raise ValueError(f"scaling must be one of {list(SCALING_KINDS)}, got {self.scaling!r}") from None


#: the keys that moved into a part (issue 35): ``data.<old>`` -> ``data.<part>.<old>``
MOVED_KEYS: Mapping[str, str] = MappingProxyType(
    {
        **{f.name: f"file.{f.name}" for f in dataclasses.fields(CSVFile)},
        **{f.name: f"sets.{f.name}" for f in dataclasses.fields(CSVSets)},
    }
)


class CSVData:
    """Recorded data from CSV files; ``build(seed) -> DataBundle``.

    Records: the identification file (``identification``, or ``path``: the same thing,
    the older name) and any number of named validation files (``validation``:
    ``{name: PATH}``). The first ``sets.n_identification`` samples of the identification
    file identify; the rest of it (if any) is the validation set ``"recorded"``, listed
    before the files (part :class:`CSVSets`). Every set is scaled with the identification set's scales.

    ``inputs`` and ``output`` are required (channel expressions, ``derive_channel``);
    a file lacking columns raises one ``ValueError`` listing every missing column and
    the available ones. How the files are read (part :class:`CSVFile`): the sampling step
    comes from ``file.time_column`` (uniform steps required) or ``file.dt`` (both given: they
    must agree), and must agree across files; ``file.units`` (``{channel: unit}``) reaches every
    Dataset (``Dataset.units``) and the summary. ``loops`` (``[[x, y], ...]``) and ``multi_valued``
    declare the system's loop pairs and its multi-valued input for the hysteresis analysis (``DataBundle``).
    Noise as in ``MRDamperData`` (noise fractions apply to the columns used, ``seed`` drives it;
    validation sets are noisy only with ``sets.noise_on_validation``).
    """

    #: the settings that moved into a part (``time_column`` -> ``file.time_column``), named by a config error
    moved_keys: Mapping[str, str] = MOVED_KEYS

    def __init__(
        self,
        path: str | None = None,
        *,
        inputs: Sequence[str],
        output: str,
        identification: str | None = None,
        validation: Mapping[str, str] | None = None,
        aux: Sequence[str] = (),
        loops: Sequence[Sequence[str]] = (),
        multi_valued: str | None = None,
        output_noise: float = 0.0,
        input_noise: float | Mapping[str, float] = 0.0,
        file: CSVFile = CSVFile(),
        sets: CSVSets = CSVSets(),
    ) -> None:
        self.path = path
        self.inputs = inputs
        self.output = output
        self.identification = identification
        self.validation = validation
        self.aux = aux
        self.loops = loops
        self.multi_valued = multi_valued
        self.output_noise = output_noise
        self.input_noise = input_noise
        self.file = file
        self.sets = sets

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters as a JSON-friendly dict (each part as a ``{field: value}`` object)."""
        return {k: _plain(plain_part(v) if isinstance(v, Part) else v) for k, v in constructor_params(self).items()}

    def _files(self) -> tuple[str, dict[str, str]]:
        """The identification file and the named validation files (validated)."""
        if self.path is not None and self.identification is not None:
            raise ValueError(
                f"give data.path or data.identification, not both (path={self.path!r}, "
                f"identification={self.identification!r})"
            )
        ident = self.identification if self.identification is not None else self.path
        if ident is None:
            raise ValueError(
                "no data file: set data.path (one file, split at sets.n_identification) or "
                "data.identification (with data.validation: {name: PATH, ...})"
            )
        val = self.validation if self.validation is not None else {}
        if not isinstance(val, Mapping):
            raise ValueError(f"validation must map set names to CSV paths ({{name: PATH}}), got {val!r}")
        files = {str(k): str(v) for k, v in val.items()}
        for bad in ("identification", "recorded"):
            if bad in files:
                raise ValueError(f"validation: the set name {bad!r} is reserved; choose another name")
        _distinct_files(str(ident), files)
        return str(ident), files

    def _read(self, path: str, needed: Mapping[str, Sequence[str]]) -> tuple[dict[str, np.ndarray], np.ndarray, float]:
        """The columns that ``needed`` (setting -> channel expressions: ``{"inputs": [...], ...}``) uses, the
        time vector and the step of one file. A missing column -> ValueError starting with the settings that
        name it (``inputs: PATH: missing column 'nope'; available columns: [...]``)."""
        cols = read_csv(
            path, columns=dict(self.file.columns) if self.file.columns else None, delimiter=self.file.delimiter
        )
        n = cols.n_rows
        if n < 2:
            raise ValueError(f"{path}: the record has {n} data rows, need at least 2")
        names = list(cols)
        available = [k for k in names if k != self.file.time_column]
        used: list[str] = []
        missing: list[str] = []
        keys: list[str] = []
        if self.file.time_column is not None and self.file.time_column not in names:
            missing.append(f"{self.file.time_column!r} (time column)")
            keys.append("time_column")
        for key, exprs in needed.items():
            before = len(missing)
            _collect_columns(exprs, available, used, missing)
            keys += [key] if len(missing) > before else []
        if missing:
            raise ValueError(
                f"{', '.join(keys)}: {path}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}; "
                f"available columns: {names}; "
                f"transforms: {', '.join(f + '(...)' for f in TRANSFORMS)}"
            )
        measured = {k: np.asarray(cols[k]) for k in used}
        if self.file.time_column is not None:
            t = np.array(cols[self.file.time_column], dtype=float)
            steps = np.diff(t)
            h = (t[-1] - t[0]) / (n - 1)
            if not h > 0:
                raise ValueError(f"{path}: time column {self.file.time_column!r} is not increasing")
            bad = np.flatnonzero(np.abs(steps - h) > 1e-6 * h)
            if bad.size:
                r = int(bad[0])
                raise ValueError(
                    f"{path}: non-uniform time steps in column {self.file.time_column!r}: step {steps[r]!r} "
                    f"between data rows {r} and {r + 1}, mean step {h!r}"
                )
            if self.file.dt is not None:
                dt = _positive_dt(self.file.dt)
                if abs(dt - h) > 1e-6 * h:
                    raise ValueError(f"{path}: dt={self.file.dt!r} disagrees with the time column step {h!r}")
        else:
            if self.file.dt is None:
                raise ValueError("give file.time_column or file.dt: the sampling step is unknown")
            h = _positive_dt(self.file.dt)
            t = h * np.arange(n, dtype=float)
        return measured, t, float(h)

    def build(self, seed: int | np.random.Generator = 0) -> DataBundle:
        """Read, validate, split, add noise, derive channels and scale."""
        check_parts(self, {"file": CSVFile, "sets": CSVSets})
        ident_path, files = self._files()
        inputs = _str_list(self.inputs, "inputs")
        aux = _str_list(self.aux, "aux")
        output = str(self.output)
        check_scaling_kind(self.sets.scaling)
        check_delimiter(self.file.delimiter)
        units = _units(self.file.units)
        needed = {"output": [output], "inputs": inputs, "aux": aux}
        measured, t, h = self._read(ident_path, needed)  # a missing column first: it explains a unit's channel
        channels = [output, *inputs, *aux]
        _check_unit_channels(units, [*channels, *([str(self.file.time_column)] if self.file.time_column else [])])
        n = t.shape[0]
        records = self._validation_records(files, needed, h)
        n_id = self._split(n, bool(files), ident_path)
        fractions = _noise_fractions(list(measured), output, self.output_noise, self.input_noise)
        g = as_generator(seed)
        g_id, g_rec = g.spawn(2)
        g_files = dict(zip(records, g.spawn(len(records)))) if records else {}
        base_meta = {"source": "CSVData", "seed": _seed_info(seed), "recipe": {"builder": self.get_params()}}

        def dataset(
            name: str,
            cols: dict[str, np.ndarray],
            tt: np.ndarray,
            sl: slice,
            gen: np.random.Generator,
            noisy: bool,
            fpath: str,
        ) -> Dataset:
            part = {k: v[sl] for k, v in cols.items()}
            if noisy:
                part, stds = add_noise(part, fractions, gen)
            else:
                stds = {k: 0.0 for k in part}
            meta = dict(
                base_meta,
                set=name,
                how={"kind": "recorded", "file": fpath, "samples": [sl.start, sl.stop]},
                noise={
                    "applied": noisy,
                    "fractions": fractions,
                    "std": stds,
                    "on_validation": bool(self.sets.noise_on_validation),
                },
            )
            return make_dataset(name, tt[sl], part, inputs=inputs, output=output, aux=aux, units=units, metadata=meta)

        nov = bool(self.sets.noise_on_validation)
        ident = dataset("identification", measured, t, slice(0, n_id), g_id, True, ident_path)
        sets: dict[str, Dataset] = {}
        if n_id < n:
            sets["recorded"] = dataset("recorded", measured, t, slice(n_id, n), g_rec, nov, ident_path)
        for name, (m, tv, fpath) in records.items():
            sets[name] = dataset(name, m, tv, slice(0, tv.shape[0]), g_files[name], nov, fpath)
        loops = self.loops if self.loops is not None else ()
        return _finish(ident, sets, self.sets.scaling, dict(base_meta), loops, self.multi_valued)

    def _validation_records(
        self, files: Mapping[str, str], needed: Mapping[str, Sequence[str]], h: float
    ) -> dict[str, tuple[dict[str, np.ndarray], np.ndarray, str]]:
        """Each validation file's columns, time [s] and path; a sampling step other than the identification
        file's ``h`` [s] is refused."""
        records: dict[str, tuple[dict[str, np.ndarray], np.ndarray, str]] = {}
        for name, fpath in files.items():
            m, tv, hv = self._read(fpath, needed)
            if abs(hv - h) > 1e-6 * h:
                raise ValueError(
                    f"validation {name!r} ({fpath}): sampling step {hv!r} differs from the identification file's {h!r}"
                )
            records[name] = (m, tv, fpath)
        return records

    def _split(self, n: int, has_files: bool, ident_path: str) -> int:
        """Identification samples of the identification file's ``n``: ``n_identification``, all of it when
        validation files are given, else the rest after ``validation_fraction``."""
        if self.sets.n_identification is not None:
            return _split_point(n, self.sets.n_identification, not has_files, ident_path)
        if has_files:
            return n
        frac = float(self.sets.validation_fraction)  # in (0, 1): CSVSets checks it
        return _split_point(n, n - int(round(frac * n)), True, ident_path)


def _check_unit_channels(units: Mapping[str, str], channels: Sequence[str]) -> None:
    """``units`` may name only the record's channels (the output, inputs, aux) or the columns their
    expressions read (``v`` of ``sign(v)``): a unit for an unknown channel would be dropped silently, as
    :meth:`Dataset.from_arrays` refuses it. ValueError naming the channel."""
    known = set(channels) | {w for c in channels for w in re.findall(r"[A-Za-z_][A-Za-z0-9_]*", c)}
    unknown = sorted(set(units) - known)
    if unknown:
        raise ValueError(f"file.units: unknown channel(s) {unknown}; the record's channels: {list(channels)}")


def _distinct_files(ident: str, files: Mapping[str, str]) -> None:
    """No validation file may be the identification file or another set's file (the same file by its
    resolved path): a model validated on its own identification record would look better than it is.
    ValueError naming the set and the file."""
    seen = {os.path.realpath(ident): "the identification file (data.identification / data.path)"}
    for name, path in files.items():
        real = os.path.realpath(path)
        if real in seen:
            raise ValueError(f"validation.{name}: {path!r} is {seen[real]} too: give each set its own record")
        seen[real] = f"the file of validation set {name!r}"


def _positive_dt(dt: Any) -> float:
    v = float(dt)
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")
    return v


def _units(units: Any) -> dict[str, str]:
    if units is None:
        return {}
    if not isinstance(units, Mapping):
        raise ValueError(f"file.units must map channel names to units ({{channel: unit}}), got {units!r}")
    return {str(k): str(v) for k, v in units.items()}


def _collect_columns(exprs: Sequence[str], available: Sequence[str], used: list[str], missing: list[str]) -> None:
    """Columns that the expressions need (in first-use order) -> ``used``; absent ones -> ``missing``."""
    for expr in exprs:
        e = str(expr).strip()
        if e in available:
            if e not in used:
                used.append(e)
            continue
        if e == "v" and "x" in available:
            _collect_columns(["x"], available, used, missing)
            continue
        call = _is_call(e)
        if call is not None and call[0] in TRANSFORMS:
            _collect_columns([call[1]], available, used, missing)
            continue
        label = repr(e) if e == str(expr) else f"{e!r} (for {expr!r})"
        if label not in missing:
            missing.append(label)
