"""Sweeps aggregate the correlation-test verdicts: share of seeds passing each function beside the RRSE."""

import csv
import io
import json

from workbench.experiment.sweep import aggregate, collect, residual_pass_counts, to_csv, to_markdown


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
