"""The composed Hydra config -> typed objects, once (docs/design.md, "Config").

``to_run_spec(cfg)`` instantiates the data builder and every pipeline of ``cfg.pipelines`` from its
``catalog`` entry, and converts ``analysis``/``tracking`` to their dataclasses with ``OmegaConf.to_object``;
the constructors own every default, nothing is restated here.

No ``_target_`` string is imported or called: each names a class of the closed list
``app.schema.TARGETS`` (the data builders, pipelines and parts of the registered ``conf/`` groups), which is
called with the node's plain values. A config read back from a run directory (``experiments/figures.py``
rebuilds the data from ``summary.json``) is data: ``builtins.open``, ``torch.load`` or a nested
``_target_`` in it is a ConfigError naming the key, and nothing runs.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from workbench.app.schema import TARGETS, CompareConf, SystemConf, targets
from workbench.runs import AnalysisSettings, PipelineSpec, RunSpec
from workbench.runs.compensation import CompensationSettings
from workbench.runs.errors import ConfigError
from workbench.runs.settings import check_run_limits, pipeline_jobs
from workbench.runs.tuning import TuneSettings
from workbench.runs.workers import usable_cores
from workbench.tracking import TrackingOptions
from workbench.tracking import blueprint as tracking_blueprint

#: the config directory of the entry points (``experiments/*.py``)
CONF = str(Path(__file__).resolve().parents[2] / "conf")
#: keys of conf/compare.yaml (``app.schema.CompareConf``); ``+foo=1`` adds one the schema does not know
TOP_LEVEL_KEYS = tuple(f.name for f in dataclasses.fields(CompareConf))
#: the schema's defaults of the top-level scalars (the one place they are defined is ``CompareConf``)
TOP_LEVEL_DEFAULTS = {
    f.name: f.default for f in dataclasses.fields(CompareConf) if f.default is not dataclasses.MISSING
}


def plain(cfg: Any) -> dict[str, Any]:
    """The resolved config as plain containers, without the ``hydra`` node (what a summary records)."""
    c = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else dict(cfg)
    return {k: v for k, v in c.items() if k != "hydra"}


def _node(cfg: Any, key: str) -> Any:
    return cfg.get(key) if isinstance(cfg, (Mapping, DictConfig)) else None


def check_fields(node: Any, cls: type, where: str) -> None:
    """ConfigError naming ``where.<key>`` and the allowed keys for a key of ``node`` that the dataclass
    ``cls`` lacks (``OmegaConf.to_object`` would drop a key added with ``+`` silently)."""
    allowed = [f.name for f in dataclasses.fields(cls)]
    unknown = [str(k) for k in (node or {}) if k not in allowed]
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(f'{where}.{k}' for k in unknown)}; allowed: {', '.join(allowed)}"
        )


def _typed(node: Any, cls: type, where: str | None = None) -> Any:
    """A structured-config node as its dataclass (``OmegaConf.to_object``); a plain mapping via the constructor."""
    if node is None:
        return cls()
    if where is not None:
        check_fields(node, cls, where)
    if OmegaConf.is_config(node):
        obj = OmegaConf.to_object(node)
        return obj if isinstance(obj, cls) else cls(**obj)
    return cls(**dict(node))


#: the keys a config node may carry besides its constructor's parameters
_META_KEYS = ("_target_",)


def target_class(node: Mapping[str, Any], where: str, allowed: Sequence[str] | None = None) -> type:
    """The class ``node["_target_"]`` names, looked up in the closed list ``allowed`` (never imported);
    ConfigError naming ``where._target_`` and the allowed classes otherwise."""
    allowed = tuple(TARGETS) if allowed is None else allowed
    target = node.get("_target_")
    if not isinstance(target, str) or target not in allowed:
        raise ConfigError(
            f"{where}._target_={target!r} is not one of the workbench's classes for {where} (allowed: "
            f"{', '.join(sorted({t for t in allowed if t.count('.') == 2} or set(allowed)))}); a config names a "
            "class of the conf/ groups, nothing else is built"
        )
    return TARGETS[target]


def _no_targets(value: Any, where: str) -> None:
    """ConfigError naming the first ``_target_`` (or other ``_``-key) nested in ``value``: a plain value
    is passed to a constructor as it is, never built."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            if str(k).startswith("_"):
                raise ConfigError(f"{where}.{k}: a nested {k} is not allowed here (values are data, not objects)")
            _no_targets(v, f"{where}.{k}")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _no_targets(v, f"{where}[{i}]")


