"""Hysteresis compensation: each identified model inverted to command the damper (computes, writes nothing).

(About 300 lines: the demands, the baselines, the selection of the rate limit and the summary of one
experiment; docs/design.md, "Control".)

The plant is the Spencer damper simulator, stepped exactly as the data recipe drives it
(``systems.damper_plant.DamperPlant``). Demands:

- ``reference``: the damper's own force under a reference voltage E_ref (filtered noise like the recipe's,
  clipped to [0, E_max]) on a *new* motion record (the recipe's filtered-noise displacement, its own
  seed): an ideal inverse recovers E_ref;
- ``sine``: F_d = A cos(2π f t) on the sinusoidal motion x = sin(2π f t) cm (force in phase with the
  velocity), A the midpoint of the passive-off and passive-on force amplitudes, so that F_d lies inside
  the achievable band except near the velocity reversals (the share inside is reported).

Baselines: passive-off (E = 0), passive-on (E = E_max), constant E (mean of E_ref; E_max/2 for the sine
demand), and the static inverse of the constant-velocity force map at the measured velocity. The rate
limit is chosen per model and mode among ``rate_limits`` on a *validation* reference (the data's
``random`` validation motion with its own E_ref), never on the reported demands.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from workbench.control.inverse import inverse_for
from workbench.control.limits import ActuatorLimits
from workbench.control.loop import MODES, ControlRun, open_loop, track, tracking_metrics
from workbench.control.static import StaticInverse
from workbench.data import DataBundle
from workbench.systems.damper_plant import DamperPlant, constant_velocity_force
from workbench.systems.mr_damper import simulate as simulate_damper
from workbench.systems.signals import filtered_noise

log = logging.getLogger("workbench.runs")

BASELINES = ("passive_off", "passive_on", "constant", "static_inverse")


@dataclass
class CompensationSettings:
    """The compensation experiment (``experiment=compensation``; the Hydra schema is this dataclass).

    ``command``: the control input channel; ``e_max`` [V]: the actuator's range [0, e_max];
    ``rate_limits`` [V/s]: candidate rate limits (null: none), one chosen per model and mode on the
    validation reference; ``modes``: feedback and/or feedforward; ``reference_*``: E_ref's mean, std [V]
    and cut-off [Hz]; ``sine_frequency_hz``: the sine demand's motion and force frequency; ``duration``
    [s]: length of each demand; ``static_velocities``/``static_voltages``: grid sizes of the static map.
    """

    command: str = "E"
    e_max: float = 2.25
    rate_limits: list = field(default_factory=lambda: [None, 100.0, 50.0, 25.0])
    modes: list = field(default_factory=lambda: list(MODES))
    reference_mean: float = 1.1
    reference_std: float = 0.4
    reference_cutoff_hz: float = 6.0
    sine_frequency_hz: float = 1.0
    duration: float = 5.0
    static_velocities: int = 61
    static_voltages: int = 46

    def __post_init__(self) -> None:
        for key in ("e_max", "reference_std", "reference_cutoff_hz", "sine_frequency_hz", "duration"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"compensation.{key} must be a positive finite number, got {v!r}")
        bad = [m for m in self.modes if m not in MODES]
        if bad or not self.modes:
            raise ValueError(f"compensation.modes must list some of {list(MODES)}, got {self.modes!r}")
        if not self.rate_limits:
            raise ValueError("compensation.rate_limits must list at least one candidate (null: no rate limit)")
        for r in self.rate_limits:
            ActuatorLimits(0.0, float(self.e_max), None if r is None else float(r))  # validates
        for key in ("static_velocities", "static_voltages"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise ValueError(f"compensation.{key} must be an integer >= 2, got {v!r}")
        m = self.reference_mean
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not 0.0 <= m <= self.e_max:
            raise ValueError(
                f"compensation.reference_mean must lie in the actuator's range [0, e_max = {self.e_max!r}] V, "
                f"got {m!r}: a reference the actuator cannot follow is clipped into another one"
            )

    def check_sampling(self, dt: float) -> None:
        """The demand frequencies must lie below the data's Nyquist frequency 1/(2 dt): above it the sine
        demand and the reference's cut-off alias into other, slower signals. ValueError naming the key."""
        nyquist = 0.5 / float(dt)
        for key in ("sine_frequency_hz", "reference_cutoff_hz"):
            v = getattr(self, key)
            if v >= nyquist:
                raise ValueError(
                    f"compensation.{key} = {v!r} Hz is at or above the data's Nyquist frequency {nyquist:g} Hz "
                    f"(dt = {dt:g} s): it would alias"
                )


