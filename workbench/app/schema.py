"""Structured-config schemas for Hydra, generated from the constructors they mirror.

Each schema is a dataclass whose fields are the constructor's parameters
(same names, types, defaults) plus ``_target_``, registered in Hydra's
ConfigStore so that a YAML config extending it fails at composition on an
unknown key or a wrong type, with Hydra's message naming the key. Generating
them from ``inspect.signature`` keeps configs and constructors from drifting.
"""

from __future__ import annotations

import dataclasses
import inspect
import os
import secrets
import typing
from dataclasses import field, make_dataclass
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from workbench.core.parts import Part
from workbench.data import BoucWenData, CSVData, MRDamperData
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.linear import ARXPipeline, OEPipeline
from workbench.pipelines.neural_ss import NeuralSSPipeline
from workbench.pipelines.rbf import RBFPipeline
from workbench.pipelines.sem import SEMPipeline
from workbench.runs.compensation import CompensationSettings
from workbench.runs.reproduction import ExamplesSettings, Model19Settings
from workbench.runs.settings import AnalysisSettings
from workbench.runs.tuning import TuneSettings
from workbench.tracking.options import TrackingOptions

_SIMPLE = (int, float, bool, str)


def _field_type(annotation: Any) -> Any:
    """An OmegaConf-compatible type for a constructor annotation (Any when it has none)."""
    origin = typing.get_origin(annotation)
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if annotation in _SIMPLE:
        return annotation
    if origin is typing.Literal:  # OmegaConf has no Literal: a string here, the part checks its values
        return str
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if len(args) == 1 and args[0] in _SIMPLE:
            return Optional[args[0]]  # noqa: UP045 - OmegaConf's structured configs read typing.Optional
        if len(args) == 2 and set(args) == {int, float}:
            return float
        return Any
    return Any


def _default(value: Any) -> Any:
    if isinstance(value, (list, tuple, dict)):
        frozen = list(value) if not isinstance(value, dict) else dict(value)
        return field(default_factory=lambda v=frozen: list(v) if isinstance(v, list) else dict(v))
    return field(default=value)


def schema_of(cls: type, target: str | None = None, name: str | None = None) -> type:
    """A dataclass mirroring ``cls.__init__`` with ``_target_`` = ``target`` (default: the class's import path).

    A parameter whose default is a pipeline part (a :class:`workbench.core.parts.Part` dataclass) becomes a
    nested schema of that part's class with the default's values, so ``catalog.cluster.refinement.bogus=1`` fails
    at composition like a top-level key, and the YAML files need not restate a part's defaults.
    """
    target = target or f"{cls.__module__}.{cls.__qualname__}"
    hints = typing.get_type_hints(cls.__init__)
    fields = [("_target_", str, field(default=target))]
    for pname, p in inspect.signature(cls.__init__).parameters.items():
        if pname == "self" or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        if isinstance(p.default, Part):
            fields.append((pname, *_part_field(p.default)))
            continue
        typ = _field_type(hints.get(pname, Any))
        if p.default is inspect.Parameter.empty:
            fields.append((pname, typ, field(default=MISSING)))  # "???": required in the config
        else:
            default = p.default
            if default is not None and typ is not Any and not isinstance(default, _SIMPLE):
                typ = Any
            fields.append((pname, typ, _default(default)))
    return make_dataclass(name or f"{cls.__name__}Conf", fields)


def part_schema(cls: type) -> type:
    """The schema of a part class: its fields (Literal -> str), defaults and ``_target_`` (cached per class)."""
    if cls not in _PART_SCHEMAS:
        hints = typing.get_type_hints(cls)
        fields = [("_target_", str, field(default=f"{cls.__module__}.{cls.__qualname__}"))]
        for f in dataclasses.fields(cls):
            fields.append((f.name, _field_type(hints.get(f.name, Any)), field(default=f.default)))
        _PART_SCHEMAS[cls] = make_dataclass(f"{cls.__name__}Conf", fields)
    return _PART_SCHEMAS[cls]


def _part_field(default: Part) -> tuple[type, Any]:
    """(type, field) of a part-valued constructor parameter: the part's schema filled with ``default``'s values."""
    conf = part_schema(type(default))
    values = default.get_params()
    return conf, field(default_factory=lambda: conf(**values))