def _kwargs(node: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The constructor arguments of ``node``: every key but ``_target_``, each a plain value (no nested
    ``_target_``); an unknown ``_``-key (``_partial_``, ``_args_``) -> ConfigError naming it."""
    out = {}
    for k, v in node.items():
        if k in _META_KEYS:
            continue
        if str(k).startswith("_"):
            raise ConfigError(f"{where}.{k}: not allowed (only _target_ names a class; nothing else is built)")
        _no_targets(v, f"{where}.{k}")
        out[str(k)] = v
    return out


def check_keys(node: Any, where: str, allowed: Sequence[str] | None = None) -> None:
    """ConfigError naming ``where.<key>`` and the allowed keys when ``node`` has a key that the constructor
    of its ``_target_`` does not take (a key added with ``+`` bypasses the schema), or when its ``_target_``
    is not one of ``allowed`` (:func:`target_class`)."""
    cls = target_class(node, where, allowed)
    params = inspect.signature(cls.__init__).parameters
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return
    allowed = [k for k in params if k != "self"]
    unknown = [str(k) for k in node if not str(k).startswith("_") and k not in allowed]
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(f'{where}.{k}{moved_to(cls, k, where)}' for k in unknown)}; "
            f"allowed: {', '.join(allowed)}"
        )


def moved_to(cls: type, key: str, where: str) -> str:
    """`` (moved to WHERE.PART.FIELD)`` for a setting of ``cls`` that moved into a part (the class's
    ``moved_keys``, e.g. ``MRDamperData``: ``transient`` -> ``simulation.transient``), else ``""``."""
    new = dict(getattr(cls, "moved_keys", None) or {}).get(key)
    return f" (moved to {where}.{new})" if new else ""


def settings(node: Any, cls: type, where: str) -> Any:
    """A settings node as the dataclass ``cls`` (which checks its values); an unknown key or a bad value ->
    ConfigError naming ``where.<key>``."""
    check_fields(node, cls, where)
    try:
        return _typed(node, cls)
    except TypeError as exc:  # an unknown key added with "+"
        raise ConfigError(
            f"{where}: {exc}; allowed keys: {', '.join(f.name for f in dataclasses.fields(cls))}"
        ) from None
    except ValueError as exc:
        raise ConfigError(_where(str(exc), where)) from None
    except Exception as exc:
        cause = exc.__cause__ if isinstance(exc.__cause__, (TypeError, ValueError)) else exc
        raise ConfigError(_where(str(cause).split("\n")[0], where)) from None


def _where(msg: str, where: str) -> str:
    """``msg`` prefixed with ``where`` unless it names a key of it already."""
    return msg if msg.startswith(where.split(".")[0]) else f"{where}: {msg}"


def analysis_settings(cfg: Any) -> AnalysisSettings:
    """``cfg.analysis`` as :class:`AnalysisSettings`; a bad value or key -> ConfigError naming it."""
    return settings(_node(cfg, "analysis"), AnalysisSettings, "analysis")


def check_top_level(record: Mapping[str, Any], allowed: Sequence[str]) -> None:
    """ConfigError listing the top-level keys of ``record`` (added with ``+``) that the schema lacks."""
    unknown = sorted(set(record) - set(allowed))
    if unknown:
        raise ConfigError(f"unknown top-level key(s) {unknown}; allowed: {', '.join(allowed)}")


def _optional_settings(cfg: Any, key: str, cls: type) -> Any:
    """``cfg.<key>`` as a ``cls`` dataclass (None when the key is unset); a bad value or key -> ConfigError
    naming ``<key>``."""
    node = _node(cfg, key)
    if node is None:
        return None
    try:
        return _typed(node, cls, key)
    except ConfigError:
        raise
    except Exception as exc:
        cause = exc.__cause__ if isinstance(exc.__cause__, (TypeError, ValueError)) else exc
        msg = str(cause).split("\n")[0]
        raise ConfigError(msg if msg.startswith(key) else f"{key}: {msg}") from None


def compensation_settings(cfg: Any) -> CompensationSettings | None:
    """``cfg.compensation`` as :class:`CompensationSettings` (None: no compensation experiment); a bad value
    or key -> ConfigError naming it."""
    return _optional_settings(cfg, "compensation", CompensationSettings)


def tune_settings(cfg: Any) -> TuneSettings | None:
    """``cfg.tune`` as :class:`~workbench.runs.tuning.TuneSettings` (None: not a settings search); a bad
    value or key -> ConfigError naming it."""
    return _optional_settings(cfg, "tune", TuneSettings)


def data_choices() -> list[str]:
    """The data sources of ``conf/data/`` (``data=<name>``)."""
    return sorted(p.stem for p in (Path(CONF) / "data").glob("*.yaml"))


def recorded_data_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """A run's recorded config (its ``summary.json``'s ``config``) with the data settings that have since moved
    into a part put there (``moved_keys`` of the data source: ``data.transient`` of a run recorded before
    :class:`workbench.data.MRDamperData` had parts becomes ``data.simulation.transient``), so an old run's data
    is rebuilt as it was; the rest unchanged."""
    data = config.get("data")
    cls = TARGETS.get(data.get("_target_")) if isinstance(data, Mapping) else None
    moved = dict(getattr(cls, "moved_keys", None) or {})
    if not moved:
        return dict(config)
    node = {k: dict(v) if isinstance(v, Mapping) else v for k, v in data.items() if k not in moved}
    defaults = inspect.signature(cls).parameters
    for key in data.keys() & moved.keys():
        part, _, field = moved[key].partition(".")
        kind = type(defaults[part].default)  # the part's class, from the constructor's default
        node.setdefault(part, {"_target_": f"{kind.__module__}.{kind.__qualname__}"})[field] = data[key]
    return {**config, "data": node}


def data_builder(cfg: Any) -> Any:
    """The data builder of ``cfg.data`` (``_target_`` node), not yet built (``workbench.runs.runner.build_data``
    builds it); ConfigError when missing or malformed."""
    data_cfg = _node(cfg, "data")
    if not isinstance(data_cfg, (Mapping, DictConfig)) or "_target_" not in data_cfg:
        raise ConfigError(f"data: no data config (choose one of {', '.join(f'data={c}' for c in data_choices())})")
    try:  # a required key left "???" is named (data.inputs)
        node = (
            OmegaConf.to_container(data_cfg, resolve=True, throw_on_missing=True)
            if OmegaConf.is_config(data_cfg)
            else dict(data_cfg)
        )
    except Exception as exc:
        key = getattr(exc, "full_key", None)
        raise ConfigError(f"{key or 'data'}: {str(exc).splitlines()[0]}") from None
    check_keys(node, "data", targets("data"))
    cls = TARGETS[node["_target_"]]
    try:
        parts = build_parts(node, "data")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    kwargs = _kwargs({k: v for k, v in node.items() if k not in parts}, "data")
    try:
        return cls(**kwargs, **parts)
    except Exception as exc:
        raise ConfigError(f"data: {exc}") from exc


def _default_name(node: Mapping[str, Any]) -> Any:
    """The ``name`` default of the node's ``_target_`` constructor (a variant composed from a pipeline
    file, ``pipeline@catalog.mine: cluster``, carries the file's name, not a setting of the user's)."""
    cls = TARGETS.get(str(node.get("_target_")))
    try:
        return inspect.signature(cls.__init__).parameters["name"].default if cls is not None else None
    except KeyError:
        return None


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
        if "name" in node and node["name"] not in (None, n, _default_name(node)):
            raise ConfigError(
                f"catalog.{n}.name: {node['name']!r} is not used; the catalog key names the pipeline ({n!r}): "
                f"to run a variant under another name, add it as its own catalog entry"
            )
        node["name"] = n  # the catalog key names the run (two variants of one pipeline stay apart)
        target = node.get("_target_", "?")
        check_keys(node, f"catalog.{n}", targets("pipeline"))
        try:
            out.append(PipelineSpec(n, target, build_pipeline(node, f"catalog.{n}")))
        except Exception as exc:
            out.append(PipelineSpec.failed(n, target, exc))
    return out


def _named(exc: BaseException, where: str) -> ValueError:
    """``exc`` (or the constructor error Hydra wrapped in it) as a ValueError prefixed with the config path:
    a message starting with a key (``n_order must be …``) reads ``where.n_order must be …``."""
    cause = exc.__cause__ if isinstance(exc.__cause__, (TypeError, ValueError)) else exc
    msg = str(cause).split("\n")[0]
    first = msg.split(" ", 1)[0]
    return ValueError(f"{where}.{msg}" if first.isidentifier() and " must " in msg else f"{where}: {msg}")


def build_parts(node: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Every part of a pipeline's or data builder's node (a nested ``_target_`` node of a part class), built and
    checked; ValueError naming the config key (``where.refinement.mode must be …``)."""
    parts = {}
    for key, sub in node.items():
        if isinstance(sub, Mapping) and "_target_" in sub:
            check_keys(sub, f"{where}.{key}", targets("part"))
            part_kwargs = _kwargs(sub, f"{where}.{key}")
            try:
                parts[key] = TARGETS[sub["_target_"]](**part_kwargs)
            except Exception as exc:
                raise _named(exc, f"{where}.{key}") from None
    return parts