@dataclass
class Demand:
    """A desired force record on a motion: x [cm], v [cm/s], target F_d [N], E_ref [V] (None: no reference)."""

    name: str
    description: str
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    target: np.ndarray
    e_ref: np.ndarray | None
    initial_command: float


@dataclass
class DemandResult:
    """Every model and baseline on one demand; ``band``: (F at E = 0, F at E = E_max)."""

    demand: Demand
    runs: dict[str, dict[str, ControlRun]] = field(default_factory=dict)
    baselines: dict[str, ControlRun] = field(default_factory=dict)
    band: tuple[np.ndarray, np.ndarray] | None = None
    rate_limits: dict[str, dict[str, float | None]] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)


@dataclass
class CompensationResult:
    """The compensation experiment's outcome (:func:`compensate`).

    ``demands``: demand name (``reference``, ``sine``) -> :class:`DemandResult`; ``selection``: pipeline ->
    mode -> the rate-limit choice of :func:`select_rate`; ``kinds``: pipeline -> the inverse's kind
    (``polynomial``, ``rbf``, ``neural_ss``), only for the models that could be inverted; ``seconds``: wall
    time [s]; ``summary``: the JSON document of :func:`compensation_summary`.
    """

    settings: CompensationSettings
    demands: dict[str, DemandResult]
    selection: dict[str, dict[str, dict[str, Any]]]
    kinds: dict[str, str] = field(default_factory=dict)  # pipeline -> "polynomial" | "rbf" | "neural_ss"
    seconds: float = 0.0
    summary: dict[str, Any] = field(default_factory=dict)


