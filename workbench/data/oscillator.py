"""``BoucWenData``: benchmark-like records of the Noël & Schoukens (2016) Bouc–Wen oscillator
(``workbench.systems.bouc_wen``; docs/design.md, "Module map")."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.params import constructor_params
from workbench.core.progress import Progress
from workbench.core.validation import as_generator
from workbench.data.bundle import DataBundle, _finish, _plain, _seed_info, _str_list
from workbench.data.channels import make_dataset
from workbench.data.scaling import check_scaling_kind
from workbench.systems.bouc_wen import (
    GUARD,
    TRAINING_NOISE_STD,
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


class BoucWenData:
    """Benchmark-like data of the Bouc–Wen oscillator; ``build(seed) -> DataBundle``.

    Channels: input ``u`` [N], output ``y`` [m], aux ``z`` [N] (hysteretic force; and
    ``velocity`` [m/s] when listed in ``aux``), sampled at ``fs`` (750 Hz), simulated by
    :func:`workbench.systems.bouc_wen.multisine_record` / ``sweep_record`` (Newmark at
    ``upsample`` × ``fs``, FIR decimation). Records:

    - training: a random-phase multisine (``band`` Hz, RMS ``rms`` N, ``samples_per_period``
      samples per period), ``transient_periods`` dropped, then ``n_periods`` periods; the
      last ``validation_periods`` of them form the validation set ``"validation"`` (for
      model choices), the others the identification set. Output noise of std
      ``noise_std`` [m] on the training periods only.
    - ``"multisine_test"``: ``test_periods`` periods of a multisine with new phases
      (same transient handling), noise-free;
    - ``"sine_sweep"``: a linear sweep ``sweep_f0``–``sweep_f1`` Hz at ``sweep_rate`` Hz/s,
      amplitude ``sweep_amplitude`` N, from rest, noise-free.

    ``validation`` lists which of the three sets to build, in order. The system's
    declarations: loops u–y and y–z (when ``z`` is recorded), no multi-valued input.
    ``scaling``: ``"maxabs"`` (fitted on the identification set) or ``"none"``.

    ``cacheable``: the bundle is a deterministic function of the parameters and the seed, so runs may
    take it from the data cache (:mod:`workbench.data.cache`).
    """

    cacheable = True

    def __init__(
        self,
        params: str | Mapping[str, float] = "noel_schoukens_2016",
        fs: float = 750.0,
        upsample: int = 20,
        samples_per_period: int = 8192,
        n_periods: int = 5,
        validation_periods: int = 1,
        transient_periods: int = 1,
        test_periods: int = 1,
        band: Sequence[float] = (5.0, 150.0),
        rms: float = 50.0,
        sweep_f0: float = 5.0,
        sweep_f1: float = 150.0,
        sweep_rate: float = 5.0,
        sweep_amplitude: float = 50.0,
        noise_std: float = TRAINING_NOISE_STD,
        aux: Sequence[str] = ("z",),
        scaling: str = "maxabs",
        validation: Sequence[str] = ("validation", *TEST_SETS),
    ) -> None:
        self.params = params
        self.fs = fs
        self.upsample = upsample
        self.samples_per_period = samples_per_period
        self.n_periods = n_periods
        self.validation_periods = validation_periods
        self.transient_periods = transient_periods
        self.test_periods = test_periods
        self.band = band
        self.rms = rms
        self.sweep_f0 = sweep_f0
        self.sweep_f1 = sweep_f1
        self.sweep_rate = sweep_rate
        self.sweep_amplitude = sweep_amplitude
        self.noise_std = noise_std
        self.aux = aux
        self.scaling = scaling
        self.validation = validation

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters as a JSON-friendly dict."""
        return {k: _plain(v) for k, v in constructor_params(self).items()}

    def _checked(self) -> _Settings:
        """The settings, checked (ValueError naming the offending one)."""
        try:
            p = resolve_params(dict(self.params) if isinstance(self.params, Mapping) else self.params)
        except ValueError as exc:
            raise ValueError(
                f"params: {exc} (the oscillator's parameters: system=noel_schoukens_2016, "
                f"which experiment=bouc_wen selects)"
            ) from None
        n_periods = _count(self.n_periods, "n_periods", 1)
        n_val = _count(self.validation_periods, "validation_periods", 0)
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
        if n_val >= n_periods:
            raise ValueError(f"validation_periods={n_val} leaves no identification period of n_periods={n_periods}")
        return _Settings(
            params=p,
            fs=_number(self.fs, "fs"),
            upsample=_count(self.upsample, "upsample", 1),
            n=_count(self.samples_per_period, "samples_per_period", 2),
            n_periods=n_periods,
            n_val=n_val,
            n_tr=_count(self.transient_periods, "transient_periods", 0),
            n_test=_count(self.test_periods, "test_periods", 1),
            noise_std=_number(self.noise_std, "noise_std", strict=False),
            rms=_number(self.rms, "rms"),
            band=tuple(float(b) for b in self.band) if isinstance(self.band, Sequence) else (),
            aux=aux,
            validation=validation,
        )

    def build(self, seed: int | np.random.Generator = 0) -> DataBundle:
        """Simulate every record and return the scaled ``DataBundle`` (same seed -> same arrays).

        Progress of the simulation (steps at the fine rate, ETA) is logged on ``workbench.data`` when it
        takes more than ~2 s."""
        st = self._checked()
        g_train, g_test, g_noise = as_generator(seed).spawn(3)
        train_ms = multisine(g_train, n=st.n, fs=st.fs, band=st.band, rms=st.rms)
        test_ms = multisine(g_test, n=st.n, fs=st.fs, band=st.band, rms=st.rms)
        sweep = sine_sweep(
            f0=self.sweep_f0, f1=self.sweep_f1, rate=self.sweep_rate, amplitude=self.sweep_amplitude, fs=st.fs
        )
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
        train = multisine_record(
            train_ms, st.n_periods, transient_periods=st.n_tr, noise_std=st.noise_std, rng=g_noise, **kw
        )
        how_ms = {
            "kind": "multisine",
            "band_hz": list(st.band),
            "rms": float(self.rms),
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


def _dataset(
    base_meta: Mapping[str, Any], st: _Settings, name: str, rec: Any, sl: slice, t0: int, how: dict[str, Any]
) -> Dataset:
    """Samples ``sl`` of the record ``rec`` as the dataset ``name`` (time from sample ``t0``)."""
    measured = {"u": rec.u[sl], "y": rec.y[sl], "z": rec.z[sl], "velocity": rec.velocity[sl]}
    meta = dict(
        base_meta,
        set=name,
        how=dict(how, samples=[sl.start, sl.stop], description=rec.description),
        noise={"applied": rec.noise_std > 0, "std": {"y": rec.noise_std}},
    )
    t = (t0 + np.arange(sl.stop - sl.start)) / st.fs
    return make_dataset(name, t, measured, inputs=["u"], output="y", aux=st.aux, units=OSCILLATOR_UNITS, metadata=meta)
