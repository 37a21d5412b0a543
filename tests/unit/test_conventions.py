"""scikit-learn conventions of every estimator, the typed Fitted protocol, and one source per parameter table."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import typing
from pathlib import Path

import numpy as np
import pytest
import yaml

from workbench import pipelines
from workbench.core.parts import plain_part
from workbench.data import BoucWenData, CSVData, MRDamperData
from workbench.narx.criteria import CRITERIA, RULES
from workbench.narx.sem import SEM_CRITERIA
from workbench.narx.steps import SelectionSteps
from workbench.pipelines.base import Fitted, Pipeline
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.neural_ss import LinearInit, Networks, SimulationTraining
from workbench.pipelines.parts import (
    ClusterSelection,
    Criterion,
    Estimator,
    FROLSSelection,
    Part,
    Refinement,
    Rule,
    SEMCriterion,
    SEMSelection,
)
from workbench.pipelines.polynomial import PolynomialPipeline
from workbench.pipelines.rbf import RBFPipeline
from workbench.rbf.parts import FreeRun, Network, OneStep, Runtime, Stopping
from workbench.systems.mr_damper import PARAMETER_SETS

ROOT = Path(__file__).resolve().parents[2]
#: small settings per estimator (seconds-long fits); every estimator found by discovery must have an entry
SMALL = {
    "ClassicalPipeline": {"selection": FROLSSelection(n_terms=8), "estimator": Estimator(n_noise_terms=2)},
    "ClusterPipeline": {"selection": ClusterSelection(n_order=8), "estimator": Estimator(n_noise_terms=2)},
    "SEMPipeline": {"selection": SEMSelection(n_max=4, prerank=10)},
    "RBFPipeline": {
        "network": Network(n_centers=6),
        "one_step": OneStep(epochs=4),
        "free_run": FreeRun(epochs=1),
        "stopping": Stopping(patience=3),
        "runtime": Runtime(log_every=0),
    },
    "ARXPipeline": {"ylag": 2, "xlag": 2},
    "OEPipeline": {"ylag": 2, "xlag": 2},
    "NeuralSSPipeline": {
        "linear": LinearInit(orders=(2,)),
        "networks": Networks(hidden=4, na=2, nb=2, encoder_hidden=0),
        "training": SimulationTraining(horizon=20, batch_size=16, batches_per_epoch=4, epochs=2),
    },
}


def discover_estimators() -> list[type]:
    """Every class of ``workbench.pipelines`` with its own ``fit`` (or ``fit_dataset``, under the base class's
    ``fit``), ``get_params`` and ``set_params`` (the estimators)."""
    found = {}
    for info in pkgutil.iter_modules(pipelines.__path__):
        module = importlib.import_module(f"{pipelines.__name__}.{info.name}")
        for obj in vars(module).values():
            if (
                inspect.isclass(obj)
                and obj.__module__ == module.__name__
                and not getattr(obj, "_is_protocol", False)  # the Pipeline protocol itself
                and all(callable(getattr(obj, m, None)) for m in ("fit", "get_params", "set_params"))
                and ("fit" in vars(obj) or "fit_dataset" in vars(obj))  # its own fit, or the base class's over it
            ):
                found[obj.__name__] = obj
    return [found[k] for k in sorted(found)]


ESTIMATORS = discover_estimators()


def test_discovery_finds_every_estimator_and_each_has_small_settings():
    names = {c.__name__ for c in ESTIMATORS}
    assert {"ClassicalPipeline", "ClusterPipeline", "SEMPipeline", "RBFPipeline", "ARXPipeline", "OEPipeline"} <= names
    assert names == set(SMALL), "give a new estimator small settings in SMALL"


@pytest.fixture(scope="module")
def train():
    return MRDamperData(n_samples=700, n_identification=400, validation=["random"]).build(0).identification


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_generic_clone_reproduces_the_fit(cls, train):
    est = cls(**SMALL[cls.__name__])
    assert isinstance(est, Pipeline)
    clone = type(est)(**est.get_params(deep=False))  # scikit-learn's clone
    assert clone.get_params() == est.get_params()
    a, b = est.fit(train), clone.fit(train)
    assert isinstance(a, Fitted) and isinstance(b, Fitted)
    np.testing.assert_array_equal(a.simulate(train).y, b.simulate(train).y)
    assert a.to_dict().keys() == b.to_dict().keys()


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_set_params_sets_and_names_unknown_keys(cls):
    est = cls(**SMALL[cls.__name__])
    assert est.set_params(name="renamed") is est and est.get_params()["name"] == "renamed"
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['not_a_parameter'\]; allowed: \["):
        est.set_params(not_a_parameter=1)


@pytest.mark.parametrize("cls", [c for c in ESTIMATORS if issubclass(c, PolynomialPipeline)], ids=lambda c: c.__name__)
def test_nested_parts_follow_get_params_deep_and_set_params(cls):
    est = cls()
    deep, shallow = est.get_params(deep=True), est.get_params(deep=False)
    parts = {k: v for k, v in shallow.items() if isinstance(v, Part)}
    assert parts and set(parts) == set(cls.PARTS)
    for key, part in parts.items():
        for field, value in part.get_params().items():
            assert deep[f"{key}__{field}"] == value
    default_mode = est.refinement.mode
    other = "simulation" if default_mode == "none" else "none"
    assert est.set_params(refinement__mode=other, refinement__max_nfev=7) is est
    assert est.refinement.mode == other and est.refinement.max_nfev == 7
    assert cls().refinement.mode == default_mode  # the shared default part is immutable, not mutated
    with pytest.raises(ValueError, match=r"refinement__mode must be one of \['none', 'simulation'\], got 'often'"):
        est.set_params(refinement__mode="often")
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['refinement__strss'\]"):
        est.set_params(refinement__strss=1.0)


@pytest.mark.parametrize(
    "part, key, bad",
    [
        (Estimator, "method", "gls"),
        (Estimator, "n_noise_terms", -1),
        (Estimator, "tol", 0.0),
        (FROLSSelection, "criterion", "nonsense"),
        (FROLSSelection, "rule", "sometimes"),
        (FROLSSelection, "n_terms", 0),
        (ClusterSelection, "zero_rtol", 1.0),
        (ClusterSelection, "lags", "some"),
        (ClusterSelection, "n_order", True),
        (SEMSelection, "criterion", "fpe"),
        (SEMSelection, "srr_tol", -1e-3),
        (Refinement, "mode", "yes"),
        (Refinement, "max_nfev", 0),
        (Refinement, "stress", float("nan")),
        (Network, "n_centers", 0),
        (Network, "kmeans_points", 3),
        (OneStep, "lr", 0.0),
        (FreeRun, "epochs", -1),
        (Stopping, "validation_fraction", 1.0),
        (Runtime, "device", "tpu"),
    ],
)
def test_parts_refuse_a_bad_value_when_built_naming_the_field(part, key, bad):
    with pytest.raises(ValueError, match=rf"^{key} must be"):
        part(**{key: bad})


@pytest.mark.parametrize("part", [FROLSSelection, ClusterSelection, SEMSelection], ids=lambda c: c.__name__)
def test_every_selection_part_selects_with_the_same_call(part):
    """A selection part does its work (PySINDy's parts each fit): ``select(pool, signals, spec)`` in every one,
    the call the polynomial pipelines make."""
    assert list(inspect.signature(part.select).parameters) == ["self", "pool", "signals", "spec"]


def test_literal_modes_are_the_core_s_own_lists():
    assert set(typing.get_args(Criterion)) == set(CRITERIA)
    assert typing.get_args(Rule) == RULES
    assert set(typing.get_args(SEMCriterion)) == set(SEM_CRITERIA)


def _yaml_defaults_differ(values: dict, defaults: dict, where: str) -> list[str]:
    """Keys of a conf/pipeline YAML whose value differs from the constructor's default (parts compared field by
    field; interpolations such as ``${seed}`` skipped)."""
    out = []
    for key, value in values.items():
        if key == "defaults" or (isinstance(value, str) and value.startswith("${")):
            continue
        assert key in defaults, f"{where}.{key} is not a constructor parameter"
        default = defaults[key]
        if isinstance(default, Part):
            out += _yaml_defaults_differ(value, plain_part(default), f"{where}.{key}")
        elif value != default:
            out.append(f"{where}.{key}: {value!r} != {default!r}")
    return out


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_pipeline_yaml_values_equal_the_constructor_defaults(cls):
    """conf/pipeline/<name>.yaml restates no default differently from the constructor (defaults written once)."""
    name = cls().get_params()["name"]
    values = yaml.safe_load((ROOT / "conf" / "pipeline" / f"{name}.yaml").read_text())
    assert values["defaults"][0] == f"{name}_schema"
    assert _yaml_defaults_differ(values, cls().get_params(deep=False), name) == []


@pytest.mark.parametrize("name, cls", [("mr_damper", MRDamperData), ("bouc_wen", BoucWenData), ("csv", CSVData)])
def test_data_yaml_values_equal_the_constructor_defaults(name, cls):
    values = yaml.safe_load((ROOT / "conf" / "data" / f"{name}.yaml").read_text())
    defaults = {k: p.default for k, p in inspect.signature(cls.__init__).parameters.items() if k != "self"}
    as_lists = {k: list(v) if isinstance(v, tuple) else v for k, v in defaults.items()}
    assert _yaml_defaults_differ(values, as_lists, name) == []


def test_fitted_protocol_records_are_typed(train):
    cls_fit = ClusterPipeline(**SMALL["ClusterPipeline"]).fit(train)
    assert isinstance(cls_fit.steps, SelectionSteps)
    assert cls_fit.steps.selection is not None and cls_fit.steps.evolution is not None
    assert cls_fit.training_ is None and dict(cls_fit.loss_history_) == {}
    rbf = RBFPipeline(**SMALL["RBFPipeline"]).fit(train)
    assert rbf.steps == SelectionSteps()  # a network has no structure selection
    assert rbf.training_ is not None and rbf.training_.epochs_one_step >= 1
    assert len(rbf.loss_history_["epoch"]) == rbf.training_.epochs_one_step + rbf.training_.epochs_free_run


@pytest.mark.parametrize("name", sorted(PARAMETER_SETS))
def test_system_configs_restate_the_parameter_tables_exactly(name):
    """conf/system/<name>.yaml and systems.mr_damper.PARAMETER_SETS: one table, checked here."""
    cfg = yaml.safe_load((ROOT / "conf" / "system" / f"{name}.yaml").read_text())
    assert cfg["name"] == name
    assert cfg["params"] == pytest.approx(PARAMETER_SETS[name].to_dict())
    assert set(cfg["params"]) == set(PARAMETER_SETS[name].to_dict())


def test_bounding_structure_yaml_values_equal_the_schema_defaults():
    """conf/bounding_structure.yaml restates the reproduction's settings exactly as their dataclasses default."""
    from omegaconf import OmegaConf

    from workbench.app.schema import BoundingStructureConf

    values = yaml.safe_load((ROOT / "conf" / "bounding_structure.yaml").read_text())
    defaults = OmegaConf.to_container(OmegaConf.structured(BoundingStructureConf))
    for key in ("seed", "output_dir", "n_random_models", "examples", "model_19"):
        assert values[key] == defaults[key], key
