"""The side-by-side comparison: ``run(cfg) -> Report``.

Builds the data once, fits every configured pipeline on the same
identification set, simulates each on every validation set, analyses
equilibria / bounding structures / loops, and writes into the output
directory ``summary.json``, ``summary.md``, ``models/<pipeline>.json`` and
``recording.rrd`` (each written atomically). One pipeline failing (exception,
timeout) is recorded with its message and does not stop the others.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import platform
import signal
import subprocess
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np
from omegaconf import DictConfig, OmegaConf

from workbench.data import DataBundle, Dataset
from workbench.hysteresis import (BoundingStructure, bounding_structure, branch_distance, containment, local_memory,
                                  operating_range)
from workbench.metrics import all_metrics, rrse
from workbench.narx.model import SimulationResult
from workbench.pipelines.base import Fitted, ModelDescription
from workbench.summary import json_safe, loop_areas, make_summary, summary_markdown

log = logging.getLogger("workbench.experiment")

PACKAGES = ("numpy", "scipy", "torch", "rerun-sdk", "hydra-core", "omegaconf")


class ConfigError(ValueError):
    """A configuration mistake (unknown pipeline, bad data key, ...): reported in one line."""


class PipelineTimeout(Exception):
    pass


# -- result objects --------------------------------------------------------------

@dataclass
class SetResult:
    """One pipeline on one validation set."""

    name: str
    simulation: SimulationResult
    one_step: np.ndarray
    metrics: dict[str, float]
    simulate_seconds: float
    loop_area: dict[str, float | None] = field(default_factory=dict)
    local_memory: dict[str, float] | None = None
    operating_range: float | None = None
    containment: float | None = None
    branch_distance: float | None = None  # RMS(ŷ - ȳ_active)/RMS(ŷ) along the loop record
    measured_branch_distance: float | None = None  # the same for the measured output


@dataclass
class EquilibriumAnalysis:
    """Bounding structure on a grid of the velocity input, and along the loop record."""

    grid: BoundingStructure
    grid_input: str
    path: BoundingStructure
    path_index: np.ndarray
    path_set: str
    fixed: dict[str, float]


@dataclass
class PipelineRun:
    name: str
    target: str
    status: str = "ok"
    error: str | None = None
    traceback: str | None = None
    fitted: Fitted | None = None
    description: ModelDescription | None = None
    fit_seconds: float = 0.0
    sets: dict[str, SetResult] = field(default_factory=dict)
    equilibria: EquilibriumAnalysis | None = None
    analysis_error: str | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass
class Report:
    config: dict[str, Any]
    data: DataBundle | None
    runs: dict[str, PipelineRun]
    summary: dict[str, Any]
    summary_markdown: str
    output_dir: Path
    run_id: str
    failed: bool
    error: str | None = None
    files: dict[str, str] = field(default_factory=dict)


# -- helpers -----------------------------------------------------------------------

def _plain(cfg: Any) -> Any:
    if isinstance(cfg, DictConfig) or OmegaConf.is_config(cfg):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def config_hash(config: Mapping[str, Any]) -> str:
    """sha256 (16 hex) of the resolved config, without output locations."""
    c = {k: v for k, v in config.items() if k not in ("output_dir", "hydra")}
    return hashlib.sha256(json.dumps(c, sort_keys=True, default=str).encode()).hexdigest()[:16]


def atomic_write(path: Path, data: str | bytes) -> None:
    """Write to a temporary file in the same directory, then rename over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; outputs are ordinary files
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def time_limit(seconds: float, what: str) -> Iterator[None]:
    """Raise PipelineTimeout in the main thread after ``seconds`` (SIGALRM; no-op elsewhere)."""
    use = seconds and seconds > 0 and hasattr(signal, "SIGALRM")
    try:
        use = use and signal.getsignal(signal.SIGALRM) in (signal.SIG_DFL, None, signal.default_int_handler)
        if use:
            def handler(signum, frame):  # noqa: ARG001
                raise PipelineTimeout(f"{what} exceeded pipeline_timeout_s={seconds:g}")

            signal.signal(signal.SIGALRM, handler)
            signal.setitimer(signal.ITIMER_REAL, float(seconds))
    except ValueError:  # not the main thread
        use = False
    try:
        yield
    finally:
        if use:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, signal.SIG_DFL)


def environment() -> dict[str, Any]:
    versions = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            versions[p] = None
    try:
        versions["workbench"] = metadata.version("workbench")
    except metadata.PackageNotFoundError:
        versions["workbench"] = None
    commit = None
    try:
        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        if out.returncode == 0:
            commit = out.stdout.strip()
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                   capture_output=True, text=True, timeout=5)
            if dirty.returncode == 0 and dirty.stdout.strip():
                commit += "+dirty"
    except (OSError, subprocess.SubprocessError):
        pass
    return {"versions": versions, "git_commit": commit}


# -- building blocks -----------------------------------------------------------------

