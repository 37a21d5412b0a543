"""The README's headline table is the output of the command named beside it (issue 31, item 5).

Reruns ``experiments/compare.py -m 'seed=range(5)' tracking=off`` (the default damper comparison over seeds 0–4) and
compares every median / worst RRSE of the README's table with the sweep's ``sweep.csv`` (the figures are printed
to three significant digits: 1 % relative, which also covers BLAS differences between CPUs of the kind), and the
count of stable models with the jobs' summaries exactly, and issue 31's k-step criterion on every polynomial model.
Slow: five full default runs (~2 min on a quiet 2-core machine).
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest

from tests.integration.sweeps import job_pipelines, run_sweep

ROOT = Path(__file__).resolve().parents[2]
#: the README's row labels -> pipeline names
LABELS = {
    "`arx`": "arx",
    "`oe`": "oe",
    "classical": "classical",
    "cluster-based": "cluster",
    "`sem`": "sem",
    "RBF-NARX": "rbf",
    "`neural_ss`": "neural_ss",
}
SETS = ["random", "sine_3hz", "sine_1hz", "loading_unloading"]
POLYNOMIAL = ["classical", "cluster", "sem"]


def readme_headline() -> dict[str, dict[str, object]]:
    """pipeline -> {set: (median, worst), "stable": n} from the README's headline table."""
    text = (ROOT / "README.md").read_text()
    rows = re.findall(r"^\| (.+?) \| [^|]+ \| (.+?) \| (.+?) \| (.+?) \| (.+?) \| [^|]+ \| (\d) of 5 \|$", text, re.M)
    out: dict[str, dict[str, object]] = {}
    for label, *cells, stable in rows:
        name = next((p for k, p in LABELS.items() if k in label), None)
        if name is None:
            continue
        out[name] = {s: tuple(float(x) for x in c.split(" / ")) for s, c in zip(SETS, cells)} | {"stable": int(stable)}
    return out


def test_the_readme_headline_table_is_parsed_whole():
    table = readme_headline()
    assert sorted(table) == sorted(LABELS.values())
    assert all(len(v) == len(SETS) + 1 for v in table.values())


@pytest.mark.slow
def test_the_readme_headline_table_is_what_its_command_gives(tmp_path):
    sweep = run_sweep(tmp_path, ["seed=range(5)"], timeout=1800)
    jobs = job_pipelines(sweep, 5)
    with open(sweep / "sweep.csv") as fh:
        got = {(row["pipeline"], row["set"]): row for row in csv.DictReader(fh)}
    for name, want in readme_headline().items():
        for s in SETS:
            row = got[(name, s)]
            median, worst = float(row["rrse_median"]), float(row["rrse_worst"])
            assert median == pytest.approx(want[s][0], rel=0.01), (name, s, "median")
            assert worst == pytest.approx(want[s][1], rel=0.01), (name, s, "worst")
        stable = sum(bool(runs[name]["stable"]) for runs in jobs)
        assert stable == want["stable"], name
    # issue 31's k-step criterion, which the README states: for every polynomial model and set, the k-step RRSE
    # for every k = 1..100 stays within max(1.5 x its free-run RRSE, 0.1)
    for j, runs in enumerate(jobs):
        for name in POLYNOMIAL:
            for s in SETS:
                v = runs[name]["validation"][s]
                assert not v["diverged"], (j, name, s)
                assert v["k_step_stability"]["max_rrse"] <= max(1.5 * v["rrse"], 0.1), (j, name, s)
