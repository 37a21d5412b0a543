"""What a trial of a settings search scores (workbench.runs.tuning): the mean free-run RRSE on the chosen
validation sets, inf for a diverged, failed or unevaluated realization, never a test set."""

from __future__ import annotations

import math

import pytest

from workbench.runs.tuning import TrialScore, TuneSettings, realization_score


def _summary(status="ok", **sets):
    validation = {k: {"rrse": v, "diverged": v is None} for k, v in sets.items()}
    return {"pipelines": {"classical": {"status": status, "error": None, "validation": validation}}}


def test_a_realization_scores_the_mean_rrse_of_its_sets_and_a_poor_model_counts_as_it_is():
    r = realization_score(_summary(a=0.1, b=0.3, c=9.0), 4, "classical", ["a", "b"])
    assert r.score == pytest.approx(0.2, rel=1e-15) and r.problem is None and r.seed == 4
    poor = realization_score(_summary("poor", a=1.5), 0, "classical", ["a"])
    assert poor.score == 1.5


@pytest.mark.parametrize(
    "summary, why",
    [
        (_summary(a=0.1, b=None), "free run diverged on 'b'"),
        (_summary(a=0.1), "validation set 'b' not evaluated"),
        (_summary("failed", a=0.1, b=0.1), "pipeline 'classical' failed"),
        ({"pipelines": {}, "error": "bad key"}, "pipeline 'classical' not in the run (bad key)"),
    ],
)
def test_a_diverged_missing_or_failed_realization_scores_inf_with_its_reason(summary, why):
    r = realization_score(summary, 0, "classical", ["a", "b"])
    assert math.isinf(r.score) and r.problem.startswith(why)


def test_a_trial_is_the_mean_of_its_realizations_and_inf_if_any_is():
    ok = [realization_score(_summary(a=x), i, "classical", ["a"]) for i, x in enumerate((0.1, 0.2, 0.6))]
    t = TrialScore(tuple(ok))
    assert t.value == pytest.approx(0.3, rel=1e-15) and t.worst == 0.6
    bad = TrialScore((*ok, realization_score(_summary(a=None), 3, "classical", ["a"])))
    assert (
        math.isinf(bad.value) and bad.as_dict()["value"] is None and bad.as_dict()["realizations"][3]["score"] is None
    )


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"realizations": [0, 1]}, "tune.realizations must list at least 3"),
        ({"realizations": [0, 1, 1]}, "tune.realizations repeats"),
        ({"realizations": [0, 1, -2]}, "tune.realizations must list at least 3"),
        ({"sets": []}, "tune.sets must list"),
        ({"sets": ["validation", "multisine_test"]}, "tune.sets may not name a test set (multisine_test)"),
        ({"pipeline": ""}, "tune.pipeline must be"),
        ({"base": ""}, "tune.base must be"),
    ],
)
def test_bad_search_settings_are_refused_by_key(kwargs, key):
    with pytest.raises(ValueError, match=None) as exc:
        TuneSettings(**kwargs)
    assert str(exc.value).startswith(key)
