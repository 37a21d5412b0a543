"""``BoucWenData``: benchmark-like records of the Noël & Schoukens (2016) Bouc–Wen oscillator
(``workbench.systems.bouc_wen``; docs/design.md, "Module map")."""

from __future__ import annotations

import hashlib
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.params import constructor_params
from workbench.core.parts import Part, plain_part
from workbench.core.progress import Progress
from workbench.core.validation import as_generator
from workbench.data.bundle import DataBundle, _finish, _plain, _seed_info, _str_list, check_parts, check_total_samples
from workbench.data.channels import make_dataset
from workbench.data.recorded import read_csv
from workbench.data.scaling import check_scaling_kind
from workbench.systems.bouc_wen import (
    GUARD,
    TRAINING_NOISE_STD,
    BenchmarkRecord,
    BoucWenParams,
    multisine_record,
    resolve_params,
    sweep_record,
)
from workbench.systems.excitations import multisine, sine_sweep

#: Units of the oscillator's channels: force u, displacement y, velocity, hysteretic force z.
OSCILLATOR_UNITS: Mapping[str, str] = MappingProxyType({"u": "N", "y": "m", "velocity": "m/s", "z": "N", "t": "s"})
#: The test sets (never used for a model choice).
TEST_SETS = ("multisine_test", "sine_sweep")
AUX_CHANNELS = ("z", "velocity")
#: the benchmark's measured training record shipped with the workbench (workbench/data/records/README.md):
#: ``training_record="benchmark"``; its md5 is checked on every use
BENCHMARK_TRAINING_RECORD = Path(__file__).parent / "records" / "bouc_wen_benchmark_train.csv"
BENCHMARK_TRAINING_MD5 = "29af46c1da85efb445f3e20dbb6a7f98"

log = logging.getLogger("workbench.data")