class Context:
    """What every case needs: the damper's recipe (parameters, dt, sub-steps), the scales, the limits."""

    def __init__(self, bundle: DataBundle, settings: CompensationSettings, bound: float) -> None:
        recipe = dict(bundle.metadata.get("recipe") or {})
        if recipe.get("system") != "mr_damper":
            raise ValueError(
                "compensation drives the MR damper simulator: it needs the damper data (data=mr_damper), "
                f"got data of system {recipe.get('system')!r}"
            )
        self.params = recipe["params"]
        self.builder = dict(recipe["builder"])
        self.dt = float(self.builder["dt"])
        self.substeps = self.builder.get("substeps")
        self.scales = dict(bundle.scaling.scales)
        self.settings = settings
        self.bound = bound

    def plant(self, d: Demand) -> DamperPlant:
        """A fresh damper plant on the motion (x, v) of ``d``, to be stepped by commands E [V]."""
        return DamperPlant(d.x, d.v, dt=self.dt, params=self.params, substeps=self.substeps)

    def force(self, x: np.ndarray, v: np.ndarray, e: np.ndarray) -> np.ndarray:
        """The damper's force F [N] on the motion x [cm], v [cm/s] under the voltage e [V], all of shape (N,)."""
        return simulate_damper(x, e, dt=self.dt, params=self.params, velocity=v, substeps=self.substeps).force

    def e_ref(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """A reference voltage E_ref [V], shape (n,): filtered noise with the settings' ``reference_mean``,
        ``reference_std`` and ``reference_cutoff_hz``, clipped to [0, e_max]."""
        s = self.settings
        return filtered_noise(
            n,
            dt=self.dt,
            rng=rng,
            cutoff_hz=s.reference_cutoff_hz,
            mean=s.reference_mean,
            std=s.reference_std,
            clip=[0.0, float(s.e_max)],
        )

    def limits(self, rate: float | None) -> ActuatorLimits:
        """The actuator's limits: E in [0, e_max] [V], rate limit ``rate`` [V/s] (None: none)."""
        return ActuatorLimits(0.0, float(self.settings.e_max), None if rate is None else float(rate))


def reference_demand(
    ctx: Context, name: str, x: np.ndarray, v: np.ndarray, rng: np.random.Generator, what: str
) -> Demand:
    """The damper's own force under a random reference voltage, as a demand an ideal inverse follows exactly.

    Parameters
    ----------
    ctx : Context
        The damper's recipe and the settings.
    name : str
        The demand's name (``validation``, ``reference``).
    x, v : numpy.ndarray
        The motion, displacement [cm] and velocity [cm/s], shape (N,).
    rng : numpy.random.Generator
        Draws E_ref (:meth:`Context.e_ref`).
    what : str
        Which motion this is, appended to the demand's description.

    Returns
    -------
    Demand
        Target F_d = F(x, v, E_ref) [N] and ``e_ref`` E_ref [V], both (N,); the initial command is E_ref(0).
    """
    e = ctx.e_ref(x.shape[0], rng)
    t = ctx.dt * np.arange(x.shape[0])
    desc = f"the damper's force under a random reference voltage E_ref in [0, {ctx.settings.e_max:g}] V; {what}"
    return Demand(name, desc, t, x, v, ctx.force(x, v, e), e, float(e[0]))


def new_motion(ctx: Context, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A displacement record like the recipe's (filtered noise, std ``x_std``, cut-off ``cutoff_hz``), v = dx/dt."""
    b = ctx.builder
    n_tr = int(round(float(b["transient"]) / ctx.dt))
    x = filtered_noise(
        n_tr + n,
        dt=ctx.dt,
        rng=rng,
        cutoff_hz=float(b["cutoff_hz"]),
        mean=0.0,
        std=float(b["x_std"]),
        numtaps=b.get("numtaps"),
        standardize_from=n_tr,
    )
    v = np.gradient(x, ctx.dt, edge_order=2)
    return x[n_tr:], v[n_tr:]


def sine_demand(ctx: Context, n: int) -> tuple[Demand, tuple[np.ndarray, np.ndarray]]:
    """The sine demand of ``n`` samples (module docstring) and the achievable band on its motion.

    Returns
    -------
    Demand
        F_d = A cos(2π f t) [N] on x = sin(2π f t) [cm], v = dx/dt [cm/s], all (n,); no E_ref; the initial
        command is e_max/2.
    band : tuple of numpy.ndarray
        (f_off, f_on): the passive-off (E = 0) and passive-on (E = e_max) forces [N], each (n,); A is the midpoint of
        their amplitudes.
    """
    s = ctx.settings
    t = ctx.dt * np.arange(n)
    w = 2.0 * np.pi * s.sine_frequency_hz
    x, v = np.sin(w * t), w * np.cos(w * t)
    f_off, f_on = ctx.force(x, v, np.zeros(n)), ctx.force(x, v, np.full(n, float(s.e_max)))
    amp = 0.5 * (np.max(np.abs(f_off)) + np.max(np.abs(f_on)))
    desc = (
        f"F_d = {amp:.4g} N · cos(2π·{s.sine_frequency_hz:g} Hz·t) on x = sin(2π·{s.sine_frequency_hz:g} Hz·t) cm "
        "(in phase with the velocity; amplitude midway between passive-off and passive-on)"
    )
    return Demand("sine", desc, t, x, v, amp * np.cos(w * t), None, 0.5 * float(s.e_max)), (f_off, f_on)


def static_inverse(ctx: Context, v_max: float) -> StaticInverse:
    """The static inverse of the damper's constant-velocity force map F_s(v, E) on the grid of
    ``static_velocities`` velocities in [-v_max, v_max] [cm/s] by ``static_voltages`` voltages in
    [0, e_max] [V]."""
    s = ctx.settings
    vs = np.linspace(-v_max, v_max, s.static_velocities)
    es = np.linspace(0.0, float(s.e_max), s.static_voltages)
    return StaticInverse(vs, es, constant_velocity_force(vs, es, dt=ctx.dt, params=ctx.params))


def baselines(ctx: Context, d: Demand, static: StaticInverse) -> dict[str, ControlRun]:
    """The open-loop baselines on ``d``, name (:data:`BASELINES`) -> run: E = 0, E = e_max, the constant
    E (mean of E_ref, e_max/2 without a reference) and the static inverse's commands at the measured
    velocity; their ``model_output`` is NaN, their ``status`` 0 except the static inverse's."""
    n, e_max = d.t.shape[0], float(ctx.settings.e_max)
    const = float(np.mean(d.e_ref)) if d.e_ref is not None else 0.5 * e_max
    out = {}
    commands = {"passive_off": np.zeros(n), "passive_on": np.full(n, e_max), "constant": np.full(n, const)}
    status = {k: np.zeros(n, dtype=np.int8) for k in commands}
    commands["static_inverse"], status["static_inverse"] = static.commands(d.v, d.target)
    for name, c in commands.items():
        y = open_loop(ctx.plant(d), c)
        out[name] = ControlRun("open loop", d.target, y, c, np.full(n, np.nan), status[name], 0)
    return out


def run_model(ctx: Context, inverse: Any, d: Demand, mode: str, rate: float | None) -> ControlRun:
    """One model's inverse driving the damper to follow ``d`` (:func:`workbench.control.loop.track`).

    Parameters
    ----------
    ctx : Context
        The damper's recipe, the limits and the divergence bound.
    inverse : CommandInverse
        The model's inverse (:func:`workbench.control.inverse.inverse_for`); bound here to the demand's
        other inputs (v, sign(v), x).
    d : Demand
        The demand; its first max_lag E_ref values (or its initial command without E_ref) start the loop.
    mode : str
        ``feedback`` or ``feedforward``.
    rate : float or None
        The rate limit [V/s] (None: none).

    Returns
    -------
    ControlRun
        Target, output, command and model output, each (N,).
    """
    inverse.bind({"v": d.v, "sign(v)": np.sign(d.v), "x": d.x})
    init = d.e_ref[: inverse.max_lag] if d.e_ref is not None else d.initial_command
    return track(
        inverse, ctx.plant(d), d.target, ctx.limits(rate), mode=mode, initial_command=init, dt=ctx.dt, bound=ctx.bound
    )


def select_rate(ctx: Context, inverse: Any, d: Demand, mode: str) -> dict[str, Any]:
    """The candidate rate limit with the lowest tracking NRMSE on the validation demand ``d``."""
    scores = [run_model(ctx, inverse, d, mode, r).metrics["nrmse"] for r in ctx.settings.rate_limits]
    best = int(np.argmin([s if math.isfinite(s) else math.inf for s in scores]))
    return {
        "candidates": list(ctx.settings.rate_limits),
        "validation_nrmse": scores,
        "chosen": ctx.settings.rate_limits[best],
    }


def rescore(result: DemandResult) -> None:
    """Metrics of every run and baseline over the same samples (from the latest first controlled sample)."""
    trackings = [t for modes in result.runs.values() for t in modes.values()] + list(result.baselines.values())
    first = max([t.first for t in trackings] + [1])
    for t in trackings:
        t.first = first
        t.metrics = tracking_metrics(t.target, t.output, t.command, t.status, first)
        if result.demand.e_ref is not None:
            t.metrics["command_rmse"] = float(np.sqrt(np.mean((t.command[first:] - result.demand.e_ref[first:]) ** 2)))


def compensate(
    bundle: DataBundle, fitted: Mapping[str, Any], settings: CompensationSettings, seed: int, bound: float
) -> CompensationResult:
    """Every fitted model (name -> Fitted) inverted for ``settings.command`` on both demands, with the
    baselines; ``bound`` [N]: a model output beyond it is a diverged run."""
    t0 = time.perf_counter()
    ctx = Context(bundle, settings, bound)
    g_val, g_motion, g_test = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(23,))).spawn(3)
    val = bundle.scaling.invert(bundle.validation["random"]) if "random" in bundle.validation else None
    if val is None:
        raise ValueError(
            "compensation chooses its rate limit on the data's 'random' validation record: keep it in data.validation"
        )
    n = int(round(settings.duration / ctx.dt))
    vdem = reference_demand(
        ctx, "validation", val.aux["x"], val.inputs["v"], g_val, "the data's random validation motion"
    )
    x, v = new_motion(ctx, n, g_motion)
    ref = reference_demand(ctx, "reference", x, v, g_test, "a new motion record of the recipe's kind")
    sine, band = sine_demand(ctx, n)
    v_max = 1.05 * max(np.max(np.abs(d.v)) for d in (vdem, ref, sine))
    static = static_inverse(ctx, v_max)
    results = {d.name: DemandResult(d) for d in (ref, sine)}
    results["sine"].band = band
    selection: dict[str, dict[str, dict[str, Any]]] = {}
    kinds: dict[str, str] = {}
    for name, f in fitted.items():
        try:
            inverse = inverse_for(f, settings.command, ctx.scales)
        except ValueError as exc:
            for r in results.values():
                r.errors[name] = str(exc)
            continue
        kinds[name] = inverse.kind
        selection[name] = {m: select_rate(ctx, inverse, vdem, m) for m in settings.modes}
        for r in results.values():
            r.runs[name] = {
                m: run_model(ctx, inverse, r.demand, m, selection[name][m]["chosen"]) for m in settings.modes
            }
            r.rate_limits[name] = {m: selection[name][m]["chosen"] for m in settings.modes}
        log.info("compensation: %s done", name)
    for r in results.values():
        r.baselines = baselines(ctx, r.demand, static)
        if r.band is None:
            r.band = (r.baselines["passive_off"].output, r.baselines["passive_on"].output)
        rescore(r)
    out = CompensationResult(settings, results, selection, kinds, time.perf_counter() - t0)
    out.summary = compensation_summary(out)
    return out