def build_data(cfg: Mapping[str, Any]) -> DataBundle:
    from hydra.utils import instantiate

    data_cfg = cfg.get("data")
    if not data_cfg or "_target_" not in data_cfg:
        raise ConfigError("data: no data config (choose one of data=mr_damper, mr_damper_sine, csv)")
    try:
        builder = instantiate(data_cfg, _convert_="all")
        return builder.build(int(cfg.get("seed", 0)))
    except (ValueError, FileNotFoundError, OSError) as exc:
        raise ConfigError(f"data: {exc}") from exc


def build_pipelines(cfg: Mapping[str, Any]) -> list[tuple[str, str, Any]]:
    """(name, target, pipeline or exception) for every name of ``cfg.pipelines``, in order."""
    from hydra.utils import instantiate

    catalog = cfg.get("catalog") or {}
    names = list(cfg.get("pipelines") or [])
    if not names:
        raise ConfigError(f"pipelines: empty list; allowed entries: {sorted(catalog)}")
    unknown = [n for n in names if n not in catalog]
    if unknown:
        raise ConfigError(f"pipelines: unknown pipeline(s) {unknown}; allowed: {sorted(catalog)}")
    if len(set(names)) != len(names):
        raise ConfigError(f"pipelines: repeated entries in {names}")
    out = []
    for n in names:
        node = dict(catalog[n])
        node["name"] = n  # the catalog key names the run (two variants of one pipeline stay apart)
        try:
            out.append((n, node.get("_target_", "?"), instantiate(node, _convert_="all")))
        except Exception as exc:  # a bad constructor argument fails this pipeline only
            out.append((n, node.get("_target_", "?"), exc))
    return out


def divergence_bound(bundle: DataBundle, analysis: Mapping[str, Any]) -> float:
    """|y| beyond ``divergence_factor`` × max |identification output| counts as a diverged free run."""
    return float(analysis.get("divergence_factor", 100.0)) * max(1e-300, float(np.max(np.abs(bundle.identification.output))))


def evaluate(fitted: Fitted, ds: Dataset, analysis: Mapping[str, Any], bound: float | None = None) -> SetResult:
    t0 = time.perf_counter()
    sim = fitted.simulate(ds, bound=bound)
    dt = time.perf_counter() - t0
    skip = fitted.max_lag
    one = fitted.predict_one_step(ds)
    metrics = all_metrics(ds.output, sim.y, skip)
    metrics["one_step_rrse"] = rrse(ds.output, one, skip)
    lm = None
    if "x" in ds.aux and not sim.diverged:
        m = local_memory(ds.output, sim.y, ds.aux["x"], int(analysis.get("local_memory_window", 25)), skip)
        lm = {"rmse_near_reversal": m.rmse_near, "rmse_elsewhere": m.rmse_far, "ratio": m.ratio}
    areas = loop_areas(ds, sim.y, analysis.get("velocity_input", "v")) if not sim.diverged else {}
    return SetResult(ds.name, sim, one, metrics, dt, areas, lm)


def _subsample(n: int, k: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, max(2, min(k, n))).round().astype(int))


def analyse_equilibria(fitted: Fitted, bundle: DataBundle, analysis: Mapping[str, Any]) -> EquilibriumAnalysis | None:
    """Bounding structure over the velocity input (others at the loop set's means), and along the loop set."""
    phi, vel = analysis.get("phi_input", "sign(v)"), analysis.get("velocity_input", "v")
    names = tuple(fitted.input_names)
    if phi not in names:
        return None
    set_name = analysis.get("loop_set", "sine_1hz")
    ds = bundle.validation.get(set_name) or bundle.identification
    fixed = {n: float(np.mean(ds.inputs[n])) for n in names if n not in (phi, vel)}
    G = int(analysis.get("grid_points", 41))
    grid_input = vel if vel in names else next(n for n in names if n != phi)
    lo, hi = float(np.min(ds.inputs[grid_input])), float(np.max(ds.inputs[grid_input]))
    path = {grid_input: np.linspace(lo, hi, G), **fixed}
    grid = bounding_structure(fitted, path, phi)
    idx = _subsample(len(ds), int(analysis.get("path_points", 150)))
    along = bounding_structure(fitted, {n: ds.inputs[n][idx] for n in names if n != phi}, phi)
    return EquilibriumAnalysis(grid, grid_input, along, idx, ds.name, fixed)


def analyse_sets(run: PipelineRun, bundle: DataBundle, analysis: Mapping[str, Any]) -> None:
    """Operating range per set; containment of the loop in the bounding structure and its distance from
    the branch that sign(v) selects, for the simulated and the measured output."""
    fitted = run.fitted
    for name, sr in run.sets.items():
        ds = bundle.validation[name]
        idx = _subsample(len(ds), int(analysis.get("path_points", 150)))
        sr.operating_range = float(np.mean(operating_range(fitted, ds.input_matrix[idx])))
    eq = run.equilibria
    if eq is not None and eq.path_set in run.sets:
        lo, hi = eq.path.envelope()
        sim = run.sets[eq.path_set].simulation.y[eq.path_index]
        sr = run.sets[eq.path_set]
        sr.containment = containment(sim, lo, hi, tol=1e-6)
        ds = bundle.validation[eq.path_set]
        phi = ds.inputs[eq.path.phi_input][eq.path_index]
        sr.branch_distance = branch_distance(sim, eq.path, phi)
        sr.measured_branch_distance = branch_distance(ds.output[eq.path_index], eq.path, phi)