_PART_SCHEMAS: dict[type, type] = {}


ClassicalConf = schema_of(ClassicalPipeline, "workbench.pipelines.classical.ClassicalPipeline")
ClusterConf = schema_of(ClusterPipeline, "workbench.pipelines.cluster.ClusterPipeline")
RBFConf = schema_of(RBFPipeline, "workbench.pipelines.rbf.RBFPipeline")
SEMConf = schema_of(SEMPipeline, "workbench.pipelines.sem.SEMPipeline")
ARXConf = schema_of(ARXPipeline, "workbench.pipelines.linear.ARXPipeline")
OEConf = schema_of(OEPipeline, "workbench.pipelines.linear.OEPipeline")
NeuralSSConf = schema_of(NeuralSSPipeline, "workbench.pipelines.neural_ss.NeuralSSPipeline")
MRDamperDataConf = schema_of(MRDamperData, "workbench.data.MRDamperData")
CSVDataConf = schema_of(CSVData, "workbench.data.CSVData")
BoucWenDataConf = schema_of(BoucWenData, "workbench.data.BoucWenData")


def _parts() -> list[type]:
    """Every pipeline part class (the subclasses of :class:`Part`, recursively)."""
    out, todo = [], list(Part.__subclasses__())
    while todo:
        cls = todo.pop()
        out.append(cls)
        todo += cls.__subclasses__()
    return out


#: The closed list of classes a config may build (``_target_`` -> class): the data builders, the pipelines
#: and their parts of the registered ``conf/`` groups. ``_target_`` strings are looked up here, never
#: imported: a ``_target_`` read from a run's ``summary.json`` (``experiments/figures.py``) or typed on the
#: command line cannot name ``builtins.open``, ``torch.load`` or any other callable (docs/reliability.md).
TARGETS: dict[str, type] = {
    "workbench.data.MRDamperData": MRDamperData,
    "workbench.data.CSVData": CSVData,
    "workbench.data.BoucWenData": BoucWenData,
    "workbench.pipelines.classical.ClassicalPipeline": ClassicalPipeline,
    "workbench.pipelines.cluster.ClusterPipeline": ClusterPipeline,
    "workbench.pipelines.rbf.RBFPipeline": RBFPipeline,
    "workbench.pipelines.sem.SEMPipeline": SEMPipeline,
    "workbench.pipelines.linear.ARXPipeline": ARXPipeline,
    "workbench.pipelines.linear.OEPipeline": OEPipeline,
    "workbench.pipelines.neural_ss.NeuralSSPipeline": NeuralSSPipeline,
    **{f"{c.__module__}.{c.__qualname__}": c for c in (MRDamperData, CSVData, BoucWenData, *_parts())},
}
_DATA_BASES = (MRDamperData, CSVData, BoucWenData)
_PIPELINE_BASES = (
    ClassicalPipeline,
    ClusterPipeline,
    RBFPipeline,
    SEMPipeline,
    ARXPipeline,
    OEPipeline,
    NeuralSSPipeline,
)


def targets(role: str) -> tuple[str, ...]:
    """The names in :data:`TARGETS` of one ``role``: ``"data"`` (data builders), ``"pipeline"`` or ``"part"``."""
    bases = {"data": _DATA_BASES, "pipeline": _PIPELINE_BASES, "part": (Part,)}[role]
    return tuple(t for t, c in TARGETS.items() if issubclass(c, bases))


def register_target(cls: type) -> str:
    """Add ``cls`` (a subclass of a data builder, a pipeline or a part of :data:`TARGETS`) to the closed list
    under ``module.qualname``, and return that name. For code that imports the workbench (a test's fault
    injection, a user's own data builder in a script); no file or config can add a class."""
    if not isinstance(cls, type) or not issubclass(cls, (*_DATA_BASES, *_PIPELINE_BASES, Part)):
        raise TypeError(f"{cls!r} is not a data builder, pipeline or part class of the workbench")
    name = f"{cls.__module__}.{cls.__qualname__}"
    TARGETS[name] = cls
    return name


