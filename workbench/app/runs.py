"""``python experiments/runs.py`` / ``python -m workbench.app.runs``: find and compare runs across days.

Commands (the index: ``--index PATH``, else ``$WORKBENCH_RUN_INDEX``, else ``outputs/runs.sqlite``):

- ``list [--where KEY OP VALUE]... [--sort [-]KEY]... [--columns K,K,...] [--format table|csv|json]``
- ``show RUN [--format md|json]``
- ``compare RUN RUN... [--format md|csv|json] [--recording PATH]``: the tables of a sweep's ``sweep.md``
  with the keys that tell the runs apart as columns (``runquery.varying_keys``); a sweep directory stands for
  its jobs; ``--recording``: one comparison ``.rrd`` (the sweep views)
- ``prune [--failed] [--missing] [--older-than DAYS] [--where ...] [--yes]``: a dry run unless ``--yes``
- ``index [--rebuild] [--root DIR]...``

A RUN is an index ``ref``, a run directory, a summary's ``run_id``, a unique prefix of a ref or run id, or
a unique tail of a run directory (``2026-12-02/11-30-00-bbbb``).
Exit 2 with one line naming the offending key, filter, run or file on bad input.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import re
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from workbench.core.io import json_safe
from workbench.runs.comparison import comparison_table, runs_markdown
from workbench.runs.index import RunIndex, default_roots, find_run_dirs, index_location, open_index
from workbench.runs.records import SUMMARY, flatten, run_ref, sweep_job_dirs
from workbench.runs.runquery import Keys, default_columns, select, sort_rows, table_rows, text_of
from workbench.runs.sweep import DEFAULT_METRICS, aggregate, to_csv, to_markdown

TITLE = "# Comparison of {n} runs"


# -- finding runs -------------------------------------------------------------------------


def find_run(idx: RunIndex, rows: Sequence[Mapping[str, Any]], what: str) -> Mapping[str, Any]:
    """The row ``what`` names (see the module docstring); a run directory not yet indexed is recorded.
    ValueError naming ``what`` when no run or several match, or when it is empty (every ref starts with '')."""
    if not what.strip().strip("/"):
        raise ValueError(f"run {what!r} names no run: give a ref, a run id or a run directory (see `runs list`)")
    p = Path(what)
    if (p / SUMMARY).is_file():
        ref = run_ref(p)
        hit = [r for r in rows if r["ref"] == ref]
        if hit:
            return hit[0]
        idx.record(p)
        return next(r for r in idx.rows() if r["ref"] == ref)
    for exact in ("ref", "run_id"):
        hit = [r for r in rows if r[exact] == what]
        if len(hit) == 1:
            return hit[0]
        if len(hit) > 1:
            raise ValueError(f"run {what!r} is ambiguous: {len(hit)} runs have this {exact} (refs {_refs(hit)})")
    hit = [r for r in rows if r["ref"].startswith(what) or (r["run_id"] or "").startswith(what)]
    hit = hit or [r for r in rows if f"/{what.strip('/')}/" in r["path"] + "/"]  # a tail of its directory
    if len(hit) == 1:
        return hit[0]
    if hit:
        raise ValueError(f"run {what!r} is ambiguous: it matches {len(hit)} runs (refs {_refs(hit)})")
    raise ValueError(f"no run {what!r} in the run index {idx.path} ({len(rows)} runs; see `runs list`)")


def _refs(rows: Sequence[Mapping[str, Any]]) -> str:
    return ", ".join(r["ref"] for r in rows[:8]) + (", ..." if len(rows) > 8 else "")


# -- rendering ----------------------------------------------------------------------------


def _cell(v: Any, column: str = "") -> str:
    if column in ("commit", "git_commit") and isinstance(v, str):
        return v[:10]
    if v is None:
        return "—"
    if isinstance(v, float):
        return format(v, ".4g")
    return text_of(v)


def text_table(records: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """A terminal table: a header, a rule, one line per record, columns padded to their widest cell."""
    cells = [[_cell(r.get(c), c) for c in columns] for r in records]
    widths = [max([len(c), *(len(row[i]) for row in cells)]) for i, c in enumerate(columns)]
    line = lambda vals: "  ".join(v.ljust(w) for v, w in zip(vals, widths)).rstrip()
    return "\n".join([line(columns), line(["-" * w for w in widths]), *(line(row) for row in cells)]) + "\n"


def csv_table(records: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """CSV text: a header of ``columns``, one line per record; None is an empty cell, a float its ``repr``
    (every digit), anything else its text."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in records:
        w.writerow(
            [
                "" if r.get(c) is None else (text_of(r[c]) if not isinstance(r[c], float) else repr(r[c]))
                for c in columns
            ]
        )
    return buf.getvalue()


