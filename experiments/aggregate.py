"""Aggregate a multirun directory: python experiments/aggregate.py multirun/DATE/TIME [--no-recording]

Writes sweep.csv (mean ± std per pipeline per swept value), sweep_runs.csv (every
job), sweep.md and sweep.rrd into the directory. Failed jobs appear as failures.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from workbench.sweep import write_outputs  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", help="a multirun directory (holding 0/, 1/, ...)")
    ap.add_argument("--no-recording", action="store_true", help="skip sweep.rrd")
    args = ap.parse_args(argv)
    try:
        files = write_outputs(args.root, recording=not args.no_recording)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(Path(files["sweep.md"]).read_text())
    for name, path in files.items():
        print(f"{name}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