def run_pipeline(name: str, target: str, pipeline: Any, bundle: DataBundle, cfg: Mapping[str, Any]) -> PipelineRun:
    run = PipelineRun(name, target)
    if isinstance(pipeline, Exception):
        run.status, run.error = "failed", f"config: {pipeline}"
        return run
    analysis = cfg.get("analysis") or {}
    timeout = float(cfg.get("pipeline_timeout_s", 0) or 0)
    try:
        with time_limit(timeout, f"pipeline {name!r}"):
            t0 = time.perf_counter()
            run.fitted = pipeline.fit(bundle.identification)
            run.fit_seconds = time.perf_counter() - t0
            run.description = run.fitted.describe()
            bound = divergence_bound(bundle, analysis)
            for set_name, ds in bundle.validation.items():
                run.sets[set_name] = evaluate(run.fitted, ds, analysis, bound)
            if analysis.get("equilibria", True):
                try:
                    run.equilibria = analyse_equilibria(run.fitted, bundle, analysis)
                    analyse_sets(run, bundle, analysis)
                except (ValueError, ArithmeticError) as exc:
                    run.analysis_error = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - one pipeline's failure is data, not a crash
        run.status = "timeout" if isinstance(exc, PipelineTimeout) else "failed"
        run.error = f"{type(exc).__name__}: {exc}"
        run.traceback = traceback.format_exc()
        log.error("pipeline %s failed: %s", name, run.error)
    return run


# -- outputs -------------------------------------------------------------------------

def write_models(runs: Mapping[str, PipelineRun], out: Path) -> dict[str, str]:
    files = {}
    for name, r in runs.items():
        if r.fitted is None:
            continue
        path = out / "models" / f"{name}.json"
        doc = r.fitted.to_dict()
        save = getattr(r.fitted, "save", None)
        if callable(save):  # models with tensors (RBF) write their own state next to the JSON
            with tempfile.TemporaryDirectory(dir=out) as tmp:
                written = save(Path(tmp) / name)
                for w in written:
                    w = Path(w)
                    dest = out / "models" / w.name
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(w, dest)
                    files[f"models/{w.name}"] = str(dest)
            continue
        atomic_write(path, json.dumps(doc, indent=2, default=json_safe))
        files[f"models/{name}.json"] = str(path)
    return files


def run(cfg: DictConfig | Mapping[str, Any], output_dir: str | os.PathLike[str] | None = None) -> Report:
    """Run the comparison described by ``cfg`` (the composed ``conf/compare.yaml``)."""
    plain = _plain(cfg)
    plain = {k: v for k, v in plain.items() if k != "hydra"}
    out = Path(output_dir or plain.get("output_dir") or _hydra_output_dir() or "outputs/run")
    out.mkdir(parents=True, exist_ok=True)
    run_id = f"{config_hash(plain)}-s{plain.get('seed', 0)}"
    env = environment()
    runs: dict[str, PipelineRun] = {}
    bundle: DataBundle | None = None
    error = None
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=int(plain.get("blas_threads", 1) or 1)):  # BLAS and OpenMP (torch)
        try:
            pipelines = build_pipelines(plain)
            bundle = build_data(plain)
        except ConfigError as exc:
            error = str(exc)
            log.error("%s", error)
            pipelines = []
        for name, target, pipe in pipelines:
            log.info("fitting %s", name)
            runs[name] = run_pipeline(name, target, pipe, bundle, plain)
    summary = make_summary(plain, bundle, runs, run_id, env, error)
    md = summary_markdown(summary)
    report = Report(plain, bundle, runs, summary, md, out, run_id, failed=summary["status"] != "ok", error=error)
    report.files.update(write_models(runs, out))
    tracking = plain.get("tracking") or {}
    summary["recording_seconds"] = None
    if tracking.get("enabled", False) and bundle is not None:
        from workbench.tracking import write_recording

        t0 = time.perf_counter()
        try:
            path = write_recording(report, out / tracking.get("recording", "recording.rrd"), tracking)
            report.files["recording"] = str(path)
        except Exception as exc:  # noqa: BLE001 - a logging failure must not lose the results
            summary["recording_error"] = f"{type(exc).__name__}: {exc}"
            log.error("recording failed: %s", summary["recording_error"])
        summary["recording_seconds"] = time.perf_counter() - t0
    atomic_write(out / "summary.md", md)
    atomic_write(out / "summary.json", json.dumps(summary, indent=2, sort_keys=False))
    report.files["summary.json"] = str(out / "summary.json")
    report.files["summary.md"] = str(out / "summary.md")
    return report


def _hydra_output_dir() -> str | None:
    try:
        from hydra.core.hydra_config import HydraConfig

        return HydraConfig.get().runtime.output_dir if HydraConfig.initialized() else None
    except Exception:  # noqa: BLE001
        return None
