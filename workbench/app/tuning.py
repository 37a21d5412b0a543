"""Settings search as a Hydra sweep (docs/design.md, "Settings search as a Hydra sweep").

``python experiments/compare.py -m experiment=tune`` (the damper) or ``experiment=bouc_wen_tune`` runs
Optuna (``hydra-optuna-sweeper``, the ``tune`` extra) over the search space in ``hydra.sweeper.params``. Each
trial is one sweep job: :func:`run_trial` fits ``tune.pipeline`` alone on every seed of ``tune.realizations``
(each a complete run of its own in ``JOB/realization-<seed>/``, recorded in the run index), writes
``JOB/trial.json`` and returns the mean validation free-run RRSE for Optuna to minimise
(:mod:`workbench.runs.tuning`). After the sweep, :func:`write_tuning_outputs` writes ``tuning.md`` (every
trial, best first) and ``tuned/experiment/<name>.yaml``: the base experiment with the best trial's settings,
passed back with ``hydra.searchpath=[file://SWEEP/tuned] experiment=<name>``.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf, open_dict

from workbench.app.config import tune_settings
from workbench.core.io import atomic_write
from workbench.runs import ConfigError
from workbench.runs.tuning import TrialScore, TuneSettings, realization_score

log = logging.getLogger("workbench.tune")

#: a trial's record in its job directory
TRIAL = "trial.json"


def realization_config(cfg: DictConfig, settings: TuneSettings, seed: int, out: Path) -> DictConfig:
    """``cfg`` for one realization: ``seed``, only the searched pipeline, no recording, its own directory."""
    one = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))
    with open_dict(one):
        one.seed = seed
        one.pipelines = [settings.pipeline]
        one.output_dir = str(out / f"realization-{seed}")
        one.tune = None
        one.tracking.enabled = False
    return one


def run_trial(cfg: DictConfig, job_dir: Path, run: Any) -> float:
    """Fit the searched pipeline on every realization (``run(cfg_i)`` returns its Report) and return the
    objective (``inf`` when a realization diverged or failed: never the best trial); ``trial.json`` records
    the score of each realization and the trial's settings (the sweep's overrides)."""
    settings = tune_settings(cfg)
    if settings is None:
        raise ConfigError("run_trial needs a tune block (experiment=tune or experiment=bouc_wen_tune)")
    if settings.pipeline not in (cfg.get("catalog") or {}):
        raise ConfigError(f"tune.pipeline {settings.pipeline!r} is not in the catalog: {sorted(cfg.catalog)}")
    scores = []
    for seed in settings.realizations:
        report = run(realization_config(cfg, settings, seed, job_dir))
        scores.append(realization_score(report.summary, seed, settings.pipeline, settings.sets))
        log.info("trial realization %d: %s", seed, scores[-1].problem or f"score {scores[-1].score:.4g}")
    trial = TrialScore(tuple(scores))
    record = {"pipeline": settings.pipeline, "sets": list(settings.sets), **trial.as_dict()}
    atomic_write(job_dir / TRIAL, json.dumps(record, indent=2))
    return trial.value


def _job_value(job: Path, key: str) -> Any:
    """The value of ``key`` in a job's composed config (``JOB/.hydra/config.yaml``), as plain data."""
    node = OmegaConf.select(OmegaConf.load(job / ".hydra" / "config.yaml"), key)
    return OmegaConf.to_container(node) if OmegaConf.is_config(node) else node


def _job_overrides(job: Path) -> list[str]:
    """The overrides Hydra recorded for a job (``JOB/.hydra/overrides.yaml``), [] when absent."""
    try:
        return list(yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text()) or [])
    except (OSError, yaml.YAMLError):
        return []


def read_trials(root: Path) -> list[dict[str, Any]]:
    """Every job of a search: number, overrides and its ``trial.json`` (``value`` None when it did not finish)."""
    rows = []
    for job in sorted((p for p in root.iterdir() if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name)):
        try:
            record = json.loads((job / TRIAL).read_text())
        except (OSError, ValueError):
            record = {"value": None, "realizations": [], "problem": "no trial.json (failed or still running)"}
        rows.append({"job": int(job.name), "overrides": _job_overrides(job), **record})
    return rows


