"""The README's library example runs as written and prints what its comments say."""

import re

from ..conftest import ROOT


def test_readme_python_example_runs(capsys):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    ns: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), ns)
    out = capsys.readouterr().out
    # every number a `print(...)  # comment` promises is printed: the comment up to its first "..." is in the output
    promised = [c.split("...")[0].strip() for c in re.findall(r"^print\(.*\)  # (.*)$", blocks[0], flags=re.M)]
    checked = [p for p in promised if re.search(r"\d", p)]
    assert checked, "no printed number to check"
    for p in checked:
        assert p in out, (p, out[:300])
    assert "P = regressor_matrix(pool, signals)  # (1497, 455)" in blocks[0] and ns["P"].shape == (1497, 455)
    assert "# 455 Terms, 35 clusters" in blocks[0] and len(ns["pool"]) == 455
    assert len({t.cluster for t in ns["pool"]}) == 35
    assert "F(k) = " in out and "[N/(V·(cm/s))] E(k-1)·v(k-1)" in out  # physical units, channel names
    H = ns["H"]
    assert set(H.branches) == {"loading", "unloading"} and H.branches["loading"].y.shape[0] == 41
    assert ns["res"].chosen_size >= 4
    ref = ns["ref"]
    assert ref.free_run_rrse_after <= ref.free_run_rrse_before  # refinement never worse on its own record
    sem = ns["sem"]
    assert len(sem.model.terms) <= 8 and sem.steps.sem.history[0].action == "start"
    exec(compile(blocks[1], "README.md (validation)", "exec"), ns)  # the validation example continues the first
    assert ns["y20"].shape == (len(ns["val"]),) and ns["m"].covariance is not None
    assert "stable for -0.33 ± 0.00 < x̄2x̄3 < 4.21 ± 0.02" in capsys.readouterr().out


def test_readme_model_outside_the_workbench_runs(capsys, tmp_path, monkeypatch):
    """The section "Using a model outside the workbench": arrays in, a file, a loaded model that simulates raw
    data in newtons, and its equation; the loaded model is the fitted one and its RMSE the one printed."""
    import numpy as np

    text = (ROOT / "README.md").read_text()
    section = text.split("### Using a model outside the workbench", 1)[1]
    block = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    assert len(block.strip().splitlines()) <= 16
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    out = capsys.readouterr().out
    model, fitted, test = ns["model"], ns["fitted"], ns["test"]
    assert (tmp_path / "classical.json").is_file()
    assert model.model.terms == fitted.model.terms and np.array_equal(model.model.theta, fitted.model.theta)
    L = model.max_lag
    rmse = float(np.sqrt(np.mean((ns["sim"].y - test.output)[L:] ** 2)))
    assert f"free-run RMSE {rmse:.3g} N" in out and rmse < 0.2 * float(np.std(test.output))
    assert out.count("\n") > 5 and "F(k) = " in out and "[N/V]" in out  # one term per line, coefficient units
    # the steady force in newtons at 1 V, 5 cm/s: the normalised equilibria times the output's scale
    s = model.scales
    norm = model.equilibria([1.0 / s.input_scales[0], 5.0 / s.input_scales[1], 1.0 / s.input_scales[2]])
    phys = model.equilibria({"E": 1.0, "v": 5.0, "sign(v)": 1.0}, scaled=False)
    assert phys and [e.y for e in phys] == [e.y * s.output_scale for e in norm] and "Equilibrium(y=" in out
