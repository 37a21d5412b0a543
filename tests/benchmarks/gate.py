#!/usr/bin/env python
"""Regression gate for the benchmarks: compare a pytest-benchmark JSON with the committed baseline.

Usage::

    python tests/benchmarks/gate.py RESULTS.json [BASELINE.json] [--tolerance 0.5]
    python tests/benchmarks/gate.py --refresh RESULTS.json [BASELINE.json]

``RESULTS.json`` is what ``pytest tests/benchmarks -m bench --benchmark-json=RESULTS.json``
writes (``bash .ci/bench`` does both steps). ``BASELINE.json`` defaults to
``tests/benchmarks/baseline.json``.

Refreshing the baseline (after an intended change, on the CI machine kind)::

    bash .ci/bench                                   # writes .benchmarks/ci/bench.json
    python tests/benchmarks/gate.py --refresh .benchmarks/ci/bench.json
    git add tests/benchmarks/baseline.json && git commit -m "Refresh benchmark baseline"

What is compared (``extra_info`` keys of each benchmark, matched by its full name;
see ``conftest.py``). Absolute times are never gated -- machines differ -- only
the ratios to the in-run reference and the accuracy:

- ``ratio_to_*`` (lower is better): regression when current > baseline * (1 + tol);
- ``speedup_*`` (higher is better): regression when current < baseline / (1 + tol);
- ``rrse_*`` (lower is better): regression when current > baseline * (1 + tol), or when
  the baseline is finite and the current value is not (the free run diverged);
- ``diverged_*``: regression when the baseline is False and the current True.

``tol`` is 0.5 (50 %) by default. A benchmark or metric in the baseline but not
in the results is reported (``MISSING``) but does not fail: pytest's own exit
status reports tests that failed or errored. New ones are reported as ``NEW``.

Exit status: 0 no regression (also when the baseline file is missing: a warning
is printed and CI's outcome is the tests'), 1 regression, 2 unusable input
(results file missing or not a benchmark JSON). This script deliberately does not
use ``pytest-benchmark compare``: its exit codes do not distinguish a regression
from a missing baseline.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
DEFAULT_BASELINE = HERE / "baseline.json"
BASELINE_SCHEMA = "workbench.bench-baseline/1"
GATED_PREFIXES = ("ratio_to_", "speedup_", "rrse_", "diverged_")
INFO_KEYS = ("median_s", "reference_s", "meets_target", "n_parameters", "target_s", "target_us_per_sample",
             "us_per_sample")


def _is_gated(key: str) -> bool:
    return key.startswith(GATED_PREFIXES) and not key.startswith("diverged_at_")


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
    data = json.loads(path.read_text())
    if isinstance(data, dict) and data.get("schema") == BASELINE_SCHEMA:
        return data["benchmarks"]
    if not isinstance(data, dict) or not isinstance(data.get("benchmarks"), list):
        raise ValueError(f"{path}: not a pytest-benchmark JSON (no 'benchmarks' list)")
    out: dict[str, dict[str, Any]] = {}
    for b in data["benchmarks"]:
        extra = b.get("extra_info") or {}
        metrics = {k: v for k, v in extra.items() if _is_gated(k)}
        info = {k: extra[k] for k in INFO_KEYS if k in extra}
        stats = b.get("stats") or {}
        if "median" in stats:
            info.setdefault("median_s", stats["median"])
        out[b.get("fullname") or b["name"]] = {"metrics": metrics, "info": info}
    return out


def compare_metric(key: str, base: Any, cur: Any, tol: float) -> tuple[str, str]:
    """(status, limit text) of one metric; status is OK, REGRESSED, IMPROVED or SKIP."""
    if key.startswith("diverged_"):
        b, c = bool(base), bool(cur)
        if not b and c:
            return "REGRESSED", "must stay stable"
        return ("IMPROVED" if b and not c else "OK"), "stable" if not b else "-"
    b, c = _num(base), _num(cur)
    if b is None or c is None or math.isnan(b):
        return "SKIP", "not numeric"
    if key.startswith("speedup_"):
        limit = b / (1.0 + tol)
        if math.isnan(c) or c < limit:
            return "REGRESSED", f">= {limit:.4g}"
        return ("IMPROVED" if c > b * (1.0 + tol) else "OK"), f">= {limit:.4g}"
    # ratio_to_* and rrse_*: lower is better
    if not math.isfinite(b):
        return ("IMPROVED" if math.isfinite(c) else "OK"), "-"
    limit = b * (1.0 + tol)
    if math.isnan(c) or c > limit:
        why = "diverged" if key.startswith("rrse_") and not math.isfinite(c) else f"<= {limit:.4g}"
        return "REGRESSED", why
    return ("IMPROVED" if c < b / (1.0 + tol) else "OK"), f"<= {limit:.4g}"


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return str(v)
    n = _num(v)
    return f"{n:.4g}" if n is not None else ("-" if v is None else str(v))


def _short(name: str) -> str:
    return name.split("tests/benchmarks/", 1)[-1]


def gate(results: dict, baseline: dict, tol: float) -> tuple[list[list[str]], int]:
    rows: list[list[str]] = []
    regressions = 0
    for name in sorted(set(baseline) | set(results)):
        b = baseline.get(name)
        c = results.get(name)
        if b is None:
            for k, v in sorted(c["metrics"].items()):
                rows.append([_short(name), k, "-", _fmt(v), "-", "-", "NEW"])
            continue
        if c is None:
            rows.append([_short(name), "*", "-", "-", "-", "-", "MISSING"])
            continue
        for k in sorted(set(b["metrics"]) | set(c["metrics"])):
            if k not in c["metrics"]:
                rows.append([_short(name), k, _fmt(b["metrics"][k]), "-", "-", "-", "MISSING"])
                continue
            if k not in b["metrics"]:
                rows.append([_short(name), k, "-", _fmt(c["metrics"][k]), "-", "-", "NEW"])
                continue
            bv, cv = b["metrics"][k], c["metrics"][k]
            status, limit = compare_metric(k, bv, cv, tol)
            bn, cn = _num(bv), _num(cv)
            change = (f"{100.0 * (cn / bn - 1.0):+.0f}%" if bn not in (None, 0.0) and cn is not None
                      and math.isfinite(bn) and math.isfinite(cn) else "-")
            rows.append([_short(name), k, _fmt(bv), _fmt(cv), change, limit, status])
            regressions += status == "REGRESSED"
    return rows, regressions


def print_table(rows: list[list[str]]) -> None:
    head = ["benchmark", "metric", "baseline", "current", "change", "limit", "status"]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    line = "  ".join("{:<%d}" % w for w in widths)
    print(line.format(*head))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print(line.format(*r))


def refresh(results_path: Path, baseline_path: Path) -> int:
    data = json.loads(results_path.read_text())
    results = load_results(results_path)
    if not results:
        print(f"gate: {results_path} holds no benchmarks; baseline not written", file=sys.stderr)
        return 2
    doc = {
        "schema": BASELINE_SCHEMA,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "source": str(results_path),
        "machine_info": {k: data.get("machine_info", {}).get(k) for k in
                         ("node", "processor", "machine", "python_version", "cpu", "workbench_versions",
                          "blas_threads")},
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
    ap.add_argument("--tolerance", type=float, default=0.5, help="allowed relative regression (default 0.5)")
    ap.add_argument("--refresh", action="store_true", help="write RESULTS as the new baseline and exit")
    args = ap.parse_args(argv)
    if not args.results.is_file():
        print(f"gate: ERROR results file {args.results} not found (did the benchmark run crash?)", file=sys.stderr)
        return 2
    if args.refresh:
        return refresh(args.results, args.baseline)
    try:
        results = load_results(args.results)
    except (ValueError, json.JSONDecodeError) as exc:
        print(f"gate: ERROR {exc}", file=sys.stderr)
        return 2
    if not args.baseline.is_file():
        print(f"gate: WARNING no baseline at {args.baseline}; nothing compared (exit 0). "
              f"Create it with: python {Path(__file__).as_posix()} --refresh {args.results}")
        return 0
    try:
        baseline = load_results(args.baseline)
    except (ValueError, json.JSONDecodeError) as exc:
        print(f"gate: ERROR baseline {args.baseline}: {exc}", file=sys.stderr)
        return 2
    rows, regressions = gate(results, baseline, args.tolerance)
    print(f"benchmark gate: {args.results} vs {args.baseline} (tolerance {100 * args.tolerance:.0f} %)")
    print_table(rows)
    n_ok = sum(r[-1] in ("OK", "IMPROVED") for r in rows)
    missing = sum(r[-1] == "MISSING" for r in rows)
    print(f"gate: {n_ok} ok, {regressions} regressed, {missing} missing, "
          f"{sum(r[-1] == 'NEW' for r in rows)} new")
    if regressions:
        for r in rows:
            if r[-1] == "REGRESSED":
                print(f"gate: REGRESSED {r[0]} {r[1]}: baseline {r[2]}, now {r[3]} (limit {r[5]})")
        print(f"gate: FAILED: {regressions} metric(s) regressed by more than {100 * args.tolerance:.0f} %")
        return 1
    print("gate: PASSED")
    return 0


if __name__ == "__main__":
    sys.exit(main())
