"""``MRDamperData``: the data recipe of Martins & Aguirre (2016), section 4, on the Spencer et al. (1997) damper."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.params import constructor_params
from workbench.core.parts import Part, plain_part
from workbench.core.validation import as_generator
from workbench.data.bundle import (
    DataBundle,
    _finish,
    _plain,
    _seed_info,
    _split_point,
    _str_list,
    check_parts,
    check_total_samples,
)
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


def _nonnegative(value: Any, name: str) -> None:
    """ValueError starting with ``name`` unless ``value`` is a finite number >= 0 (a bool is refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")


def _seconds(value: Any, name: str) -> float:
    """``value`` as a float; ValueError starting with ``name`` unless it is a finite number >= 0."""
    try:
        s = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be >= 0 seconds, got {value!r}") from None
    if isinstance(value, bool) or not (s >= 0 and math.isfinite(s)):
        raise ValueError(f"{name} must be >= 0 seconds, got {value!r}")
    return s


@dataclass(frozen=True)
class Simulation(Part):
    """How :class:`MRDamperData` simulates its records: the warm-up, the integrator and the random record's drives.

    Parameters
    ----------
    transient : float
        Warm-up simulated before every record and discarded, s (>= 0).
    substeps : int or None
        Integrator sub-steps per sample ``dt`` (None: the simulator's choice, :func:`workbench.systems.mr_damper.simulate`).
    cutoff_hz : float
        Cut-off of the random record's low-pass filtered Gaussian x and E, Hz (below the Nyquist frequency of ``dt``,
        checked when the data are built).
    numtaps : int or None
        Taps of that FIR filter (None: :func:`workbench.systems.signals.default_numtaps`).
    x_std : float
        Standard deviation of the random displacement x, cm (>= 0).
    e_mean, e_std : float
        Mean and standard deviation of the random voltage E, V (``e_std`` >= 0).
    e_clip : (float, float) or None
        Range the random voltage is clipped to, V (None: unclipped).
    """

    transient: float = 1.0
    substeps: int | None = None
    cutoff_hz: float = 6.0
    numtaps: int | None = None
    x_std: float = 0.35
    e_mean: float = 1.1
    e_std: float = 0.4
    e_clip: Sequence[float] | None = (0.0, 2.25)

    def check(self) -> None:
        """ValueError naming the field for a bad value (the cut-off is checked against ``dt`` at build time)."""
        _seconds(self.transient, "transient")
        _nonnegative(self.x_std, "x_std")  # named here: the signal generator would only say "std"
        _nonnegative(self.e_std, "e_std")


@dataclass(frozen=True)
class DamperSets(Part):
    """The validation records of :class:`MRDamperData` besides ``"random"``, and whether validation sets are noisy.

    Parameters
    ----------
    noise_on_validation : bool
        Add the measurement noise (``output_noise``, ``input_noise``) to the validation sets too.
    sine_3hz_duration, sine_1hz_duration : float
        Length of ``"sine_3hz"`` and ``"sine_1hz"``, s (>= 0; at least 2 samples when built).
    loading_unloading_period : float
        Period of the quasi-static ``"loading_unloading"`` displacement, s.
    loading_unloading_cycles : float
        Its number of periods (the record lasts ``period * cycles`` s).
    loading_unloading_amplitude : float
        Its displacement amplitude, cm.
    loading_unloading_voltage : float
        The constant voltage E during it, V.
    loading_unloading_shape : {"cosine", "triangle"}
        Smooth (cosine) or constant-rate ramps (:func:`workbench.systems.signals.loading_unloading`).
    """

    noise_on_validation: bool = False
    sine_3hz_duration: float = 2.0
    sine_1hz_duration: float = 3.0
    loading_unloading_period: float = 10.0
    loading_unloading_cycles: float = 2.0
    loading_unloading_amplitude: float = 1.0
    loading_unloading_voltage: float = 1.1
    loading_unloading_shape: Literal["cosine", "triangle"] = "cosine"

    def check(self) -> None:
        """ValueError naming the field for a bad value (a record of under 2 samples is refused at build time)."""
        if not isinstance(self.noise_on_validation, bool):
            raise ValueError(f"noise_on_validation must be true or false, got {self.noise_on_validation!r}")
        for name in ("sine_3hz_duration", "sine_1hz_duration", "loading_unloading_period", "loading_unloading_cycles"):
            _seconds(getattr(self, name), name)


#: the keys that moved into a part (issue 35): ``data.<old>`` -> ``data.<part>.<old>``
MOVED_KEYS: Mapping[str, str] = MappingProxyType(
    {
        **{f.name: f"simulation.{f.name}" for f in dataclasses.fields(Simulation)},
        **{f.name: f"sets.{f.name}" for f in dataclasses.fields(DamperSets)},
    }
)


class MRDamperData:
    """The data recipe of Martins & Aguirre (2016), section 4, on the Spencer et al.
    (1997) MR damper (``workbench.systems.mr_damper``); ``build(seed) -> DataBundle``.

    Measured channels of every record: ``x`` [cm], ``v`` [cm/s], ``E`` [V], ``F`` [N], sampled every ``dt`` s.
    Random record (part ``simulation``): ``transient`` seconds (discarded) + ``n_samples`` of filtered
    Gaussian x (std ``x_std``) and E (mean ``e_mean``, std ``e_std``, clipped to
    ``e_clip``), both with cut-off ``cutoff_hz``; v = central difference of x. The
    first ``n_identification`` samples identify, the rest is validation set
    ``"random"``. Validation sets (part ``sets``) ``"sine_3hz"`` (x = sin(2 pi 3 t) cm,
    E = 0.5 sin(2 pi 0.5 t) + 1.6 V), ``"sine_1hz"`` (x = sin(2 pi t) cm,
    E = sin(2 pi t) + 1.5 V) and ``"loading_unloading"`` (x = quasi-static
    loading-unloading of ``loading_unloading_amplitude`` cm and period
    ``loading_unloading_period`` s, E constant) use analytic velocities and are
    simulated from ``simulation.transient`` seconds before t = 0 (the warm-up is discarded).
    Noise (``output_noise``, ``input_noise``: a fraction of each signal's std, on the
    measured channels, see ``add_noise``) goes on the identification set, and on the
    validation sets when ``sets.noise_on_validation``. ``scaling``: ``"maxabs"`` or ``"none"``.
    Every dataset carries ``x`` in ``aux`` (plus ``aux`` extras).

    ``__init__`` only stores its arguments (mirrored by the Hydra config
    ``_target_: workbench.data.MRDamperData``, a part as a nested node); ``build`` validates them.
    """

    #: the settings that moved into a part (``transient`` -> ``simulation.transient``), named by a config error
    moved_keys: Mapping[str, str] = MOVED_KEYS

    def __init__(
        self,
        params: str | Mapping[str, float] = "leva_piroddi_2002",
        dt: float = 0.002,
        n_samples: int = 4000,
        n_identification: int = 1500,
        inputs: Sequence[str] = ("E", "v", "sign(v)"),
        aux: Sequence[str] = ("x",),
        output_noise: float = 0.05,
        input_noise: float | Mapping[str, float] = 0.0,
        scaling: str = "maxabs",
        validation: Sequence[str] = VALIDATION_SETS,
        simulation: Simulation = Simulation(),
        sets: DamperSets = DamperSets(),
    ) -> None:
        self.params = params
        self.dt = dt
        self.n_samples = n_samples
        self.n_identification = n_identification
        self.inputs = inputs
        self.aux = aux
        self.output_noise = output_noise
        self.input_noise = input_noise
        self.scaling = scaling
        self.validation = validation
        self.simulation = simulation
        self.sets = sets

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters as a JSON-friendly dict (each part as a ``{field: value}`` object)."""
        return {k: _plain(plain_part(v) if isinstance(v, Part) else v) for k, v in constructor_params(self).items()}

    def flat_params(self) -> dict[str, Any]:
        """:meth:`get_params` with the parts' fields at the top level (their names are distinct): the bundle
        recipe's ``builder``, which :mod:`workbench.runs.compensation` reads (``transient``, ``cutoff_hz``,
        ``x_std``, ``numtaps``, ``substeps``)."""
        out: dict[str, Any] = {}
        for k, v in self.get_params().items():
            out.update(v if k in ("simulation", "sets") and isinstance(v, dict) else {k: v})
        return out

    def _n(self, seconds: float, name: str, dt: float) -> int:
        s = float(seconds)
        if not (s >= 0 and math.isfinite(s)):
            raise ValueError(f"{name} must be >= 0 seconds, got {seconds!r}")
        return int(round(s / dt))

    def _check_size(self, n_samples: int, n_tr: int, dt: float, validation: Sequence[str]) -> None:
        """The samples every record will have, checked before simulating (``bundle.check_total_samples``)."""
        durations = {
            "sine_3hz": self.sets.sine_3hz_duration,
            "sine_1hz": self.sets.sine_1hz_duration,
            "loading_unloading": float(self.sets.loading_unloading_period) * float(self.sets.loading_unloading_cycles),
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
            "builder": self.flat_params(),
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
        nov = bool(self.sets.noise_on_validation)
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
        check_parts(self, {"simulation": Simulation, "sets": DamperSets})
        dt = float(self.dt)
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be positive and finite, got {self.dt!r}")
        lowpass_fir(self.simulation.cutoff_hz, dt, self.simulation.numtaps)  # validates cut-off vs Nyquist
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
        n_tr = self._n(self.simulation.transient, "transient", dt)
        self._check_size(n_samples, n_tr, dt, validation)
        fractions = _noise_fractions(["x", "v", "E", "F"], "F", self.output_noise, self.input_noise)
        clip = None if self.simulation.e_clip is None else [float(c) for c in self.simulation.e_clip]
        return _Plan(p, dt, validation, inputs, aux, n_samples, n_id, n_tr, fractions, clip)

    def _simulate_record(
        self, plan: _Plan, x: np.ndarray, v: np.ndarray | None, e: np.ndarray
    ) -> dict[str, np.ndarray]:
        """The damper driven by displacement ``x`` [cm] (velocity ``v`` [cm/s], None: from x) and voltage ``e``
        [V], each (n_transient + n,); the measured channels without the transient."""
        r = simulate_damper(x, e, dt=plan.dt, params=plan.params, velocity=v, substeps=self.simulation.substeps)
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
            "on_validation": bool(self.sets.noise_on_validation),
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
        common = dict(
            dt=dt, cutoff_hz=self.simulation.cutoff_hz, numtaps=self.simulation.numtaps, standardize_from=n_tr
        )
        x = filtered_noise(n_rec, rng=g_x, mean=0.0, std=self.simulation.x_std, **common)
        e = filtered_noise(
            n_rec, rng=g_e, mean=self.simulation.e_mean, std=self.simulation.e_std, clip=plan.clip, **common
        )
        rec = self._simulate_record(plan, x, np.gradient(x, dt, edge_order=2), e)
        how = {
            "kind": "filtered_noise",
            "cutoff_hz": float(self.simulation.cutoff_hz),
            "transient_samples": n_tr,
            "x_std": float(self.simulation.x_std),
            "e_mean": float(self.simulation.e_mean),
            "e_std": float(self.simulation.e_std),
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
            n = self._n(self.sets.sine_3hz_duration, "sine_3hz_duration", dt)
            tt = dt * np.arange(-n_tr, n, dtype=float)
            xs, vs = sine(tt, frequency_hz=3.0), sine_rate(tt, frequency_hz=3.0)
            es = sine(tt, frequency_hz=0.5, amplitude=0.5, offset=1.6)
            how = {"kind": "sine", "x": "sin(2*pi*3*t) cm", "E": "0.5*sin(2*pi*0.5*t) + 1.6 V"}
        elif name == "sine_1hz":
            n = self._n(self.sets.sine_1hz_duration, "sine_1hz_duration", dt)
            tt = dt * np.arange(-n_tr, n, dtype=float)
            xs, vs = sine(tt, frequency_hz=1.0), sine_rate(tt, frequency_hz=1.0)
            es = sine(tt, frequency_hz=1.0, offset=1.5)
            how = {"kind": "sine", "x": "sin(2*pi*t) cm", "E": "sin(2*pi*t) + 1.5 V"}
        else:
            period = float(self.sets.loading_unloading_period)
            n = self._n(period * float(self.sets.loading_unloading_cycles), "loading_unloading duration", dt)
            tt = dt * np.arange(-n_tr, n, dtype=float)
            kw = dict(
                period=period,
                amplitude=float(self.sets.loading_unloading_amplitude),
                shape=self.sets.loading_unloading_shape,
            )
            xs, vs = loading_unloading(tt, **kw), loading_unloading_rate(tt, **kw)
            es = np.full(tt.shape, float(self.sets.loading_unloading_voltage))
            cycles = float(self.sets.loading_unloading_cycles)
            how = {"kind": "loading_unloading", **kw, "cycles": cycles, "E": float(self.sets.loading_unloading_voltage)}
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
