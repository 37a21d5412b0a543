"""The order in which parallel workers take pipelines (workbench.runs.workers.longest_first): wall time only."""

from workbench.pipelines import ClassicalPipeline, RBFPipeline, SEMPipeline
from workbench.pipelines.parts import FROLSSelection, Refinement
from workbench.runs.evaluation import PipelineSpec
from workbench.runs.workers import longest_first


def spec(pipe) -> PipelineSpec:
    return PipelineSpec(pipe.name, type(pipe).__name__, pipeline=pipe)


def test_a_large_refined_classical_fit_is_taken_first_and_a_small_one_after_the_networks():
    big = ClassicalPipeline("big", selection=FROLSSelection(n_terms=90), refinement=Refinement(mode="simulation"))
    plain = ClassicalPipeline("plain", selection=FROLSSelection(n_terms=90))  # no refinement: weight 1
    small = ClassicalPipeline("small", selection=FROLSSelection(n_terms=20), refinement=Refinement(mode="simulation"))
    order = [e.name for e in longest_first([spec(p) for p in (plain, small, RBFPipeline(), SEMPipeline(), big)])]
    assert order == ["big", "sem", "rbf", "small", "plain"]
    assert big.SCHEDULE_WEIGHT == 1 + (90 / 40) ** 2 and plain.SCHEDULE_WEIGHT == 1.0


def test_the_neural_models_weight_is_its_training_work():
    """1 + epochs × batches × batch size × horizon / 10⁶: the damper default's 300 epochs first, 30 after sem."""
    from workbench.pipelines.neural_ss import NeuralSSPipeline, SimulationTraining

    default, short = NeuralSSPipeline(), NeuralSSPipeline("short", training=SimulationTraining(epochs=30))
    assert default.SCHEDULE_WEIGHT == 1 + 300 * 20 * 32 * 50 / 1e6
    order = [e.name for e in longest_first([spec(p) for p in (SEMPipeline(), short, default)])]
    assert order == ["neural_ss", "sem", "short"]