def _nest(params: Mapping[str, Any]) -> dict[str, Any]:
    """``{"catalog.classical.ylag": 3}`` -> ``{"catalog": {"classical": {"ylag": 3}}}``."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


def tuned_config(base: str | None, best: Mapping[str, Any], value: float, root: Path) -> str:
    """The text of ``tuned/experiment/<name>.yaml``: the base experiment's defaults and the best settings."""
    head = [
        "# @package _global_",
        f"# Chosen by the settings search in {root} (validation free-run RRSE {value:.6g}, mean over the",
        "# realizations; tuning.md lists every trial). Use: python experiments/compare.py",
        f"#   'hydra.searchpath=[file://{root.resolve() / 'tuned'}]' experiment=<this file's name>",
    ]
    defaults = ["defaults:", f"  - {base}", "  - _self_"] if base else []
    body = yaml.safe_dump(_nest(best), sort_keys=False, default_flow_style=None).rstrip()
    return "\n".join([*head, *defaults, body]) + "\n"


def _table(rows: Sequence[Mapping[str, Any]], searched: Sequence[str]) -> list[str]:
    """``tuning.md``'s trial table, best first (unfinished and diverged trials last, marked); a trial's settings
    are its values of the ``searched`` keys."""
    lines = ["| job | settings | mean RRSE | worst | per realization |", "|---|---|---|---|---|"]

    def key(r: Mapping[str, Any]) -> float:
        return math.inf if r.get("value") is None else float(r["value"])

    for r in sorted(rows, key=key):
        per = ", ".join(
            f"seed {x['seed']}: " + (f"{x['score']:.4g}" if x.get("score") is not None else f"∞ ({x.get('problem')})")
            for x in r.get("realizations", [])
        )
        value = "∞ (diverged or failed)" if r.get("value") is None else f"{r['value']:.4g}"
        worst = "—" if r.get("worst") is None else f"{r['worst']:.4g}"
        lines.append(
            f"| {r['job']} | `{' '.join(r['overrides'])}` | {value} | {worst} | {per or r.get('problem', '')} |"
        )
    return lines


def write_tuning_outputs(root: str | Path, config: DictConfig) -> dict[str, Path]:
    """After a search: ``tuning.md`` and ``tuned/experiment/<name>.yaml`` in the sweep directory ``root``.

    Raises
    ------
    ConfigError
        When no trial finished with a finite score (the search space holds no valid point): the message
        names the searched keys.
    """
    root = Path(root)
    settings = tune_settings(config)
    rows = read_trials(root)
    finite = [r for r in rows if r.get("value") is not None]
    params = dict(config.hydra.sweeper.get("params") or {})
    text = [f"# Settings search: {settings.pipeline if settings else '?'}", ""]
    text += [f"{len(rows)} trials, {len(finite)} with a finite score; objective: mean validation free-run RRSE "
             f"on {', '.join(settings.sets) if settings else '?'} over seeds "
             f"{', '.join(map(str, settings.realizations)) if settings else '?'}.", ""]  # fmt: skip
    text += _table(rows, list(params))
    files = {"tuning.md": root / "tuning.md"}
    if not finite:
        atomic_write(files["tuning.md"], "\n".join(text) + "\n")
        raise ConfigError(f"the settings search found no valid point: every trial failed or diverged (searched "
                          f"{', '.join(params) or 'nothing'}); see {files['tuning.md']}")  # fmt: skip
    best = min(finite, key=lambda r: r["value"])
    chosen = {key: _job_value(root / str(best["job"]), key) for key in params}
    base = settings.base if settings else None
    name = f"{base or 'compare'}_tuned"
    files["tuned"] = root / "tuned" / "experiment" / f"{name}.yaml"
    files["tuned"].parent.mkdir(parents=True, exist_ok=True)
    atomic_write(files["tuned"], tuned_config(base, chosen, best["value"], root))
    text += ["", f"Best: job {best['job']}, written to `{files['tuned']}`; run it with",
             "", f"    python experiments/compare.py 'hydra.searchpath=[file://{(root / 'tuned').resolve()}]' "
             f"experiment={name}"]  # fmt: skip
    atomic_write(files["tuning.md"], "\n".join(text) + "\n")
    return files