def _plain_metrics(t: ControlRun) -> dict[str, Any]:
    m = {k: (None if not math.isfinite(v) else float(v)) for k, v in t.metrics.items()}
    m["diverged_at"] = t.diverged_at
    return m


def band_share(r: DemandResult) -> float:
    """The share in [0, 1] of the scored samples (from the common first controlled sample, :func:`rescore`) whose target
    lies between the passive-off and passive-on forces of ``r.band``."""
    lo, hi = np.minimum(*r.band), np.maximum(*r.band)
    f = r.demand.target[r.baselines["passive_off"].first :]
    s = slice(r.baselines["passive_off"].first, None)
    return float(np.mean((f >= lo[s]) & (f <= hi[s])))


def verdict(r: DemandResult, polynomial: Sequence[str]) -> dict[str, Any]:
    """Best polynomial model (feedback mode) against the best passive baseline and the static inverse."""
    fb = {p: r.runs[p]["feedback"].metrics["nrmse"] for p in polynomial if "feedback" in r.runs.get(p, {})}
    ff = {p: r.runs[p]["feedforward"].metrics["nrmse"] for p in polynomial if "feedforward" in r.runs.get(p, {})}
    passive = {b: r.baselines[b].metrics["nrmse"] for b in ("passive_off", "passive_on", "constant")}
    best_passive = min(passive, key=passive.get)
    out: dict[str, Any] = {"best_passive": best_passive, "best_passive_nrmse": passive[best_passive]}
    out["static_inverse_nrmse"] = r.baselines["static_inverse"].metrics["nrmse"]
    if fb:
        best = min(fb, key=lambda p: fb[p] if math.isfinite(fb[p]) else math.inf)
        out.update(
            best_feedback=best, best_feedback_nrmse=fb[best], improvement_over_passive=passive[best_passive] / fb[best]
        )
    if ff:
        best = min(ff, key=lambda p: ff[p] if math.isfinite(ff[p]) else math.inf)
        out.update(best_feedforward=best, best_feedforward_nrmse=ff[best])
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}


def compensation_summary(res: CompensationResult) -> dict[str, Any]:
    """The JSON document of the experiment (``summary["compensation"]``)."""
    demands = {}
    for name, r in res.demands.items():
        demands[name] = {
            "description": r.demand.description,
            "samples": int(r.demand.t.shape[0]),
            "scored_from_sample": r.baselines["passive_off"].first,
            "target_inside_band_share": band_share(r),
            "pipelines": {
                p: {m: {**_plain_metrics(t), "rate_limit": r.rate_limits[p][m]} for m, t in modes.items()}
                for p, modes in r.runs.items()
            },
            "baselines": {b: _plain_metrics(t) for b, t in r.baselines.items()},
            "errors": dict(r.errors),
            "verdict": verdict(r, [p for p, k in res.kinds.items() if k == "polynomial"]),
        }
    return {
        "settings": asdict(res.settings),
        "models": dict(res.kinds),
        "demands": demands,
        "rate_limit_selection": res.selection,
        "seconds": res.seconds,
    }
