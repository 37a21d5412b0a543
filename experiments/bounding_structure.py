"""Bounding structures of the paper's examples and of its identified model (19).

    python experiments/bounding_structure.py
"""
from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from workbench.reproduction import run  # noqa: E402
from workbench.schema import register  # noqa: E402

register()


@hydra.main(config_path="../conf", config_name="bounding_structure", version_base="1.3")
def main(cfg: DictConfig) -> None:
    summary = run(cfg)
    print(summary["markdown"])
    print(f"outputs: {summary['output_dir']}")


if __name__ == "__main__":
    main()