def _count(value: Any, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _number(value: Any, name: str, low: float = 0.0, strict: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (v <= low if strict else v < low):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {low:g} and finite, got {value!r}")
    return v


@dataclass(frozen=True)
class Multisine(Part):
    """The random-phase multisines of the training record and of the ``multisine_test`` set.

    Parameters
    ----------
    samples_per_period : int
        Samples per period (>= 2), at ``fs``.
    n_periods : int
        Training periods after the transient (>= 1); the last ``validation_periods`` of them form the validation set
        ``"validation"``, the others the identification set.
    validation_periods : int
        Training periods held out as the set ``"validation"`` (>= 0; >= 1 when that set is listed).
    transient_periods : int
        Periods dropped before the training and test periods (>= 0).
    test_periods : int
        Periods of ``"multisine_test"`` (>= 1), new phases.
    band : (float, float)
        Excited band, Hz.
    rms : float
        RMS of the force u, N (> 0).
    """

    samples_per_period: int = 8192
    n_periods: int = 5
    validation_periods: int = 1
    transient_periods: int = 1
    test_periods: int = 1
    band: Sequence[float] = (5.0, 150.0)
    rms: float = 50.0

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        _count(self.samples_per_period, "samples_per_period", 2)
        _count(self.n_periods, "n_periods", 1)
        _count(self.validation_periods, "validation_periods", 0)
        _count(self.transient_periods, "transient_periods", 0)
        _count(self.test_periods, "test_periods", 1)
        _number(self.rms, "rms")


@dataclass(frozen=True)
class Sweep(Part):
    """The ``sine_sweep`` test set: a linear sweep from rest (:func:`workbench.systems.excitations.sine_sweep`
    checks the values when the data are built).

    Parameters
    ----------
    f0, f1 : float
        First and last frequency, Hz.
    rate : float
        Sweep rate, Hz/s.
    amplitude : float
        Amplitude of the force u, N.
    """

    f0: float = 5.0
    f1: float = 150.0
    rate: float = 5.0
    amplitude: float = 50.0


#: the settings that moved into a part (issue 35): ``data.<old>`` -> ``data.<part>.<field>``
MOVED_KEYS: Mapping[str, str] = MappingProxyType(
    {
        **{f: f"multisine.{f}" for f in Multisine.__dataclass_fields__},
        **{f"sweep_{f}": f"sweep.{f}" for f in Sweep.__dataclass_fields__},
    }
)


class BoucWenData:
    """Benchmark-like data of the Bouc–Wen oscillator; ``build(seed) -> DataBundle``.

    Channels: input ``u`` [N], output ``y`` [m], aux ``z`` [N] (hysteretic force; and
    ``velocity`` [m/s] when listed in ``aux``), sampled at ``fs`` (750 Hz), simulated by
    :func:`workbench.systems.bouc_wen.multisine_record` / ``sweep_record`` (Newmark at
    ``upsample`` × ``fs``, FIR decimation). Records:

    - training: a random-phase multisine (part ``multisine``: ``band`` Hz, RMS ``rms`` N,
      ``samples_per_period`` samples per period), ``transient_periods`` dropped, then ``n_periods``
      periods; the last ``validation_periods`` of them form the validation set ``"validation"`` (for
      model choices), the others the identification set. Output noise of std
      ``noise_std`` [m] on the training periods only.
    - ``"multisine_test"``: ``multisine.test_periods`` periods of a multisine with new phases
      (same transient handling), noise-free;
    - ``"sine_sweep"``: a linear sweep (part ``sweep``) ``f0``–``f1`` Hz at ``rate`` Hz/s,
      amplitude ``amplitude`` N, from rest, noise-free.

    ``validation`` lists which of the three sets to build, in order. The system's
    declarations: loops u–y and y–z (when ``z`` is recorded), no multi-valued input.
    ``scaling``: ``"maxabs"`` (fitted on the identification set) or ``"none"``.

    ``training_record``: None (simulate the training multisine), ``"benchmark"`` (the benchmark's measured
    training record, :data:`BENCHMARK_TRAINING_RECORD`) or the path of a CSV file with columns ``u`` [N] and
    ``y`` [m] sampled at ``fs``: its first ``transient_periods`` periods are dropped, the next ``n_periods``
    are the training periods (the last ``validation_periods`` validate), with the file's own measurement noise
    (``noise_std`` is not added); the test sets are still simulated from ``seed``. It has no ``z``: ``aux``
    must be empty.

    ``cacheable``: without a training record the bundle is a deterministic function of the parameters and the
    seed, so runs may take it from the data cache (:mod:`workbench.data.cache`); a file's contents are not part
    of the recipe, so a bundle with one is always built afresh.
    """

    #: the settings that moved into a part (``n_periods`` -> ``multisine.n_periods``), named by a config error
    moved_keys: Mapping[str, str] = MOVED_KEYS

    def __init__(
        self,
        params: str | Mapping[str, float] = "noel_schoukens_2016",
        fs: float = 750.0,
        upsample: int = 20,
        multisine: Multisine = Multisine(),
        sweep: Sweep = Sweep(),
        noise_std: float = TRAINING_NOISE_STD,
        aux: Sequence[str] = ("z",),
        scaling: str = "maxabs",
        validation: Sequence[str] = ("validation", *TEST_SETS),
        training_record: str | None = None,
    ) -> None:
        self.params = params
        self.fs = fs
        self.upsample = upsample
        self.multisine = multisine
        self.sweep = sweep
        self.noise_std = noise_std
        self.aux = aux
        self.scaling = scaling
        self.validation = validation
        self.training_record = training_record

    @property
    def cacheable(self) -> bool:
        """Whether the bundle may come from the data cache (no training record file)."""
        return self.training_record is None

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters as a JSON-friendly dict (each part as a ``{field: value}`` object)."""
        return {k: _plain(plain_part(v) if isinstance(v, Part) else v) for k, v in constructor_params(self).items()}

    def _checked(self) -> _Settings:
        """The settings, checked (ValueError naming the offending one)."""
        try:
            p = resolve_params(dict(self.params) if isinstance(self.params, Mapping) else self.params)
        except ValueError as exc:
            raise ValueError(
                f"params: {exc} (the oscillator's parameters: system=noel_schoukens_2016, "
                f"which experiment=bouc_wen selects)"
            ) from None
        ms = self.multisine
        check_parts(self, {"multisine": Multisine, "sweep": Sweep})
        n_periods = _count(ms.n_periods, "n_periods", 1)
        n_val = _count(ms.validation_periods, "validation_periods", 0)
        check_scaling_kind(self.scaling)
        aux = _str_list(self.aux, "aux")
        bad = [a for a in aux if a not in AUX_CHANNELS]
        if bad:
            raise ValueError(f"aux: unknown channel(s) {bad}; allowed: {list(AUX_CHANNELS)}")
        validation = _str_list(self.validation, "validation")
        allowed = ("validation", *TEST_SETS)
        unknown = [v for v in validation if v not in allowed]
        if unknown or len(set(validation)) != len(validation):
            raise ValueError(f"validation: {validation} must be distinct names out of {list(allowed)}")
        if "validation" in validation and n_val < 1:
            raise ValueError("validation set 'validation' needs validation_periods >= 1")
        n_val = n_val if "validation" in validation else 0
        n = _count(ms.samples_per_period, "samples_per_period", 2)
        n_tr = _count(ms.transient_periods, "transient_periods", 0)
        n_test = _count(ms.test_periods, "test_periods", 1)
        check_total_samples(
            n * (2 * n_tr + n_periods + n_test),
            f"samples_per_period={n} with n_periods={n_periods}, transient_periods={n_tr}, test_periods={n_test}",
        )
        if n_val >= n_periods:
            raise ValueError(f"validation_periods={n_val} leaves no identification period of n_periods={n_periods}")
        record = self._training_path()
        if record is not None and aux:
            raise ValueError(f"aux: {aux} with training_record={self.training_record!r}: the record holds u and y only")
        return _Settings(
            params=p,
            fs=_number(self.fs, "fs"),
            upsample=_count(self.upsample, "upsample", 1),
            n=n,
            n_periods=n_periods,
            n_val=n_val,
            n_tr=n_tr,
            n_test=n_test,
            noise_std=_number(self.noise_std, "noise_std", strict=False),
            rms=_number(ms.rms, "rms"),
            band=tuple(float(b) for b in ms.band) if isinstance(ms.band, Sequence) else (),
            aux=aux,
            validation=validation,
            training_record=record,
        )

    def _training_path(self) -> Path | None:
        """The training record's file (None: simulated); ValueError naming ``training_record``."""
        if self.training_record is None:
            return None
        if not isinstance(self.training_record, (str, os.PathLike)) or not str(self.training_record).strip():
            raise ValueError(f"training_record must be null, 'benchmark' or a CSV path, got {self.training_record!r}")
        if str(self.training_record) == "benchmark":
            return BENCHMARK_TRAINING_RECORD
        return Path(self.training_record)

    def build(self, seed: int | np.random.Generator = 0) -> DataBundle:
        """Simulate every record and return the scaled ``DataBundle`` (same seed -> same arrays).

        Progress of the simulation (steps at the fine rate, ETA) is logged on ``workbench.data`` when it
        takes more than ~2 s."""
        st = self._checked()
        g_train, g_test, g_noise = as_generator(seed).spawn(3)
        train_ms = multisine(g_train, n=st.n, fs=st.fs, band=st.band, rms=st.rms)
        test_ms = multisine(g_test, n=st.n, fs=st.fs, band=st.band, rms=st.rms)
        sw = self.sweep
        sweep = sine_sweep(f0=sw.f0, f1=sw.f1, rate=sw.rate, amplitude=sw.amplitude, fs=st.fs)
        recipe = {
            "system": "bouc_wen",
            "params_name": self.params if isinstance(self.params, str) else None,
            "params": st.params.to_dict(),
            "builder": self.get_params(),
        }
        base_meta = {"source": "BoucWenData", "seed": _seed_info(seed), "recipe": recipe}
        steps = (st.n_tr + st.n_periods) * st.n + GUARD
        steps += ((st.n_tr + st.n_test) * st.n + GUARD) if "multisine_test" in st.validation else 0
        steps += (sweep.n + GUARD) if "sine_sweep" in st.validation else 0
        progress = Progress("data: Bouc–Wen simulation", steps * st.upsample, log, unit="steps")
        kw = {"params": st.params, "upsample": st.upsample, "progress": progress.advance}
        if st.training_record is None:
            train = multisine_record(
                train_ms, st.n_periods, transient_periods=st.n_tr, noise_std=st.noise_std, rng=g_noise, **kw
            )
        else:
            train, recipe["training_record_sha256"] = recorded_training(
                st.training_record, st, self.training_record == "benchmark"
            )
        how_ms = {
            "kind": "multisine",
            "band_hz": list(st.band),
            "rms": float(st.rms),
            "samples_per_period": st.n,
            "transient_periods": st.n_tr,
        }
        n_id = (st.n_periods - st.n_val) * st.n
        ident = _dataset(
            base_meta, st, "identification", train, slice(0, n_id), 0, dict(how_ms, periods=st.n_periods - st.n_val)
        )
        sets: dict[str, Dataset] = {}
        for name in st.validation:
            if name == "validation":
                sl = slice(n_id, st.n_periods * st.n)
                sets[name] = _dataset(base_meta, st, name, train, sl, n_id, dict(how_ms, periods=st.n_val))
            elif name == "multisine_test":
                rec = multisine_record(test_ms, st.n_test, transient_periods=st.n_tr, **kw)
                sl = slice(0, st.n_test * st.n)
                sets[name] = _dataset(base_meta, st, name, rec, sl, 0, dict(how_ms, periods=st.n_test))
            else:
                rec = sweep_record(sweep, **kw)
                how = {"kind": "sine_sweep", "f0": sweep.f0, "f1": sweep.f1, "rate": sweep.rate}
                how["amplitude"] = sweep.amplitude
                sets[name] = _dataset(base_meta, st, name, rec, slice(0, sweep.n), 0, how)
        progress.finish()
        loops = [("u", "y")] + ([("y", "z")] if "z" in st.aux else [])
        return _finish(ident, sets, self.scaling, dict(base_meta), loops, None)


@dataclass(frozen=True)
class _Settings:
    """:class:`BoucWenData`'s settings, checked: ``n`` samples per period, ``n_val`` validation,
    ``n_tr`` transient and ``n_test`` test periods."""

    params: BoucWenParams
    fs: float
    upsample: int
    n: int
    n_periods: int
    n_val: int
    n_tr: int
    n_test: int
    noise_std: float
    rms: float
    band: tuple[float, ...]
    aux: list[str]
    validation: list[str]
    training_record: Path | None = None


def recorded_training(path: Path, st: _Settings, shipped: bool) -> tuple[BenchmarkRecord, str]:
    """The training periods of a measured record (CSV columns ``u`` [N], ``y`` [m]): the first ``st.n_tr``
    periods of ``st.n`` samples dropped, the next ``st.n_periods`` kept, arrays (st.n_periods * st.n,); and the
    file's sha256 (hex, recorded in the bundle's recipe).

    ``shipped``: the benchmark's record shipped with the workbench, whose md5 is checked. ValueError naming the
    file for a missing column, too few rows, a changed shipped file."""
    try:
        cols = read_csv(path)  # first: the regular-file and size checks before any byte is read
    except (OSError, ValueError) as exc:
        raise ValueError(f"training_record: {exc}") from None
    raw = path.read_bytes()
    if shipped and hashlib.md5(raw).hexdigest() != BENCHMARK_TRAINING_MD5:
        raise ValueError(f"training_record: {path} is not the benchmark's record (md5 differs)")
    missing = [c for c in ("u", "y") if c not in cols]
    if missing:
        raise ValueError(f"training_record: {path} lacks column(s) {missing}; has {list(cols)}")
    need = (st.n_tr + st.n_periods) * st.n
    if cols.n_rows < need:
        raise ValueError(
            f"training_record: {path} has {cols.n_rows} rows; transient_periods={st.n_tr} + n_periods={st.n_periods} "
            f"periods of samples_per_period={st.n} need {need}"
        )
    keep = slice(st.n_tr * st.n, need)
    u, y = np.asarray(cols["u"], float)[keep], np.asarray(cols["y"], float)[keep]
    nan = np.full_like(y, np.nan)  # not measured: the record holds u and y only (aux must be empty)
    desc = f"measured record {path.name}, periods {st.n_tr + 1}-{st.n_tr + st.n_periods} (its own noise)"
    return BenchmarkRecord(u, y, y, nan, nan, 1.0 / st.fs, 0.0, desc), hashlib.sha256(raw).hexdigest()


def _dataset(
    base_meta: Mapping[str, Any], st: _Settings, name: str, rec: Any, sl: slice, t0: int, how: dict[str, Any]
) -> Dataset:
    """Samples ``sl`` of the record ``rec`` as the dataset ``name`` (time from sample ``t0``)."""
    measured = {"u": rec.u[sl], "y": rec.y[sl], **{a: getattr(rec, a)[sl] for a in st.aux}}
    meta = dict(
        base_meta,
        set=name,
        how=dict(how, samples=[sl.start, sl.stop], description=rec.description),
        noise={"applied": rec.noise_std > 0, "std": {"y": rec.noise_std}},
    )
    t = (t0 + np.arange(sl.stop - sl.start)) / st.fs
    return make_dataset(name, t, measured, inputs=["u"], output="y", aux=st.aux, units=OSCILLATOR_UNITS, metadata=meta)
