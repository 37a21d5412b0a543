"""The composed Hydra config -> typed objects, once (docs/design.md, "Config").

``to_run_spec(cfg)`` instantiates the data builder and every pipeline of ``cfg.pipelines`` from its
``catalog`` entry, and converts ``analysis``/``tracking`` to their dataclasses with ``OmegaConf.to_object``;
the constructors own every default, nothing is restated here.
"""
from __future__ import annotations

from typing import Any, Mapping

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from workbench.experiment import AnalysisSettings, ConfigError, PipelineSpec, RunSpec
from workbench.tracking import TrackingOptions


def plain(cfg: Any) -> dict[str, Any]:
    """The resolved config as plain containers, without the ``hydra`` node (what a summary records)."""
    c = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else dict(cfg)
    return {k: v for k, v in c.items() if k != "hydra"}


def _node(cfg: Any, key: str) -> Any:
    return cfg.get(key) if isinstance(cfg, (Mapping, DictConfig)) else None


def _typed(node: Any, cls: type) -> Any:
    """A structured-config node as its dataclass (``OmegaConf.to_object``); a plain mapping via the constructor."""
    if node is None:
        return cls()
    if OmegaConf.is_config(node):
        obj = OmegaConf.to_object(node)
        return obj if isinstance(obj, cls) else cls(**obj)
    return cls(**dict(node))


def build_data(cfg: Any) -> Any:
    """The data builder of ``cfg.data`` (``_target_`` node); ConfigError when missing or malformed."""
    data_cfg = _node(cfg, "data")
    if not data_cfg or "_target_" not in data_cfg:
        raise ConfigError("data: no data config (choose one of data=mr_damper, mr_damper_sine, csv)")
    try:
        return instantiate(data_cfg, _convert_="all")
    except Exception as exc:  # noqa: BLE001 - Hydra wraps constructor errors in its own types
        raise ConfigError(f"data: {exc}") from exc


def build_pipelines(cfg: Any) -> list[PipelineSpec]:
    """A :class:`PipelineSpec` for every name of ``cfg.pipelines``, in order (constructor errors kept per entry)."""
    catalog = _node(cfg, "catalog") or {}
    names = list(_node(cfg, "pipelines") or [])
    if not names:
        raise ConfigError(f"pipelines: empty list; allowed entries: {sorted(catalog)}")
    unknown = [n for n in names if n not in catalog]
    if unknown:
        raise ConfigError(f"pipelines: unknown pipeline(s) {unknown}; allowed: {sorted(catalog)}")
    if len(set(names)) != len(names):
        raise ConfigError(f"pipelines: repeated entries in {names}")
    out = []
    for n in names:
        node = OmegaConf.to_container(catalog[n], resolve=True) if OmegaConf.is_config(catalog[n]) else dict(catalog[n])
        node["name"] = n  # the catalog key names the run (two variants of one pipeline stay apart)
        target = node.get("_target_", "?")
        try:
            out.append(PipelineSpec(n, target, instantiate(node, _convert_="all")))
        except Exception as exc:  # noqa: BLE001 - a bad constructor argument fails this pipeline only
            out.append(PipelineSpec(n, target, exc))
    return out


def to_run_spec(cfg: Any) -> RunSpec:
    """Everything ``workbench.experiment.run`` needs; a configuration mistake is kept in ``spec.error``."""
    record = plain(cfg)
    analysis = _typed(_node(cfg, "analysis"), AnalysisSettings)
    spec = RunSpec(data=None, pipelines=[], seed=int(record.get("seed", 0) or 0), analysis=analysis,
                   blas_threads=int(record.get("blas_threads", 1) or 1),
                   pipeline_timeout_s=float(record.get("pipeline_timeout_s", 0) or 0), config=record)
    try:
        spec.pipelines = build_pipelines(cfg)
        spec.data = build_data(cfg)
    except ConfigError as exc:
        spec.error = str(exc)
    return spec


def tracking_options(cfg: Any) -> TrackingOptions:
    return _typed(_node(cfg, "tracking"), TrackingOptions)
