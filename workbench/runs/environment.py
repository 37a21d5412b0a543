"""What a run records about where it ran: package versions and the git commit (reproducibility)."""

from __future__ import annotations

import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGES = ("numpy", "scipy", "torch", "rerun-sdk", "hydra-core", "omegaconf")


def environment() -> dict[str, Any]:
    """``{"versions": {package: version or None}, "git_commit": sha (+dirty) or None}``."""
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
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        if out.returncode == 0:
            commit = out.stdout.strip()
            dirty = subprocess.run(
                ["git", "status", "--porcelain", "--untracked-files=no"],
                cwd=root,
                capture_output=True,
                text=True,
                timeout=5,
            )
            if dirty.returncode == 0 and dirty.stdout.strip():
                commit += "+dirty"
    except (OSError, subprocess.SubprocessError):
        pass
    return {"versions": versions, "git_commit": commit}