def _json(obj: Any) -> str:
    """Strict JSON (a non-finite number is null, as in ``summary.json``)."""
    return json.dumps(json_safe(obj), indent=2, default=str, allow_nan=False)


def show_markdown(row: Mapping[str, Any]) -> str:
    """One run: its fields, its metrics per pipeline and set, its files and its config."""
    lines = [f"# Run {row['ref']}", ""]
    for k in ("run_id", "time", "status", "error", "data", "data_file", "data_fingerprint", "git_commit", "dirty"):
        if row.get(k) is not None:
            lines.append(f"- {k}: {text_of(row[k])}")
    if row.get("sweep"):
        lines.append(f"- sweep: {row['sweep']} (job {row['job']})")
    lines += [f"- directory: {row['path']}", ""]
    if row.get("choices"):
        lines += ["Config groups: " + ", ".join(f"{k}={v}" for k, v in sorted(row["choices"].items())), ""]
    lines += [
        "| pipeline | status | set | " + " | ".join(DEFAULT_METRICS) + " | diverged |",
        "|---" * (4 + len(DEFAULT_METRICS)) + "|",
    ]
    for p, entry in row["pipelines"].items():
        sets = sorted({s for (q, s, _m) in row["metrics"] if q == p and s}) or ["—"]
        for s in sets:
            vals = [_cell(row["metrics"].get((p, s, m))) for m in DEFAULT_METRICS]
            div = row["metrics"].get((p, s, "diverged"))
            lines.append(
                f"| {p} | {entry['status']} | {s} | "
                + " | ".join(vals)
                + f" | {_cell(None if div is None else bool(div))} |"
            )
    lines += ["", "Files: " + ", ".join(row["files"]), "", "Config:", ""]
    lines += [f"    {k} = {text_of(v)}" for k, v in flatten(row["config"]).items()]
    return "\n".join(lines) + "\n"


def row_json(row: Mapping[str, Any]) -> dict[str, Any]:
    """A row with its metrics as ``{pipeline: {set or "_": {metric: value}}}`` (JSON has no tuple keys)."""
    out = {k: v for k, v in row.items() if k != "metrics"}
    metrics: dict[str, dict[str, dict[str, float]]] = {}
    for (p, s, m), v in row["metrics"].items():
        metrics.setdefault(p, {}).setdefault(s or "_", {})[m] = v
    out["metrics"] = metrics
    return out


# -- commands -----------------------------------------------------------------------------


def _columns(text: str | None) -> list[str] | None:
    """The ``--columns`` keys (None: the default columns); ValueError for a list that names none."""
    if text is None:
        return None
    columns = [c.strip() for c in text.split(",") if c.strip()]
    if not columns:
        raise ValueError(f"--columns {text!r} names no column: give keys as in --where, e.g. ref,status")
    return columns


def _limit(value: int) -> int:
    """``--limit`` N >= 0 (0: every run); ValueError otherwise (a negative slice would drop the last runs)."""
    if value < 0:
        raise ValueError(f"--limit must be 0 (every run) or a positive number of runs, got {value}")
    return value


def _unindexed_hint(idx: RunIndex) -> str:
    """For an empty index: a line saying that run directories exist beside it and how to index them."""
    roots = default_roots(idx.path)
    found = find_run_dirs(roots)
    if not found:
        return ""
    return (
        f"note: the index is empty but {len(found)} run director{'y' if len(found) == 1 else 'ies'} lie under "
        f"{', '.join(str(r) for r in roots if r.is_dir())}: `runs index --rebuild` indexes them\n"
    )