def build_pipeline(node: dict[str, Any], where: str) -> Any:
    """The pipeline of one catalog entry: each part (a nested ``_target_`` node) built and checked first, then
    the pipeline and its :meth:`check_params`; every error names the config key (``where.refinement.mode``)."""
    cls = target_class(node, where, targets("pipeline"))
    parts = build_parts(node, where)
    kwargs = _kwargs({k: v for k, v in node.items() if k not in parts}, where)
    try:
        pipeline = cls(**kwargs, **parts)
    except Exception as exc:
        raise _named(exc, where) from None
    check = getattr(pipeline, "check_params", None)
    if check is not None:
        try:
            check()
        except ValueError as exc:
            raise _named(exc, where) from None
    return pipeline


def _multirun() -> bool:
    """Whether this process runs a job of a Hydra multirun (``-m``)."""
    try:
        return HydraConfig.initialized() and str(HydraConfig.get().mode) == "RunMode.MULTIRUN"
    except ValueError:
        return False


def to_run_spec(cfg: Any) -> RunSpec:
    """Everything ``workbench.runs.run`` needs; a configuration mistake is kept in ``spec.error``."""
    record = plain(cfg)
    try:
        analysis, error = analysis_settings(cfg), None
    except ConfigError as exc:
        analysis, error = AnalysisSettings(), str(exc)
    top = {**TOP_LEVEL_DEFAULTS, **{k: v for k, v in record.items() if v is not None}}
    spec = RunSpec(
        data=None,
        pipelines=[],
        seed=int(top["seed"]),
        analysis=analysis,
        blas_threads=int(top["blas_threads"]),
        pipeline_timeout_s=float(top["pipeline_timeout_s"]),
        data_cache=record.get("data_cache", TOP_LEVEL_DEFAULTS["data_cache"]) or None,
        config=record,
        error=error,
    )
    if error is not None:
        return spec
    try:
        check_top_level(record, TOP_LEVEL_KEYS)
        check_fields(_node(cfg, "system"), SystemConf, "system")
        check_system_block(record)
        try:
            check_run_limits(top["blas_threads"], top["pipeline_timeout_s"])
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        tracking_options(cfg)
        spec.compensation = compensation_settings(cfg)
        tune_settings(cfg)
        spec.pipelines = build_pipelines(cfg)
        try:
            spec.pipeline_jobs = pipeline_jobs(top["pipeline_jobs"], len(spec.pipelines), usable_cores(), _multirun())
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        spec.data = data_builder(cfg)
    except ConfigError as exc:
        spec.error = str(exc)
    return spec