@dataclasses.dataclass
class SystemConf:
    """The ``system`` group: the damper's (or oscillator's) parameter set, recorded in the summary.

    ``name``: the set's name (``conf/system/<name>.yaml``); ``params``: its parameters, which the data's
    ``params`` default to (``${system.params}``).
    """

    name: str = "leva_piroddi_2002"
    params: dict = field(default_factory=dict)


@dataclasses.dataclass
class CompareConf:
    """Top level of ``experiments/compare.py``."""

    seed: int = 0
    pipelines: list = field(default_factory=lambda: ["arx", "oe", "classical", "cluster", "sem", "rbf", "neural_ss"])
    catalog: dict = field(default_factory=dict)
    data: Any = None
    system: SystemConf = field(default_factory=SystemConf)
    tracking: TrackingOptions = field(default_factory=TrackingOptions)
    analysis: AnalysisSettings = field(default_factory=AnalysisSettings)
    blas_threads: int = 1
    # processes fitting the pipelines side by side, this one included: an integer >= 1, or "auto" (the usable
    # cores, at most one per pipeline, in a single run; 1 in a multirun job, whose launcher owns the parallelism)
    pipeline_jobs: Any = "auto"
    pipeline_timeout_s: float = 900.0
    data_cache: str | None = "outputs/.cache/data"  # simulated data cached by recipe hash ("" or null: off)
    output_dir: str | None = None
    overwrite: bool = False  # replace the outputs of an earlier run in the output directory (else refused)
    # the run index (workbench.runs.index): None = $WORKBENCH_RUN_INDEX or outputs/runs.sqlite; "off": none
    run_index: str | None = None
    compensation: Optional[CompensationSettings] = None  # noqa: UP045 - experiment=compensation sets it
    tune: Optional[TuneSettings] = None  # noqa: UP045 - experiment=tune / bouc_wen_tune set it (a settings search)


@dataclasses.dataclass
class BoundingStructureConf:
    """Top level of ``experiments/bounding_structure.py`` (the paper reproduction); the nested settings are the
    experiment's own dataclasses, which check their values when the config is converted."""

    seed: int = 0
    output_dir: str | None = None
    n_random_models: int = 50
    examples: ExamplesSettings = field(default_factory=ExamplesSettings)
    model_19: Model19Settings = field(default_factory=Model19Settings)
    data: Any = None
    system: SystemConf = field(default_factory=SystemConf)
    tracking: TrackingOptions = field(default_factory=TrackingOptions)


#: this process's run-directory suffix: pid (unique among the machine's running processes) and 16 random
#: bits (apart across machines sharing a file system); ``${unique:}`` in conf/compare.yaml
UNIQUE = f"{os.getpid():x}{secrets.token_hex(2)}"


def register(cs: ConfigStore | None = None) -> ConfigStore:
    """Store every schema under ``schema/...`` and the ``unique`` resolver (idempotent).

    ``${unique:}`` is cached per config (Hydra copies the cache into every job's config, so a job
    resolves the sweep directory its launcher created) and constant within a process.
    """
    if not OmegaConf.has_resolver("unique"):
        OmegaConf.register_new_resolver("unique", lambda: UNIQUE, use_cache=True)
    cs = cs or ConfigStore.instance()
    cs.store(name="compare_schema", node=CompareConf)
    cs.store(name="bounding_structure_schema", node=BoundingStructureConf)
    cs.store(group="pipeline", name="classical_schema", node=ClassicalConf)
    cs.store(group="pipeline", name="cluster_schema", node=ClusterConf)
    cs.store(group="pipeline", name="rbf_schema", node=RBFConf)
    cs.store(group="pipeline", name="sem_schema", node=SEMConf)
    cs.store(group="pipeline", name="arx_schema", node=ARXConf)
    cs.store(group="pipeline", name="oe_schema", node=OEConf)
    cs.store(group="pipeline", name="neural_ss_schema", node=NeuralSSConf)
    cs.store(group="data", name="mr_damper_schema", node=MRDamperDataConf)
    cs.store(group="data", name="csv_schema", node=CSVDataConf)
    cs.store(group="data", name="bouc_wen_schema", node=BoucWenDataConf)
    cs.store(group="tracking", name="tracking_schema", node=TrackingOptions)
    cs.store(group="system", name="system_schema", node=SystemConf)
    return cs
