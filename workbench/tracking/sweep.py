"""Sweep comparison recording (placeholder, filled below)."""
from __future__ import annotations


def write_sweep_recording(table, path):
    raise NotImplementedError