def check_system_block(record: Mapping[str, Any]) -> None:
    """The data's parameter set must be the ``system`` the summary records (``data.params`` defaults to
    ``${system.params}``): a set named or edited under ``data.params`` only -> ConfigError saying which
    ``system`` override selects it."""
    data, system = record.get("data") or {}, record.get("system") or {}
    if not isinstance(data, Mapping) or "params" not in data or not isinstance(system, Mapping):
        return
    params = data["params"]
    if isinstance(params, str) and params != system.get("name"):
        raise ConfigError(
            f"data.params={params!r} but system={system.get('name')!r}, which the summary records: select "
            f"the parameter set with system={params} instead"
        )
    if isinstance(params, Mapping) and dict(params) != dict(system.get("params") or {}):
        keys = sorted(
            k
            for k in set(params) | set(system.get("params") or {})
            if params.get(k) != (system.get("params") or {}).get(k)
        )
        raise ConfigError(
            f"data.params differs from system.params (the summary's system block) in {keys}: set "
            f"{', '.join(f'system.params.{k}' for k in keys[:3])} instead"
        )


def tracking_options(cfg: Any, run: bool = True) -> TrackingOptions:
    """``cfg.tracking`` as :class:`TrackingOptions`; an unknown key, or (``run``: a comparison's recording) a
    ``tracking.active_tab`` that no tab of the run can have (the data's validation sets and the fixed tabs),
    -> ConfigError naming it. The paper's recording (``run=False``) checks its own tab names when written."""
    opts = _typed(_node(cfg, "tracking"), TrackingOptions, "tracking")
    if run and opts.active_tab is not None:
        check_active_tab(opts.active_tab, _validation_names(cfg))
    return opts


def _validation_names(cfg: Any) -> list[str] | None:
    """The validation sets' names as the data config lists them (a list or a map); None: not in the config."""
    val = (_node(cfg, "data") or {}).get("validation")
    if OmegaConf.is_config(val):
        val = OmegaConf.to_container(val, resolve=True)
    if isinstance(val, Mapping):
        return [str(k) for k in val]
    if isinstance(val, (list, tuple)):
        return [str(k) for k in val]
    return None


def check_active_tab(name: str, sets: Sequence[str] | None) -> None:
    """ConfigError naming ``tracking.active_tab`` and the tab names when ``name`` cannot be a tab of a run
    with these validation sets (``sets`` None: not known before the data is read, the recording checks)."""
    if sets is None or tracking_blueprint.known_tab(name, sets):
        return
    tabs = [*sets, *tracking_blueprint.RUN_TABS, f"{tracking_blueprint.COMPENSATION_TAB_PREFIX}<demand>"]
    raise ConfigError(f"tracking.active_tab={name!r} is not a tab of the recording; tabs: {', '.join(tabs)}")
