"""scikit-learn conventions of every estimator, the typed Fitted protocol, and one source per parameter table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from workbench.data import MRDamperData
from workbench.narx.steps import SelectionSteps
from workbench.pipelines.base import Fitted, Pipeline
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.rbf import RBFPipeline
from workbench.systems.mr_damper import PARAMETER_SETS

ROOT = Path(__file__).resolve().parents[2]
SMALL = {
    ClassicalPipeline: {"n_terms": 8, "n_noise_terms": 2},
    ClusterPipeline: {"n_order": 8, "n_noise_terms": 2},
    RBFPipeline: {"n_centers": 6, "epochs": 4, "free_run_epochs": 1, "patience": 3, "log_every": 0},
}


@pytest.fixture(scope="module")
def train():
    return MRDamperData(n_samples=700, n_identification=400, validation=["random"]).build(0).identification


@pytest.mark.parametrize("cls", list(SMALL), ids=lambda c: c.__name__)
def test_generic_clone_reproduces_the_fit(cls, train):
    est = cls(**SMALL[cls])
    assert isinstance(est, Pipeline)
    clone = type(est)(**est.get_params(deep=True))
    assert clone.get_params() == est.get_params()
    a, b = est.fit(train), clone.fit(train)
    assert isinstance(a, Fitted) and isinstance(b, Fitted)
    np.testing.assert_array_equal(a.simulate(train).y, b.simulate(train).y)
    assert a.to_dict().keys() == b.to_dict().keys()


@pytest.mark.parametrize("cls", list(SMALL), ids=lambda c: c.__name__)
def test_set_params_sets_and_names_unknown_keys(cls):
    est = cls(**SMALL[cls])
    assert est.set_params(name="renamed") is est and est.get_params()["name"] == "renamed"
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['not_a_parameter'\]; allowed: \["):
        est.set_params(not_a_parameter=1)


def test_fitted_protocol_records_are_typed(train):
    cls_fit = ClusterPipeline(**SMALL[ClusterPipeline]).fit(train)
    assert isinstance(cls_fit.steps, SelectionSteps)
    assert cls_fit.steps.selection is not None and cls_fit.steps.evolution is not None
    assert cls_fit.training_ is None and dict(cls_fit.loss_history_) == {}
    rbf = RBFPipeline(**SMALL[RBFPipeline]).fit(train)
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
