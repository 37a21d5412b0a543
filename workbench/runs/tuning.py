"""Settings search (docs/design.md, "Settings search as a Hydra sweep"): what one trial of a search scores.

A trial is one setting of a pipeline fitted on several realizations (seeds: noise draws and, for the oscillator,
excitations) of the same data recipe. Its score is the mean over the realizations of the mean free-run RRSE on
the chosen validation sets; a realization whose model diverged, failed or lacks a set scores ``inf`` (the search
must never prefer a setting that blows up on one draw). The test sets of a data source are never scored.

The application (``workbench.app.tuning``) runs the realizations and hands Optuna the score; this module only
reads summaries (plain dicts), so it is tested without Hydra.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from workbench.runs.quality import EVALUATED

#: the sets no choice may look at, whatever the data source (the oscillator's benchmark test records)
TEST_SETS = ("multisine_test", "sine_sweep")


@dataclass
class TuneSettings:
    """One settings search (``experiment=tune``, ``experiment=bouc_wen_tune``; the Hydra schema is this class).

    Parameters
    ----------
    pipeline : str
        The catalog entry searched (its free-run error is the objective); it is the only pipeline a trial fits.
    realizations : list of int
        Seeds of the data recipe a trial is fitted on (at least 3: one seed is an anecdote).
    sets : list of str
        Validation sets whose free-run RRSE is averaged; never a test set (``TEST_SETS``).
    base : str or None
        The experiment the search refines (``bouc_wen``; None: the default comparison): the tuned experiment file
        starts from it.
    """

    pipeline: str = "classical"
    realizations: list = field(default_factory=lambda: [0, 1, 2])
    sets: list = field(default_factory=lambda: ["validation"])
    base: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.pipeline, str) or not self.pipeline.strip():
            raise ValueError(f"tune.pipeline must be a catalog name, got {self.pipeline!r}")
        seeds = list(self.realizations or [])
        if len(seeds) < 3 or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
            raise ValueError(f"tune.realizations must list at least 3 seeds (integers >= 0), got {self.realizations!r}")
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"tune.realizations repeats a seed: {self.realizations!r}")
        names = list(self.sets or [])
        if not names or any(not isinstance(s, str) or not s for s in names):
            raise ValueError(f"tune.sets must list validation set names, got {self.sets!r}")
        if self.base is not None and (not isinstance(self.base, str) or not self.base.strip()):
            raise ValueError(f"tune.base must be an experiment name or null, got {self.base!r}")
        test = [s for s in names if s in TEST_SETS]
        if test:
            raise ValueError(f"tune.sets may not name a test set ({', '.join(test)}): choices use validation data only")


@dataclass(frozen=True)
class RealizationScore:
    """One realization of a trial: its seed, the free-run RRSE per scored set (``inf``: diverged or failed)
    and why it could not be scored (None when it could)."""

    seed: int
    rrse: dict[str, float]
    problem: str | None = None

    @property
    def score(self) -> float:
        """Mean free-run RRSE over the scored sets (``inf`` if any is missing or diverged)."""
        if self.problem is not None or not self.rrse:
            return math.inf
        return float(sum(self.rrse.values()) / len(self.rrse))


@dataclass(frozen=True)
class TrialScore:
    """A trial's realizations and its objective (mean of the realizations' scores; ``inf`` if any is)."""

    realizations: tuple[RealizationScore, ...]

    @property
    def value(self) -> float:
        """The objective Optuna minimises."""
        scores = [r.score for r in self.realizations]
        return math.inf if not scores or any(math.isinf(s) for s in scores) else float(sum(scores) / len(scores))

    @property
    def worst(self) -> float:
        """The largest realization score."""
        return max((r.score for r in self.realizations), default=math.inf)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready record (``trial.json``; ``inf`` written as None)."""

        def num(x: float) -> float | None:
            return None if math.isinf(x) else x

        return {
            "value": num(self.value),
            "worst": num(self.worst),
            "realizations": [
                {"seed": r.seed, "score": num(r.score), "rrse": {k: num(v) for k, v in r.rrse.items()},
                 "problem": r.problem}
                for r in self.realizations
            ],
        }  # fmt: skip


def realization_score(summary: Mapping[str, Any], seed: int, pipeline: str, sets: Sequence[str]) -> RealizationScore:
    """The score of one realization's run ``summary`` (``summary.json`` as a dict) for ``pipeline`` on ``sets``.

    A failed run or pipeline, a set the run did not evaluate, or a diverged free run scores ``inf`` with the
    reason in ``problem``.
    """
    entry = (summary.get("pipelines") or {}).get(pipeline)
    if not isinstance(entry, Mapping):
        return RealizationScore(seed, {}, f"pipeline {pipeline!r} not in the run ({summary.get('error') or 'absent'})")
    if entry.get("status") not in EVALUATED:  # a poor model's errors count as they are; a failed one has none
        return RealizationScore(seed, {}, f"pipeline {pipeline!r} {entry.get('status')}: {entry.get('error')}")
    validation = entry.get("validation") or {}
    rrse: dict[str, float] = {}
    for name in sets:
        metrics = validation.get(name)
        if not isinstance(metrics, Mapping):
            return RealizationScore(seed, rrse, f"validation set {name!r} not evaluated (has: {sorted(validation)})")
        value = metrics.get("rrse")
        diverged = bool(metrics.get("diverged")) or value is None or not math.isfinite(float(value))
        rrse[name] = math.inf if diverged else float(value)
    problem = next((f"free run diverged on {k!r}" for k, v in rrse.items() if math.isinf(v)), None)
    return RealizationScore(seed, rrse, problem)
