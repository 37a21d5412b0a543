"""``experiments/bounding_structure.py``: the paper reproduction's application side, like the comparison's.

``to_reproduction_spec(cfg)`` turns the composed ``conf/bounding_structure.yaml`` (schema
``app.schema.BoundingStructureConf``) into a :class:`~workbench.runs.reproduction.ReproductionSpec` once
(a bad key or value is a ConfigError naming it, before anything is computed);
``workbench.runs.reproduction.run_reproduction`` computes; :func:`run` writes ``bounding_structure.json``,
``bounding_structure.md`` and ``recording.rrd`` into the output directory.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from workbench.app.config import _node, check_fields, check_top_level, data_builder, plain, settings, tracking_options
from workbench.app.schema import BoundingStructureConf, SystemConf
from workbench.core.io import atomic_write
from workbench.runs.errors import ConfigError
from workbench.runs.reproduction import (
    ExamplesSettings,
    FamilySettings,
    Model19Settings,
    ReproductionSpec,
    run_reproduction,
)
from workbench.tracking import write_paper_recording

#: keys of conf/bounding_structure.yaml
TOP_LEVEL_KEYS = tuple(f.name for f in dataclasses.fields(BoundingStructureConf))


def to_reproduction_spec(cfg: Any) -> ReproductionSpec:
    """The typed spec of ``cfg``; ConfigError naming the key of an unknown key or a bad value."""
    record = plain(cfg)
    check_top_level(record, TOP_LEVEL_KEYS)
    check_fields(_node(cfg, "system"), SystemConf, "system")
    tracking_options(cfg, run=False)
    examples = settings(_node(cfg, "examples"), ExamplesSettings, "examples")
    check_fields(_node(_node(cfg, "model_19"), "family"), FamilySettings, "model_19.family")
    model_19 = settings(_node(cfg, "model_19"), Model19Settings, "model_19")
    try:
        return ReproductionSpec(
            data=data_builder(cfg),
            seed=record.get("seed", 0),
            n_random_models=record.get("n_random_models", ReproductionSpec.n_random_models),
            examples=examples,
            model_19=model_19,
            config=record,
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def run(cfg: Any, output_dir: str | None = None) -> dict[str, Any]:
    """Reproduce section 3 and model (19); write ``bounding_structure.{json,md}`` and the recording; returns the
    summary document with ``markdown`` and ``output_dir`` added."""
    spec = to_reproduction_spec(cfg)
    out = Path(output_dir or spec.config.get("output_dir") or "outputs/bounding_structure")
    report = run_reproduction(spec)
    out.mkdir(parents=True, exist_ok=True)
    tracking = tracking_options(cfg, run=False)
    if tracking.enabled:
        write_paper_recording(
            report.examples, report.model_19, report.bundle, out / tracking.recording, report.markdown, tracking
        )
    atomic_write(out / "bounding_structure.md", report.markdown)
    atomic_write(out / "bounding_structure.json", json.dumps(report.summary, indent=2))
    return {**report.summary, "markdown": report.markdown, "output_dir": str(out)}
