"""Sweeps aggregate the correlation-test verdicts: share of seeds passing each function beside the RRSE."""

import csv
import io
import json

from workbench.runs.sweep import aggregate, collect, residual_pass_counts, to_csv, to_markdown


def _summary(seed: int, narx_ok: dict, rrse: float) -> dict:
    tests = {"predictor": "NARX", "passed": all(narx_ok.values()), "functions": narx_ok, "tests": []}
    return {
        "schema": "workbench.summary/1",
        "run_id": f"r{seed}",
        "status": "ok",
        "pipelines": {
            "cluster": {"status": "ok", "validation": {"sine": {"rrse": rrse}}, "residual_tests": [tests]},
            "rbf": {
                "status": "ok",
                "validation": {"sine": {"rrse": 2 * rrse}},
                "residual_tests": [{"predictor": "one-step", "passed": None, "functions": {"xi_xi": None}}],
            },
        },
    }


def test_share_of_seeds_passing_each_function(tmp_path):
    verdicts = [
        {"xi_xi": True, "u_xi": True, "xi_xiu": True, "u2_xi": True, "u2_xi2": True},
        {"xi_xi": False, "u_xi": True, "xi_xiu": True, "u2_xi": None, "u2_xi2": True},
        {"xi_xi": True, "u_xi": True, "xi_xiu": False, "u2_xi": True, "u2_xi2": True},
    ]
    for job, v in enumerate(verdicts):
        d = tmp_path / str(job)
        (d / ".hydra").mkdir(parents=True)
        (d / ".hydra" / "overrides.yaml").write_text(f"- seed={job}\n")
        (d / "summary.json").write_text(json.dumps(_summary(job, v, 0.1 + job / 100)))
    table = collect(tmp_path)
    counts = residual_pass_counts(table)[("cluster",)]["NARX"]
    assert counts["xi_xi"] == (2, 3) and counts["xi_xiu"] == (2, 3) and counts["all"] == (1, 3)
    assert counts["u2_xi"] == (2, 2)  # not applicable in one run: not counted
    assert residual_pass_counts(table)[("rbf",)]["one-step"]["xi_xi"] == (0, 0)
    rows = aggregate(table)
    cl = next(r for r in rows if r["pipeline"] == "cluster")
    assert cl["residuals_NARX_all_pass_share"] == 1 / 3 and abs(cl["rrse_mean"] - 0.11) < 1e-12
    md = to_markdown(table, rows)
    assert "NARX: ξξ 2/3 · uξ 3/3 · ξ(ξu) 2/3 · (u²)'ξ 2/2 · (u²)'ξ² 3/3 · all 1/3" in md
    header = next(csv.reader(io.StringIO(to_csv(rows))))
    assert "residuals_NARX_xi_xi_pass_share" in header


def test_median_and_worst_over_the_realizations_count_a_diverged_run_as_infinite(tmp_path):
    """Results are distributions: the sweep table gives median and worst beside mean ± std; a diverged run is
    the worst (∞) and is left out of the mean, never out of the median."""
    per_seed = [0.10, 0.30, 0.20, None]  # seed 3 diverged on the set
    for job, rrse in enumerate(per_seed):
        d = tmp_path / str(job)
        (d / ".hydra").mkdir(parents=True)
        (d / ".hydra" / "overrides.yaml").write_text(f"- seed={job}\n")
        doc = _summary(job, {"xi_xi": True}, rrse or 0.0)
        if rrse is None:
            doc["pipelines"]["cluster"]["validation"]["sine"] = {"rrse": None, "diverged": True}
        (d / "summary.json").write_text(json.dumps(doc))
    rows = aggregate(collect(tmp_path))
    cl = next(r for r in rows if r["pipeline"] == "cluster")
    assert cl["diverged"] == 1 and cl["rrse_n"] == 3 and abs(cl["rrse_mean"] - 0.2) < 1e-12
    assert cl["rrse_median"] == 0.25 and cl["rrse_worst"] == float("inf")  # median of 0.1, 0.2, 0.3, ∞
    rbf = next(r for r in rows if r["pipeline"] == "rbf")
    # 2 × (0.1, 0.3, 0.2, 0.0): the median of 0, 0.2, 0.4, 0.6 and the largest
    assert abs(rbf["rrse_median"] - 0.3) < 1e-12 and rbf["rrse_worst"] == 0.6
    md = to_markdown(collect(tmp_path), rows)
    assert "| cluster | 0.2500 / ∞ |" in md and "| rbf | 0.3000 / 0.6000 |" in md
