"""The text documents of a run recording: each model's description and the summary tables."""

from __future__ import annotations

import re
from typing import Any

import rerun as rr

from workbench.runs.summary_markdown import summary_markdown
from workbench.tracking import paths as P
from workbench.tracking.style import viewer_safe
from workbench.tracking.tables import errors_markdown


def model_markdown(run: Any) -> str:
    """The model document. The viewer's markdown renders no LaTeX: a ``$$...$$`` block is shown as the
    plain-text equation in a code block instead."""
    if not run.ok:
        return f"### {run.name}: **{run.status}**\n\n```\n{run.error}\n```\n"
    if run.description is None:
        return f"### {run.name}\n"
    md = run.description.markdown
    if run.poor:
        md = f"**poor model**: {run.poor}\n\n{md}"
    text = getattr(run.description, "text", "")
    if "```" in md:  # the equation is there as plain text already
        md = re.sub(r"\$\$.*?\$\$\n*", "", md, count=1, flags=re.S)
    elif text and "$$" in md:
        md = re.sub(
            r"\$\$.*?\$\$",
            lambda _m: "```\n" + text.replace(" + ", "\n  + ").replace(" - ", "\n  - ") + "\n```",
            md,
            count=1,
            flags=re.S,
        )
    if run.analysis_error:
        md += f"\n\n**Analysis error:** {run.analysis_error}\n"
    return md


def recorded_summary(report: Any) -> str:
    """The comparison table without its wall-clock column (the same run must give the same recording,
    ``rerun rrd compare``; timings stay in ``summary.json``), then the free-run errors in physical units."""
    return (
        _after_first_table(summary_markdown(report.summary, timings=False), errors_markdown(report))
        + "\n_Timings (fit, simulation, recording) are in `summary.json`._\n"
    )


def _after_first_table(md: str, insert: str) -> str:
    """``md`` with ``insert`` right after its first markdown table (appended when it has none)."""
    lines = md.split("\n")
    seen = False
    for i, line in enumerate(lines):
        if line.startswith("|"):
            seen = True
        elif seen:
            return "\n".join(lines[:i] + ["", insert.rstrip("\n"), ""] + lines[i:])
    return md + "\n" + insert


def log_documents(rec: rr.RecordingStream, report: Any) -> None:
    """Log each pipeline's model (equation or architecture) and the comparison summary as markdown text
    documents (static) into ``rec``.
    """
    for pipe, run in report.runs.items():
        rec.log(
            P.model(pipe),
            rr.TextDocument(viewer_safe(model_markdown(run)), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
    rec.log(
        P.SUMMARY, rr.TextDocument(viewer_safe(recorded_summary(report)), media_type=rr.MediaType.MARKDOWN), static=True
    )


# -- entry point ---------------------------------------------------------------------
