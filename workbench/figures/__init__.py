"""Figures for papers (PDF and PNG, matplotlib: the optional extra ``.[figures]``; the only package that
imports matplotlib).

- :func:`write_run_figures` — one run: measured vs free-run output and error per validation set, the x–y
  loops of every pipeline, the bounding structure with the loop, the RRSE per set;
- :func:`write_sweep_figures` — a sweep or any runs compared: each metric against the real swept value.

Colours are the recordings' (``workbench.core.palette``); axes carry physical units.
"""

from __future__ import annotations

from workbench.figures.run import write_run_figures
from workbench.figures.sweep import write_sweep_figures

__all__ = ["write_run_figures", "write_sweep_figures"]