def cmd_list(idx: RunIndex, args: argparse.Namespace) -> str:
    """``runs list``: the runs ``--where`` selects, sorted (newest first by default), at most ``--limit``,
    in ``--columns``, as a table (with a count line and, for an empty index, a hint), CSV or JSON."""
    rows = idx.rows()
    keys = Keys(rows)
    limit, columns = _limit(args.limit), _columns(args.columns)
    chosen = sort_rows(select(rows, args.where, keys), args.sort or ["-time"], keys)
    if limit:
        chosen = chosen[:limit]
    columns = columns or default_columns(chosen)
    records = table_rows(chosen, columns, keys)
    if args.format == "json":
        return _json(records) + "\n"
    if args.format == "csv":
        return csv_table(records, columns)
    hint = _unindexed_hint(idx) if not rows else ""
    return text_table(records, columns) + f"{len(chosen)} of {len(rows)} runs ({idx.path})\n" + hint


def cmd_show(idx: RunIndex, args: argparse.Namespace) -> str:
    """``runs show RUN``: one run as Markdown (:func:`show_markdown`) or JSON (:func:`row_json`)."""
    row = find_run(idx, idx.rows(), args.run)
    return _json(row_json(row)) + "\n" if args.format == "json" else show_markdown(row)


def compared_runs(idx: RunIndex, targets: Sequence[str]) -> list[Mapping[str, Any]]:
    """The rows ``targets`` name, a sweep directory standing for its jobs in job order (ValueError naming a
    sweep that holds no finished job)."""
    rows = idx.rows()
    out: list[Mapping[str, Any]] = []
    for t in targets:
        jobs = sweep_job_dirs(t)
        if jobs is None:
            out.append(find_run(idx, rows, t))
        elif not jobs:
            raise ValueError(f"compare: the sweep {t} holds no finished job (no N/summary.json)")
        else:
            out += [find_run(idx, rows, str(j)) for j in jobs]
    return out


def cmd_compare(idx: RunIndex, args: argparse.Namespace) -> str:
    """``runs compare RUN RUN...``: the runs' sweep tables (Markdown with the per-run table, CSV or JSON),
    optionally a comparison recording (``--recording``); ValueError when a run is named twice."""
    runs = compared_runs(idx, args.runs)
    refs = [r["ref"] for r in runs]
    if len(set(refs)) < len(refs):
        raise ValueError(f"compare: a run is named twice ({', '.join(args.runs)} -> refs {', '.join(refs)})")
    table = comparison_table(runs)
    agg = aggregate(table)
    title = TITLE.format(n=len(runs))
    out = ""
    if args.recording:
        from workbench.tracking import write_sweep_recording

        path = write_sweep_recording(table, Path(args.recording), title=title)
        out_note = f"recording: {path}\n"
    else:
        out_note = ""
    if args.format == "json":
        out = _json({"swept": list(table.swept), "rows": agg, "runs": table.long_format(DEFAULT_METRICS)}) + "\n"
    elif args.format == "csv":
        out = to_csv(agg)
    else:
        out = to_markdown(table, agg, title=title) + "\n" + runs_markdown(runs, table)
    return out + out_note


def _age_days(row: Mapping[str, Any]) -> float | None:
    try:
        t = time.mktime(time.strptime(row["time"], "%Y-%m-%d %H:%M:%S"))
    except (TypeError, ValueError):
        return None
    return (time.time() - t) / 86400.0


def cmd_prune(idx: RunIndex, args: argparse.Namespace) -> str:
    """``runs prune``: the runs ``--failed`` / ``--missing`` / ``--older-than`` DAYS pick (within ``--where``),
    listed; with ``--yes`` their directories and index rows are removed, else it is a dry run. ValueError
    when no criterion is given or ``--older-than`` is not a finite number >= 0."""
    if not (args.failed or args.missing or args.older_than is not None):
        raise ValueError("prune: choose what to prune: --failed, --missing and/or --older-than DAYS")
    if args.older_than is not None and not (math.isfinite(args.older_than) and args.older_than >= 0):
        raise ValueError(f"prune: --older-than must be a finite number of days >= 0, got {args.older_than!r}")
    rows = select(idx.rows(), args.where)
    picked = []
    for r in rows:
        gone = not (Path(r["path"]) / SUMMARY).is_file()
        age = _age_days(r)
        if (
            (args.missing and gone)
            or (args.failed and r["status"] != "ok")
            or (args.older_than is not None and age is not None and age > args.older_than)
        ):
            picked.append((r, gone))
    lines = []
    for r, gone in picked:
        what = "index row only (directory gone)" if gone else f"directory {r['path']}"
        lines.append(f"{'remove' if args.yes else 'would remove'} {r['ref']} ({r['time']}, {r['status']}): {what}")
    if args.yes:
        for r, gone in picked:
            if not gone:
                shutil.rmtree(r["path"])
        idx.remove([r["ref"] for r, _ in picked])
        lines.append(f"removed {len(picked)} run(s)")
    else:
        lines.append(f"dry run: {len(picked)} run(s) would be removed; run again with --yes to remove them")
    return "\n".join(lines) + "\n"


