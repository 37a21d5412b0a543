"""``MRDamperData``: the data recipe of Martins & Aguirre (2016), section 4, on the Spencer et al. (1997) damper."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.params import constructor_params
from workbench.core.validation import as_generator
from workbench.data.bundle import DataBundle, _finish, _plain, _seed_info, _split_point, _str_list, check_total_samples
from workbench.data.channels import check_channel_lists, make_dataset
from workbench.data.noise import _noise_fractions, add_noise
from workbench.data.scaling import check_scaling_kind
from workbench.systems.mr_damper import resolve_params
from workbench.systems.mr_damper import simulate as simulate_damper
from workbench.systems.signals import (
    filtered_noise,
    loading_unloading,
    loading_unloading_rate,
    lowpass_fir,
    sine,
    sine_rate,
)

VALIDATION_SETS = ("random", "sine_3hz", "sine_1hz", "loading_unloading")
DAMPER_UNITS: Mapping[str, str] = MappingProxyType({"x": "cm", "v": "cm/s", "E": "V", "F": "N", "t": "s"})


class MRDamperData:
    """The data recipe of Martins & Aguirre (2016), section 4, on the Spencer et al.
    (1997) MR damper (``workbench.systems.mr_damper``); ``build(seed) -> DataBundle``.

    Measured channels of every record: ``x`` [cm], ``v`` [cm/s], ``E`` [V], ``F`` [N].
    Random record: ``transient`` seconds (discarded) + ``n_samples`` of filtered
    Gaussian x (std ``x_std``) and E (mean ``e_mean``, std ``e_std``, clipped to
    ``e_clip``), both with cut-off ``cutoff_hz``; v = central difference of x. The
    first ``n_identification`` samples identify, the rest is validation set
    ``"random"``. Validation sets ``"sine_3hz"`` (x = sin(2 pi 3 t) cm,
    E = 0.5 sin(2 pi 0.5 t) + 1.6 V), ``"sine_1hz"`` (x = sin(2 pi t) cm,
    E = sin(2 pi t) + 1.5 V) and ``"loading_unloading"`` (x = quasi-static
    loading-unloading of ``loading_unloading_amplitude`` cm and period
    ``loading_unloading_period`` s, E constant) use analytic velocities and are
    simulated from ``transient`` seconds before t = 0 (the warm-up is discarded).
    Noise (``output_noise``, ``input_noise``: a fraction of each signal's std, on the
    measured channels, see ``add_noise``) goes on the identification set, and on the
    validation sets when ``noise_on_validation``. ``scaling``: ``"maxabs"`` or ``"none"``.
    Every dataset carries ``x`` in ``aux`` (plus ``aux`` extras).

    ``__init__`` only stores plain parameters (mirrored by the Hydra config
    ``_target_: workbench.data.MRDamperData``); ``build`` validates them.
    """

    def __init__(
        self,
        params: str | Mapping[str, float] = "leva_piroddi_2002",
        dt: float = 0.002,
        n_samples: int = 4000,
        n_identification: int = 1500,
        transient: float = 1.0,
        cutoff_hz: float = 6.0,
        numtaps: int | None = None,
        x_std: float = 0.35,
        e_mean: float = 1.1,
        e_std: float = 0.4,
        e_clip: Sequence[float] = (0.0, 2.25),
        inputs: Sequence[str] = ("E", "v", "sign(v)"),
        aux: Sequence[str] = ("x",),
        output_noise: float = 0.05,
        input_noise: float | Mapping[str, float] = 0.0,
        noise_on_validation: bool = False,
        scaling: str = "maxabs",
        validation: Sequence[str] = VALIDATION_SETS,
        sine_3hz_duration: float = 2.0,
        sine_1hz_duration: float = 3.0,
        loading_unloading_period: float = 10.0,
        loading_unloading_cycles: float = 2.0,
        loading_unloading_amplitude: float = 1.0,
        loading_unloading_voltage: float = 1.1,
        loading_unloading_shape: str = "cosine",
        substeps: int | None = None,
    ) -> None:
        self.params = params
        self.dt = dt
        self.n_samples = n_samples
        self.n_identification = n_identification
        self.transient = transient
        self.cutoff_hz = cutoff_hz
        self.numtaps = numtaps
        self.x_std = x_std
        self.e_mean = e_mean
        self.e_std = e_std
        self.e_clip = e_clip
        self.inputs = inputs
        self.aux = aux
        self.output_noise = output_noise
        self.input_noise = input_noise
        self.noise_on_validation = noise_on_validation
        self.scaling = scaling
        self.validation = validation
        self.sine_3hz_duration = sine_3hz_duration
        self.sine_1hz_duration = sine_1hz_duration
        self.loading_unloading_period = loading_unloading_period
        self.loading_unloading_cycles = loading_unloading_cycles
        self.loading_unloading_amplitude = loading_unloading_amplitude
        self.loading_unloading_voltage = loading_unloading_voltage
        self.loading_unloading_shape = loading_unloading_shape
        self.substeps = substeps

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters as a JSON-friendly dict."""
        return {k: _plain(v) for k, v in constructor_params(self).items()}

    def _n(self, seconds: float, name: str, dt: float) -> int:
        s = float(seconds)
        if not (s >= 0 and math.isfinite(s)):
            raise ValueError(f"{name} must be >= 0 seconds, got {seconds!r}")
        return int(round(s / dt))

    def _check_size(self, n_samples: int, n_tr: int, dt: float, validation: Sequence[str]) -> None:
        """The samples every record will have, checked before simulating (``bundle.check_total_samples``)."""
        durations = {
            "sine_3hz": self.sine_3hz_duration,
            "sine_1hz": self.sine_1hz_duration,
            "loading_unloading": float(self.loading_unloading_period) * float(self.loading_unloading_cycles),
        }
        total = n_tr + n_samples + sum(n_tr + self._n(durations[v], v, dt) for v in validation if v in durations)
        check_total_samples(total, f"n_samples={n_samples} with dt={dt:g} and the validation records {validation}")

    def build(self, seed: int | np.random.Generator) -> DataBundle:
        """Simulate every record and return the scaled ``DataBundle``.

        Same seed (and parameters) -> bit-identical arrays and fingerprint. Every setting is checked before
        anything is simulated (:meth:`_plan`).
        """
        plan = self._plan()
        g = as_generator(seed)
        g_x, g_e, g_noise = g.spawn(3)
        plan.noise_gens = dict(zip(["identification", *VALIDATION_SETS], g_noise.spawn(1 + len(VALIDATION_SETS))))
        recipe = {
            "system": "mr_damper",
            "params_name": self.params if isinstance(self.params, str) else None,
            "params": plan.params.to_dict(),
            "builder": self.get_params(),
        }
        plan.base_meta = {"source": "MRDamperData", "seed": _seed_info(seed), "recipe": recipe}
        rec, t_rec, how_rand = self._random_record(plan, g_x, g_e)
        n_id, n_samples = plan.n_identification, plan.n_samples
        ident = self._dataset(
            plan,
            "identification",
            t_rec[:n_id],
            {k: v[:n_id] for k, v in rec.items()},
            dict(how_rand, samples=[0, n_id]),
            True,
        )
        sets: dict[str, Dataset] = {}
        nov = bool(self.noise_on_validation)
        for name in plan.validation:
            if name == "random":
                measured = {k: v[n_id:] for k, v in rec.items()}
                sets[name] = self._dataset(
                    plan, name, t_rec[n_id:], measured, dict(how_rand, samples=[n_id, n_samples]), nov
                )
                continue
            tt, xs, vs, es, how = self._periodic_record(name, plan)
            how.update(transient_samples=plan.n_transient, velocity="analytic")
            measured = self._simulate_record(plan, xs, vs, es)
            sets[name] = self._dataset(plan, name, tt[plan.n_transient :], measured, how, nov)
        meta = dict(plan.base_meta, fingerprint_of="arrays of all sets and the scaling")
        # the damper's declarations (docs/design.md, "Contracts"): loops F–x and F–v, φ = sign(v)
        inputs = plan.inputs
        loops = [("x", "F")] + ([("v", "F")] if "v" in inputs or "v" in plan.aux else [])
        return _finish(ident, sets, self.scaling, meta, loops, "sign(v)" if "sign(v)" in inputs else None)

    def _plan(self) -> _Plan:
        """Every setting checked and converted, before anything is simulated."""
        p = resolve_params(dict(self.params) if isinstance(self.params, Mapping) else self.params)
        for key in ("x_std", "e_std"):  # named here: the signal generator would only say "std"
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} must be a non-negative finite number, got {v!r}")
        dt = float(self.dt)
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be positive and finite, got {self.dt!r}")
        lowpass_fir(self.cutoff_hz, dt, self.numtaps)  # validates cut-off vs Nyquist
        validation = _str_list(self.validation, "validation")
        unknown = [v for v in validation if v not in VALIDATION_SETS]
        if unknown:
            raise ValueError(f"unknown validation set(s) {unknown}; allowed: {list(VALIDATION_SETS)}")
        if len(set(validation)) != len(validation):
            raise ValueError(f"validation sets repeated: {validation}")
        inputs = _str_list(self.inputs, "inputs")
        aux = _str_list(self.aux, "aux")
        if "x" not in aux:
            aux = ["x", *aux]
        check_channel_lists(inputs, "F", aux)  # before simulating anything
        check_scaling_kind(self.scaling)
        if isinstance(self.n_samples, bool) or int(self.n_samples) != self.n_samples or int(self.n_samples) < 2:
            raise ValueError(f"n_samples must be an integer >= 2, got {self.n_samples!r}")
        n_samples = int(self.n_samples)
        n_id = _split_point(n_samples, self.n_identification, "random" in validation, "the random record")
        n_tr = self._n(self.transient, "transient", dt)
        self._check_size(n_samples, n_tr, dt, validation)
        fractions = _noise_fractions(["x", "v", "E", "F"], "F", self.output_noise, self.input_noise)
        clip = None if self.e_clip is None else [float(c) for c in self.e_clip]
        return _Plan(p, dt, validation, inputs, aux, n_samples, n_id, n_tr, fractions, clip)

    def _simulate_record(
        self, plan: _Plan, x: np.ndarray, v: np.ndarray | None, e: np.ndarray
    ) -> dict[str, np.ndarray]:
        """The damper driven by displacement ``x`` [cm] (velocity ``v`` [cm/s], None: from x) and voltage ``e``
        [V], each (n_transient + n,); the measured channels without the transient."""
        r = simulate_damper(x, e, dt=plan.dt, params=plan.params, velocity=v, substeps=self.substeps)
        skip = plan.n_transient
        return {"x": x[skip:], "v": r.velocity[skip:], "E": e[skip:], "F": r.force[skip:]}

    def _dataset(
        self, plan: _Plan, name: str, t: np.ndarray, measured: dict[str, np.ndarray], how: dict[str, Any], noisy: bool
    ) -> Dataset:
        """The record ``name`` with its metadata, measurement noise added when ``noisy``."""
        if noisy:
            measured, stds = add_noise(measured, plan.fractions, plan.noise_gens[name])
        else:
            stds = {k: 0.0 for k in measured}
        noise = {
            "applied": noisy,
            "fractions": plan.fractions,
            "std": stds,
            "on_validation": bool(self.noise_on_validation),
        }
        meta = dict(plan.base_meta, set=name, how=how, noise=noise)
        return make_dataset(
            name, t, measured, inputs=plan.inputs, output="F", aux=plan.aux, units=DAMPER_UNITS, metadata=meta
        )

    def _random_record(
        self, plan: _Plan, g_x: np.random.Generator, g_e: np.random.Generator
    ) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, Any]]:
        """The random record (identification + the ``random`` validation set): (channels, time [s], recipe)."""
        dt, n_tr = plan.dt, plan.n_transient
        n_rec = n_tr + plan.n_samples
        common = dict(dt=dt, cutoff_hz=self.cutoff_hz, numtaps=self.numtaps, standardize_from=n_tr)
        x = filtered_noise(n_rec, rng=g_x, mean=0.0, std=self.x_std, **common)
        e = filtered_noise(n_rec, rng=g_e, mean=self.e_mean, std=self.e_std, clip=plan.clip, **common)
        rec = self._simulate_record(plan, x, np.gradient(x, dt, edge_order=2), e)
        how = {
            "kind": "filtered_noise",
            "cutoff_hz": float(self.cutoff_hz),
            "transient_samples": n_tr,
            "x_std": float(self.x_std),
            "e_mean": float(self.e_mean),
            "e_std": float(self.e_std),
            "e_clip": plan.clip,
            "velocity": "central difference of x",
        }
        return rec, dt * np.arange(plan.n_samples, dtype=float), how

    def _periodic_record(
        self, name: str, plan: _Plan
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """The drive of validation set ``name`` (a sine or loading–unloading): time from -transient [s], x [cm],
        v [cm/s], E [V] and its recipe."""
        dt, n_tr = plan.dt, plan.n_transient
        if name == "sine_3hz":
            n = self._n(self.sine_3hz_duration, "sine_3hz_duration", dt)
            tt = dt * np.arange(-n_tr, n, dtype=float)
            xs, vs = sine(tt, frequency_hz=3.0), sine_rate(tt, frequency_hz=3.0)
            es = sine(tt, frequency_hz=0.5, amplitude=0.5, offset=1.6)
            how = {"kind": "sine", "x": "sin(2*pi*3*t) cm", "E": "0.5*sin(2*pi*0.5*t) + 1.6 V"}
        elif name == "sine_1hz":
            n = self._n(self.sine_1hz_duration, "sine_1hz_duration", dt)
            tt = dt * np.arange(-n_tr, n, dtype=float)
            xs, vs = sine(tt, frequency_hz=1.0), sine_rate(tt, frequency_hz=1.0)
            es = sine(tt, frequency_hz=1.0, offset=1.5)
            how = {"kind": "sine", "x": "sin(2*pi*t) cm", "E": "sin(2*pi*t) + 1.5 V"}
        else:
            period = float(self.loading_unloading_period)
            n = self._n(period * float(self.loading_unloading_cycles), "loading_unloading duration", dt)
            tt = dt * np.arange(-n_tr, n, dtype=float)
            kw = dict(
                period=period, amplitude=float(self.loading_unloading_amplitude), shape=self.loading_unloading_shape
            )
            xs, vs = loading_unloading(tt, **kw), loading_unloading_rate(tt, **kw)
            es = np.full(tt.shape, float(self.loading_unloading_voltage))
            cycles = float(self.loading_unloading_cycles)
            how = {"kind": "loading_unloading", **kw, "cycles": cycles, "E": float(self.loading_unloading_voltage)}
        if n < 2:
            raise ValueError(f"validation set {name!r} would have {n} samples; make its duration longer")
        return tt, xs, vs, es, how


@dataclass
class _Plan:
    """The checked settings of one :meth:`MRDamperData.build` (dt in s, sample counts, channel lists)."""

    params: Any
    dt: float
    validation: list[str]
    inputs: list[str]
    aux: list[str]
    n_samples: int
    n_identification: int
    n_transient: int
    fractions: dict[str, float]
    clip: list[float] | None
    noise_gens: dict[str, np.random.Generator] = field(default_factory=dict)
    base_meta: dict[str, Any] = field(default_factory=dict)
