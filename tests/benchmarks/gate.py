#!/usr/bin/env python
"""Regression gate for the benchmarks: compare a pytest-benchmark JSON with the committed baseline.

Usage::

    python tests/benchmarks/gate.py RESULTS.json [BASELINE.json] [--remeasure 2] [--pytest-args "..."]
    python tests/benchmarks/gate.py --refresh RESULTS.json [BASELINE.json]

``RESULTS.json`` is what ``pytest tests/benchmarks -m bench --benchmark-json=RESULTS.json``
writes; ``bash .ci/bench`` does both steps, and ``bash .ci/bench --refresh``
re-measures everything and rewrites the baseline (the one command to run after an
intended change, on the CI machine kind; then commit ``tests/benchmarks/baseline.json``).

What is compared (``extra_info`` keys of each benchmark, matched by its full
name, the pytest node id). Absolute times are never gated -- machines differ:

=============  ============================  ========================================
prefix         kind                          fails when (baseline b, current c)
=============  ============================  ========================================
``ratio_to_``  timing, lower is better       c > b * (1 + tol), tol = 0.5
``speedup_``   timing, higher is better      c < b / (1 + tol)
``rrse_``      accuracy (deterministic)      c > b * (1 + acc_tol) + 1e-12, acc_tol =
                                             1e-6 (float64 results); 1e-4 for the
                                             metrics a benchmark lists in
                                             ``float32_metrics`` (torch float32:
                                             identical on one CPU, ~1e-6 apart on
                                             another); or b finite and c not
``diverged_``  accuracy flag                 b False and c True
``bytes_per_`` memory (tracemalloc), lower   c > b * (1 + mem_tol), mem_tol = 0.25
=============  ============================  ========================================

(``diverged_at_*`` is information.) Timing ratios are measured interleaved with
their references and taken from the minimum rounds (``benchtools.py``), so load
on the machine mostly cancels; what is left is handled by **re-measuring**: a
benchmark whose timing metric looks regressed is run again (``pytest NODEID``,
up to ``--remeasure`` more times, default 2) and each timing metric keeps its
best value over all runs. Only a metric that stays regressed fails. Accuracy,
flags and memory are deterministic and are not re-measured.

Missing and skipped: a benchmark or metric in the baseline but not in the
results is ``MISSING`` and fails -- unless the baseline lists the benchmark under
``"optional"`` with the modules it ``requires`` and one of them cannot be
imported here: then it is ``SKIPPED`` (named, with the reason), e.g. the
SysIdentPy peer without the ``bench`` extra. New benchmarks / metrics are
reported as ``NEW`` and pass; a run that compares nothing at all fails.

Exit status: 0 passed, 1 regression, missing metric or nothing compared, 2
unusable input (results or baseline file missing or not a benchmark JSON).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.util
import json
import math
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
DEFAULT_BASELINE = HERE / "baseline.json"
BASELINE_SCHEMA = "workbench.bench-baseline/2"
OLD_SCHEMAS = ("workbench.bench-baseline/1",)
#: prefix -> (kind, direction): direction +1 higher is better, -1 lower is better, 0 flag
METRIC_KINDS: dict[str, tuple[str, int]] = {
    "ratio_to_": ("timing", -1),
    "speedup_": ("timing", +1),
    "rrse_": ("accuracy", -1),
    "diverged_": ("flag", 0),
    "bytes_per_": ("memory", -1),
}
INFO_KEYS = (
    "min_s",
    "cpu_min_s",
    "median_s",
    "meets_target",
    "target_s",
    "us_per_sample",
    "import_s",
    "epoch_cpu_s",
    "float32_metrics",
)
#: benchmarks that may be absent when their optional packages are (kept by --refresh)
DEFAULT_OPTIONAL = {
    "tests/benchmarks/test_bench_peer.py::test_bench_sysidentpy_frols": {
        "requires": ["sysidentpy"],
        "reason": "the SysIdentPy peer needs the `bench` extra",
    },
}
ACCURACY_ATOL = 1e-12


def metric_kind(key: str) -> tuple[str, int] | None:
    """(kind, direction) of a gated ``extra_info`` key, None for information."""
    if key.startswith("diverged_at_"):
        return None
    for prefix, kd in METRIC_KINDS.items():
        if key.startswith(prefix):
            return kd
    return None


@dataclass(frozen=True)
class Tolerances:
    timing: float = 0.5
    accuracy: float = 1e-6
    memory: float = 0.25
    #: relative tolerance of float32 (torch) accuracy: training in float32 on another CPU (other SIMD
    #: kernels, other summation order) moves an RRSE by ~1e-6 relative (1.4e-6 seen); 1e-4 is 70 times
    #: that, and a real change of the model (a per cent) is 100 times larger still
    accuracy_float32: float = 1e-4

    def __post_init__(self) -> None:
        for name in ("timing", "accuracy", "memory", "accuracy_float32"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"tolerance {name}={v!r} must be a finite number >= 0")


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or v is None:
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str) and v.lower() in ("inf", "infinity", "nan", "-inf"):
        return float(v)
    return None


def load_results(path: Path) -> dict[str, dict[str, Any]]:
    """fullname -> {"metrics": gated extra_info, "info": a few informational values} of a JSON.

    Accepts a pytest-benchmark JSON (``benchmarks`` list) or a baseline written by ``--refresh``.
    """
    data = json.loads(Path(path).read_text())
    if isinstance(data, dict) and data.get("schema") in (BASELINE_SCHEMA, *OLD_SCHEMAS):
        return data["benchmarks"]
    if not isinstance(data, dict) or not isinstance(data.get("benchmarks"), list):
        raise ValueError(f"{path}: not a pytest-benchmark JSON (no 'benchmarks' list)")
    out: dict[str, dict[str, Any]] = {}
    for b in data["benchmarks"]:
        extra = b.get("extra_info") or {}
        metrics = {k: v for k, v in extra.items() if metric_kind(k) is not None}
        info = {k: extra[k] for k in INFO_KEYS if k in extra}
        stats = b.get("stats") or {}
        if "median" in stats:
            info.setdefault("median_s", stats["median"])
        out[b.get("fullname") or b["name"]] = {"metrics": metrics, "info": info}
    return out


def load_optional(path: Path) -> dict[str, dict[str, Any]]:
    data = json.loads(Path(path).read_text())
    opt = data.get("optional", {}) if isinstance(data, dict) else {}
    if not isinstance(opt, dict):
        raise ValueError(f"{path}: 'optional' must map benchmark names to {{'requires': [...], 'reason': ...}}")
    return opt


def skip_reason(spec: Mapping[str, Any] | None) -> str | None:
    """Why an optional benchmark may be absent here (a required module is not importable), else None."""
    if not spec:
        return None
    missing = [m for m in spec.get("requires", []) if importlib.util.find_spec(m) is None]
    if not missing:
        return None
    return f"{', '.join(missing)} not installed ({spec.get('reason', 'optional')})"


def compare_metric(key: str, base: Any, cur: Any, tol: Tolerances, float32: bool = False) -> tuple[str, str]:
    """(status, limit text) of one metric; status is OK, IMPROVED, REGRESSED or SKIP. ``float32``: an
    accuracy computed in float32 (held to ``tol.accuracy_float32``)."""
    kd = metric_kind(key)
    if kd is None:
        return "SKIP", "not gated"
    kind, direction = kd
    if kind == "flag":
        b, c = bool(base), bool(cur)
        if not b and c:
            return "REGRESSED", "must stay stable"
        return ("IMPROVED" if b and not c else "OK"), "stable" if not b else "-"
    b, c = _num(base), _num(cur)
    if b is None or c is None or math.isnan(b):
        return "SKIP", "not numeric"
    if kind == "accuracy":
        if not math.isfinite(b):
            return ("IMPROVED" if math.isfinite(c) else "OK"), "-"
        rel = tol.accuracy_float32 if float32 else tol.accuracy
        limit = b * (1.0 + rel) + ACCURACY_ATOL
        if math.isnan(c) or c > limit:
            return "REGRESSED", "diverged" if not math.isfinite(c) else f"<= {limit:.10g}"
        return ("IMPROVED" if c < b * (1.0 - rel) - ACCURACY_ATOL else "OK"), f"<= {limit:.10g}"
    t = tol.timing if kind == "timing" else tol.memory
    if direction > 0:
        limit = b / (1.0 + t)
        if math.isnan(c) or c < limit:
            return "REGRESSED", f">= {limit:.4g}"
        return ("IMPROVED" if c > b * (1.0 + t) else "OK"), f">= {limit:.4g}"
    if not math.isfinite(b):
        return ("IMPROVED" if math.isfinite(c) else "OK"), "-"
    limit = b * (1.0 + t)
    if math.isnan(c) or c > limit:
        return "REGRESSED", f"<= {limit:.4g}"
    return ("IMPROVED" if c < b / (1.0 + t) else "OK"), f"<= {limit:.4g}"


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return str(v)
    n = _num(v)
    return f"{n:.4g}" if n is not None else ("-" if v is None else str(v))


def _short(name: str) -> str:
    return name.split("tests/benchmarks/", 1)[-1]


@dataclass
class Row:
    benchmark: str
    metric: str
    baseline: Any
    current: Any
    status: str
    limit: str = "-"
    note: str = ""

    def cells(self) -> list[str]:
        bn, cn = _num(self.baseline), _num(self.current)
        change = (
            f"{100.0 * (cn / bn - 1.0):+.0f}%"
            if bn not in (None, 0.0) and cn is not None and math.isfinite(bn) and math.isfinite(cn)
            else "-"
        )
        return [
            _short(self.benchmark),
            self.metric,
            _fmt(self.baseline),
            _fmt(self.current),
            change,
            self.limit,
            self.status + (f" ({self.note})" if self.note else ""),
        ]


@dataclass
class GateResult:
    rows: list[Row]
    remeasured: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def count(self, *status: str) -> int:
        return sum(r.status in status for r in self.rows)

    @property
    def failures(self) -> list[Row]:
        return [r for r in self.rows if r.status in ("REGRESSED", "MISSING")]

    @property
    def compared(self) -> int:
        return self.count("OK", "IMPROVED", "REGRESSED")

    @property
    def passed(self) -> bool:
        return not self.failures and self.compared > 0


def compare(
    results: Mapping[str, Any], baseline: Mapping[str, Any], tol: Tolerances, optional: Mapping[str, Any] | None = None
) -> list[Row]:
    """One row per (benchmark, metric) of the union of both; see the module docstring for the statuses."""
    optional = optional or {}
    rows: list[Row] = []
    for name in sorted(set(baseline) | set(results)):
        b, c = baseline.get(name), results.get(name)
        if b is None:
            rows += [Row(name, k, None, v, "NEW") for k, v in sorted(c["metrics"].items())]
            continue
        if c is None:
            why = skip_reason(optional.get(name))
            if why is not None:
                rows.append(Row(name, "*", None, None, "SKIPPED", note=why))
            else:
                extra = " (listed as optional, but its requirements are installed)" if name in optional else ""
                rows.append(Row(name, "*", None, None, "MISSING", note="benchmark did not run" + extra))
            continue
        f32 = set((c.get("info") or {}).get("float32_metrics") or ()) | set(
            (b.get("info") or {}).get("float32_metrics") or ()
        )
        for k in sorted(set(b["metrics"]) | set(c["metrics"])):
            if k not in c["metrics"]:
                rows.append(Row(name, k, b["metrics"][k], None, "MISSING", note="metric not reported"))
            elif k not in b["metrics"]:
                rows.append(Row(name, k, None, c["metrics"][k], "NEW"))
            else:
                status, limit = compare_metric(k, b["metrics"][k], c["metrics"][k], tol, k in f32)
                rows.append(Row(name, k, b["metrics"][k], c["metrics"][k], status, limit))
    return rows


def _timing_suspects(rows: list[Row]) -> set[str]:
    return {r.benchmark for r in rows if r.status == "REGRESSED" and (metric_kind(r.metric) or ("",))[0] == "timing"}


def _keep_best(current: dict[str, Any], fresh: dict[str, Any]) -> None:
    """Timing metrics of ``current`` <- the better of current and fresh (min of ratio_to_, max of speedup_)."""
    for k, v in fresh.items():
        kd = metric_kind(k)
        if kd is None or kd[0] != "timing" or k not in current:
            continue
        a, b = _num(current[k]), _num(v)
        if a is None or b is None or math.isnan(b):
            continue
        if math.isnan(a) or (b < a if kd[1] < 0 else b > a):
            current[k] = v


Runner = Callable[[list[str]], Mapping[str, Any]]


def gate(
    results: dict[str, Any],
    baseline: Mapping[str, Any],
    tol: Tolerances,
    *,
    optional: Mapping[str, Any] | None = None,
    remeasure: int = 2,
    runner: Runner | None = None,
    log: Callable[[str], None] = print,
) -> GateResult:
    """Compare; re-run benchmarks whose timing looks regressed (``runner(node_ids) -> results``) and keep the best.

    ``results`` is updated in place with the best timing values.
    """
    rows = compare(results, baseline, tol, optional)
    history: dict[str, list[dict[str, Any]]] = {}
    for attempt in range(1, remeasure + 1):
        suspects = sorted(_timing_suspects(rows))
        if not suspects or runner is None:
            break
        log(
            f"gate: re-measuring {len(suspects)} benchmark(s) that look slower (attempt {attempt} of {remeasure}): "
            + ", ".join(_short(s) for s in suspects)
        )
        fresh = runner(suspects)
        for name in suspects:
            got = fresh.get(name)
            history.setdefault(name, []).append(dict(got["metrics"]) if got else {})
            if got:
                _keep_best(results[name]["metrics"], got["metrics"])
        rows = compare(results, baseline, tol, optional)
    for r in rows:
        if r.benchmark in history and (metric_kind(r.metric) or ("",))[0] == "timing":
            seen = [h.get(r.metric) for h in history[r.benchmark]]
            r.note = f"best of {1 + len(seen)} runs; re-runs: {', '.join(_fmt(v) for v in seen)}"
    return GateResult(rows, history)


def pytest_runner(pytest_args: list[str], timeout: float, python: str = sys.executable) -> Runner:
    """Runner that re-runs node ids with ``python -m pytest NODE... --benchmark-json=tmp`` from the repo root."""

    def run(node_ids: list[str]) -> Mapping[str, Any]:
        with tempfile.TemporaryDirectory(prefix="bench-remeasure-") as tmp:
            out = Path(tmp) / "remeasure.json"
            cmd = [
                python,
                "-m",
                "pytest",
                *node_ids,
                "-m",
                "bench",
                "-p",
                "no:cacheprovider",
                "-q",
                "--benchmark-json",
                str(out),
                *pytest_args,
            ]
            try:
                proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout, check=False)
            except subprocess.TimeoutExpired:
                print(f"gate: re-measurement timed out after {timeout:g} s", file=sys.stderr)
                return {}
            if proc.returncode != 0:
                print(
                    f"gate: re-measurement exited {proc.returncode}:\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}",
                    file=sys.stderr,
                )
            return load_results(out) if out.is_file() else {}

    return run


def print_table(rows: list[Row]) -> None:
    head = ["benchmark", "metric", "baseline", "current", "change", "limit", "status"]
    cells = [r.cells() for r in rows]
    widths = [max(len(c[i]) for c in [head, *cells]) for i in range(len(head) - 1)]
    for c in [head, ["-" * w for w in widths] + ["-" * 6], *cells]:
        print("  ".join(f"{v:<{w}}" for v, w in zip(c, widths)) + "  " + c[-1])


def refresh(results_path: Path, baseline_path: Path) -> int:
    """Write ``results_path`` as the baseline, keeping the old baseline's ``optional`` list (or the default one)."""
    data = json.loads(results_path.read_text())
    results = load_results(results_path)
    if not results:
        print(f"gate: {results_path} holds no benchmarks; baseline not written", file=sys.stderr)
        return 2
    optional = dict(DEFAULT_OPTIONAL)
    if baseline_path.is_file():
        optional.update(load_optional(baseline_path))
    absent = sorted(n for n in optional if n not in results)
    if absent:
        print(
            "gate: WARNING optional benchmark(s) absent from the results, not in the new baseline: "
            + ", ".join(absent),
            file=sys.stderr,
        )
    doc = {
        "schema": BASELINE_SCHEMA,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "source": str(results_path),
        "command": "bash .ci/bench --refresh",
        "optional": optional,
        "machine_info": {
            k: data.get("machine_info", {}).get(k)
            for k in ("node", "processor", "machine", "python_version", "cpu", "workbench_versions", "blas_threads")
        },
        "commit_info": {k: data.get("commit_info", {}).get(k) for k in ("id", "branch", "dirty")},
        "benchmarks": results,
    }
    baseline_path.write_text(json.dumps(doc, indent=1, sort_keys=True, default=str) + "\n")
    print(f"gate: wrote baseline {baseline_path} ({len(results)} benchmarks)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", type=Path, help="pytest-benchmark JSON of this run")
    ap.add_argument("baseline", type=Path, nargs="?", default=DEFAULT_BASELINE)
    ap.add_argument("--tolerance", type=float, default=0.5, help="timing: allowed relative regression (0.5)")
    ap.add_argument("--accuracy-tolerance", type=float, default=1e-6, help="rrse_*: allowed relative growth (1e-6)")
    ap.add_argument(
        "--float32-tolerance", type=float, default=1e-4, help="rrse_* listed in float32_metrics: relative growth (1e-4)"
    )
    ap.add_argument("--memory-tolerance", type=float, default=0.25, help="bytes_per_*: allowed relative growth")
    ap.add_argument("--remeasure", type=int, default=2, help="re-runs of a benchmark whose timing looks regressed")
    ap.add_argument("--remeasure-timeout", type=float, default=600.0, help="seconds per re-run (600)")
    ap.add_argument("--pytest-args", default="", help="extra pytest arguments of a re-run (e.g. rounds), one string")
    ap.add_argument("--refresh", action="store_true", help="write RESULTS as the new baseline and exit")
    args = ap.parse_args(argv)
    if args.remeasure < 0:
        ap.error(f"--remeasure must be >= 0, got {args.remeasure}")
    try:
        tol = Tolerances(args.tolerance, args.accuracy_tolerance, args.memory_tolerance, args.float32_tolerance)
    except ValueError as exc:
        ap.error(str(exc))
    if not args.results.is_file():
        print(f"gate: ERROR results file {args.results} not found (did the benchmark run crash?)", file=sys.stderr)
        return 2
    if args.refresh:
        return refresh(args.results, args.baseline)
    if not args.baseline.is_file():
        print(
            f"gate: ERROR no baseline at {args.baseline}; nothing compared. Create it with: bash .ci/bench --refresh",
            file=sys.stderr,
        )
        return 2
    try:
        results = load_results(args.results)
        baseline = load_results(args.baseline)
        optional = load_optional(args.baseline)
    except (ValueError, KeyError, json.JSONDecodeError) as exc:
        print(f"gate: ERROR {exc}", file=sys.stderr)
        return 2
    runner = pytest_runner(shlex.split(args.pytest_args), args.remeasure_timeout)
    res = gate(results, baseline, tol, optional=optional, remeasure=args.remeasure, runner=runner)
    print(
        f"benchmark gate: {args.results} vs {args.baseline} (timing tolerance {100 * tol.timing:.0f} %, "
        f"accuracy {tol.accuracy:g} relative, memory {100 * tol.memory:.0f} %)"
    )
    print_table(res.rows)
    n_ok = res.count("OK", "IMPROVED")
    print(
        f"gate: {n_ok} ok, {res.count('REGRESSED')} regressed, {res.count('MISSING')} missing, "
        f"{res.count('SKIPPED')} skipped, {res.count('NEW')} new"
    )
    for r in res.rows:
        if r.status == "SKIPPED":
            print(f"gate: SKIPPED {_short(r.benchmark)}: {r.note}")
    if res.count("IMPROVED") and any(
        metric_kind(r.metric) and metric_kind(r.metric)[0] == "accuracy" for r in res.rows if r.status == "IMPROVED"
    ):
        print("gate: note: an accuracy metric changed (improved); refresh the baseline if intended")
    if not res.passed:
        for r in res.failures:
            print(
                f"gate: {r.status} {_short(r.benchmark)} {r.metric}: baseline {_fmt(r.baseline)}, "
                f"now {_fmt(r.current)} (limit {r.limit}){' - ' + r.note if r.note else ''}"
            )
        if res.compared == 0:
            print("gate: FAILED: nothing was compared with the baseline")
        else:
            print(f"gate: FAILED: {res.count('REGRESSED')} regressed, {res.count('MISSING')} missing")
        return 1
    print("gate: PASSED")
    return 0


if __name__ == "__main__":
    sys.exit(main())