def cmd_index(idx: RunIndex, args: argparse.Namespace) -> str:
    """``runs index``: where the index is and how many runs it holds; ``--rebuild`` it from the run
    directories under ``--root`` (default: the roots beside the index), listing what was skipped."""
    if args.rebuild:
        roots = [Path(r) for r in args.root] if args.root else default_roots(idx.path)
        n, skipped = idx.rebuild(roots)
        lines = [f"rebuilt {idx.path}: {n} runs from {', '.join(str(r) for r in roots)}"]
        lines += [f"skipped: {s}" for s in skipped]
        return "\n".join(lines) + "\n"
    return f"{idx.path}: {len(idx.rows())} runs\n"


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``runs`` and its subcommands (module docstring)."""
    ap = argparse.ArgumentParser(prog="runs", description="Find and compare runs across days (the run index).")
    ap.add_argument("--index", help="the index file (default: $WORKBENCH_RUN_INDEX or outputs/runs.sqlite)")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("list", help="runs as a table, filtered and sorted")
    p.add_argument("--where", action="append", default=[], metavar="KEY OP VALUE", help="e.g. cluster.random.rrse<0.05")
    p.add_argument(
        "--sort", action="append", metavar="[-]KEY", help="sort key (--sort=-KEY: descending); default: newest first"
    )
    p.add_argument("--columns", metavar="K,K,...", help="the columns (keys as in --where)")
    p.add_argument("--format", choices=("table", "csv", "json"), default="table")
    p.add_argument("--limit", type=int, default=0)
    p = sub.add_parser("show", help="one run: fields, metrics, files, config")
    p.add_argument("run")
    p.add_argument("--format", choices=("md", "json"), default="md")
    p = sub.add_parser("compare", help="runs side by side (sweep tables; config differences as columns)")
    p.add_argument("runs", nargs="+", help="runs (as `show` takes them) or sweep directories (their jobs)")
    p.add_argument("--format", choices=("md", "csv", "json"), default="md")
    p.add_argument("--recording", metavar="PATH", help="also write one comparison .rrd here")
    p = sub.add_parser("prune", help="remove failed/old runs (a dry run unless --yes)")
    p.add_argument("--failed", action="store_true", help="runs whose status is not ok")
    p.add_argument("--missing", action="store_true", help="index rows whose directory is gone")
    p.add_argument("--older-than", type=float, metavar="DAYS")
    p.add_argument("--where", action="append", default=[], metavar="KEY OP VALUE")
    p.add_argument("--yes", action="store_true", help="really remove (directories and rows)")
    p = sub.add_parser("index", help="where the index is; --rebuild it from the run directories")
    p.add_argument("--rebuild", action="store_true")
    p.add_argument("--root", action="append", metavar="DIR", help="where to look for runs (repeatable)")
    return ap


COMMANDS = {"list": cmd_list, "show": cmd_show, "compare": cmd_compare, "prune": cmd_prune, "index": cmd_index}


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code (0, or 2 with one line on stderr for bad input)."""
    args = parser().parse_args(argv)
    path = index_location(args.index)
    if path is None:
        print("error: the run index is off (--index / $WORKBENCH_RUN_INDEX is 'off')", file=sys.stderr)
        return 2
    try:
        roots = [Path(r) for r in args.root] if getattr(args, "root", None) else None
        with open_index(path, roots) as idx:
            if idx.recovery is not None:
                print(f"error: {idx.recovery.message(path)}", file=sys.stderr)
            sys.stdout.write(printable(COMMANDS[args.command](idx, args)))
    except (ValueError, OSError) as exc:  # RunIndexError is a ValueError
        print(f"error: {printable(str(exc))}", file=sys.stderr)
        return 2
    return 0


_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def printable(text: str) -> str:
    """``text`` with every control character but newline and tab written as an escape (``\\x1b``): a summary's
    error message or config value cannot move the cursor, recolour or retitle the user's terminal."""
    return _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)


if __name__ == "__main__":
    sys.exit(main())
