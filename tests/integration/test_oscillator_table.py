"""docs/results.md's oscillator table is the output of the command named above it (issue 31, item 5).

Reruns ``experiments/compare.py -m experiment=bouc_wen_seeds tracking=off`` (the oscillator's default comparison over
realizations 0–4) and compares the median / worst free-run RMSE of every row of the experiment's own settings with the
jobs' summaries (the figures are printed to three significant digits: 1 % relative, which also covers BLAS
differences between CPUs of the kind), and the count of stable models exactly. Slow: five full oscillator runs
(~6 min on a quiet 2-core machine).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tests.integration.sweeps import job_pipelines, run_sweep

ROOT = Path(__file__).resolve().parents[2]
#: the rows of the experiment's own settings: a label the row starts with -> pipeline
ROWS = {
    "| `arx` | orders": "arx",
    "| `oe` | (ARX": "oe",
    "| classical | **AIC, the searched settings": "classical",
    "| cluster | AIC |": "cluster",
    "| `sem` | **AIC, the better of two starts": "sem",
    "| RBF-NARX |": "rbf",
    "| `neural_ss` (`experiment=bouc_wen`: the default size": "neural_ss",
}
SETS = ["validation", "multisine_test", "sine_sweep"]
HEADING = "### Five realizations, the linear baselines and the two ways of sizing"
SUPERSCRIPT = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")


def _number(text: str) -> float:
    """'2.51·10⁻⁵' -> 2.51e-5."""
    m = re.fullmatch(r"\*{0,2}([\d.]+)·10([⁻⁰¹²³⁴⁵⁶⁷⁸⁹]+)\*{0,2}", text.strip())
    assert m, text
    return float(m.group(1)) * 10.0 ** int(m.group(2).translate(SUPERSCRIPT))


def results_table() -> dict[str, dict[str, object]]:
    """pipeline -> {set: (median, worst), "stable": n} from docs/results.md's oscillator table."""
    out: dict[str, dict[str, object]] = {}
    text = (ROOT / "docs" / "results.md").read_text()
    section = text[text.index(HEADING) :]
    for line in section[: section.index("\n#", len(HEADING))].splitlines():
        name = next((p for label, p in ROWS.items() if line.startswith(label)), None)
        if name is None or name in out:
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        pairs = [tuple(_number(x) for x in c.strip("*").split(" / ")) for c in cells[3:6]]
        stable = int(re.match(r"(\d) of 5", cells[6]).group(1))
        out[name] = dict(zip(SETS, pairs)) | {"stable": stable}
    return out


def test_the_oscillator_table_is_parsed_whole():
    table = results_table()
    assert sorted(table) == sorted(ROWS.values())
    assert table["classical"]["multisine_test"] == pytest.approx((2.26e-5, 2.67e-5))


@pytest.mark.slow
def test_the_oscillator_table_is_what_its_command_gives(tmp_path):
    runs = job_pipelines(run_sweep(tmp_path, ["experiment=bouc_wen_seeds"], timeout=3600), 5)
    for name, want in results_table().items():
        for s in SETS:
            got = [
                np.inf if p[name]["validation"][s]["diverged"] else p[name]["validation"][s]["rmse_physical"]
                for p in runs
            ]
            assert np.median(got) == pytest.approx(want[s][0], rel=0.01), (name, s, "median")
            assert max(got) == pytest.approx(want[s][1], rel=0.01), (name, s, "worst")
        assert sum(bool(p[name]["stable"]) for p in runs) == want["stable"], name
