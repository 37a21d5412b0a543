"""Side-by-side comparison of the classical, cluster-based and RBF pipelines.

    python experiments/compare.py                       # the default damper data, all three
    python experiments/compare.py pipelines=[cluster,cluster_bic] data.output_noise=0.1
    python experiments/compare.py -m seed=0,1,2 data.output_noise=0,0.05,0.1 hydra/launcher=joblib
"""
from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from workbench.experiment import run  # noqa: E402
from workbench.schema import register  # noqa: E402

register()
_exit = {"code": 0}  # hydra.main discards the task's return value: keep the worst exit code here


@hydra.main(config_path="../conf", config_name="compare", version_base="1.3")
def main(cfg: DictConfig) -> None:
    report = run(cfg)
    print(report.summary_markdown)
    print(f"outputs: {report.output_dir}")
    if report.error:  # a configuration mistake: one line, no traceback
        print(f"error: {report.error}", file=sys.stderr)
    code = 2 if report.error else (1 if report.failed else 0)
    _exit["code"] = max(_exit["code"], code)


if __name__ == "__main__":
    main()
    sys.exit(_exit["code"])
