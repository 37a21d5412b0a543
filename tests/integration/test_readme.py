"""The README: its library examples run as written and print what their comments say, its shape (what it is
first, the two commands, Python 3.11), its links resolve, and every command line in it runs in a test."""

import re
from pathlib import Path

import pytest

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


# -- the README's shape, its links and every command line (issue 34 item 2) --------------------------------

SETUP = "python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/python experiments/compare.py"
TESTS = "python3 -m venv .venv && .venv/bin/pip install -e '.[test,joblib,submitit,figures,tune]' && .venv/bin/python -m pytest"
#: the README's placeholders and what stands for them in the tests
RUN_DIR, SWEEP_DIR, REF1, REF2 = "outputs/DATE/TIME-<unique>", "multirun/DATE/TIME", "609e2b5f8c", "e1b20dba7b"


def _readme() -> str:
    return (ROOT / "README.md").read_text()


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped (``-`` and ``_`` kept), spaces -> ``-``."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def _commands(text: str) -> list[str]:
    """Every command line of the README's bash blocks: continuations joined, comments dropped."""
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for cmd in block.replace("\\\n", " ").splitlines():
            cmd = re.sub(r"\s+#\s.*$", "", cmd).strip()
            if cmd and not cmd.startswith("#"):
                out.append(cmd)
    return out


def test_readme_says_what_it_is_first_then_the_two_commands_with_the_python_version():
    text = _readme()
    lines = text.splitlines()
    head = "\n".join(lines[:15])
    assert "Martins & Aguirre" in head and "bounding structure" in head and "Hydra" in head and "rerun" in head
    assert re.search(r"!\[[^\]]+\]\(docs/img/\w+\.png\)", head), "one picture in the first 15 lines"
    first = re.search(r"```bash\n(.*?)```", text, flags=re.S)
    cmds = _commands(first.group(0))
    assert cmds == [SETUP, TESTS]  # byte for byte: .ci/run runs the second
    assert TESTS.replace("pip install -e", "pip install -q -e") in (ROOT / ".ci" / "run").read_text()  # quieter
    before = text[: first.start()].splitlines()[-4:]
    assert any("Python 3.11" in ln for ln in before), before  # the version beside the commands
    assert len(lines) <= 320, len(lines)


def test_readme_links_and_images_resolve():
    text = _readme()
    targets = re.findall(r"\]\(([^)\s]+)\)", text)
    local = [t for t in targets if not t.startswith(("http://", "https://"))]
    assert local
    for t in local:
        path, _, anchor = t.partition("#")
        f = ROOT / path
        assert f.is_file(), t
        if anchor:
            heads = [_slug(h) for h in re.findall(r"^#+ (.*)$", f.read_text(), flags=re.M)]
            assert anchor in heads, (t, heads)


def test_every_readme_command_line_is_one_the_tests_run():
    """Each line is of a kind the tests below run (so a new line without a test fails here)."""
    kinds = (
        SETUP,
        TESTS,
        ".venv/bin/python experiments/compare.py",
        ".venv/bin/python experiments/bounding_structure.py",
        ".venv/bin/python experiments/aggregate.py",
        ".venv/bin/python experiments/runs.py",
        ".venv/bin/python experiments/figures.py",
        ".venv/bin/rerun",
    )
    for cmd in _commands(_readme()):
        assert cmd.startswith(kinds), cmd


def _compare_lines(multirun: bool) -> list[list[str]]:
    import shlex

    out = []
    for cmd in _commands(_readme()):
        if cmd.startswith(".venv/bin/python experiments/compare.py"):
            args = shlex.split(cmd)[2:]
            if ("-m" in args) == multirun:
                out.append([a for a in args if a != "-m"])
    assert out
    return out


def test_readme_single_runs_compose_and_run_small(compose_cfg, tmp_path):
    """Every single-run command line composes to a valid run (the config checks of a real start); those without
    an experiment of their own run end to end with ``experiment=tiny tracking=off``."""
    from workbench.app.config import to_run_spec
    from workbench.app.main import run
    from workbench.app.overrides import quote_channel_expressions

    ran = 0
    for i, args in enumerate(_compare_lines(multirun=False)):
        args = quote_channel_expressions(args)
        spec = to_run_spec(compose_cfg(args))
        assert spec.error is None, (args, spec.error)
        if not any(a.startswith("experiment=") for a in args) or args == ["experiment=tiny"]:
            extra = [] if "experiment=tiny" in args else ["experiment=tiny"]
            cfg = compose_cfg([*args, *extra, "tracking=off", "run_index=off", "catalog.rbf.one_step.epochs=4"])
            report = run(cfg, output_dir=tmp_path / str(i))
            assert not report.failed and report.summary["status"] == "ok", (args, report.summary.get("error"))
            ran += 1
    assert ran >= 4


def test_readme_sweeps_expand_to_valid_jobs(compose_cfg):
    """Every sweep line: its swept values expand to jobs, and each job composes to a valid run (the launcher
    named is one the test extra installs)."""
    import itertools

    from hydra.core.override_parser.overrides_parser import OverridesParser

    from workbench.app.config import to_run_spec

    parser = OverridesParser.create()
    for args in _compare_lines(multirun=True):
        plain, sweeps = [], []
        for o in parser.parse_overrides(args):
            text = o.input_line
            if o.key_or_group == "hydra/launcher":
                __import__(f"hydra_plugins.hydra_{o.value()}_launcher")  # installed
                continue
            if o.is_sweep_override():
                sweeps.append([f"{o.key_or_group}={v}" for v in o.sweep_string_iterator()])
            else:
                plain.append(text)
        jobs = [plain + list(c) for c in itertools.product(*sweeps)] if sweeps else [plain]
        assert len(jobs) == (1 if not sweeps else len(list(itertools.product(*sweeps))))
        for job in jobs:
            spec = to_run_spec(compose_cfg(job))
            assert spec.error is None, (job, spec.error)


def test_readme_bounding_structure_line_runs_small(tmp_path):
    from hydra import compose, initialize_config_dir

    from workbench.app.reproduction import run, to_reproduction_spec
    from workbench.app.schema import register

    (line,) = [c for c in _commands(_readme()) if "experiments/bounding_structure.py" in c]
    args = line.split()[2:]
    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        to_reproduction_spec(compose("bounding_structure", overrides=args))
        small = ["n_random_models=4", "data.n_samples=1500", "data.n_identification=500", "tracking=off"]
        summary = run(compose("bounding_structure", overrides=[*args, *small]), output_dir=tmp_path)
    assert (tmp_path / "bounding_structure.md").is_file() and summary["output_dir"] == str(tmp_path)


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """Two tiny runs in a fresh run index (the README's refs stand for them), with their recordings."""
    from hydra import compose, initialize_config_dir

    from workbench.app.main import run
    from workbench.app.schema import register

    root = tmp_path_factory.mktemp("readme")
    index = root / "runs.sqlite"
    register()
    reports = []
    for seed in (0, 1):
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            cfg = compose(
                "compare",
                overrides=["experiment=tiny", "pipelines=[arx,cluster]", f"seed={seed}", f"run_index={index}"],
            )
        reports.append(run(cfg, output_dir=root / f"run{seed}"))
    return root, index, reports


def _substituted(cmd: str, subs: dict[str, str]) -> list[str]:
    import shlex

    for k, v in subs.items():
        cmd = cmd.replace(k, v)
    return shlex.split(cmd)[2:]


def test_readme_runs_figures_and_recording_lines_run(two_runs, monkeypatch, capsys):
    from workbench.app.figures import main as figures_main
    from workbench.app.runs import main as runs_main

    root, index, (a, b) = two_runs
    pytest.importorskip("matplotlib")
    monkeypatch.setenv("WORKBENCH_RUN_INDEX", str(index))
    monkeypatch.chdir(root)
    refs = {}
    for r in (a, b):
        runs_main(["--index", str(index), "show", str(r.output_dir)])
        out = capsys.readouterr().out
        refs[r.output_dir] = re.search(r"^# Run ([0-9a-f]{10})$", out, flags=re.M).group(1)
    subs = {REF1: refs[a.output_dir], REF2: refs[b.output_dir], RUN_DIR: str(a.output_dir)}
    lines = _commands(_readme())
    done = 0
    for cmd in lines:
        if cmd.startswith(".venv/bin/python experiments/runs.py"):
            assert runs_main(_substituted(cmd, subs)) == 0, cmd
            done += 1
        elif cmd.startswith(".venv/bin/python experiments/figures.py"):
            assert figures_main(_substituted(cmd, subs)) == 0, cmd
            assert list((a.output_dir / "figures").glob("*.pdf"))
            done += 1
        elif cmd.startswith(".venv/bin/rerun") and RUN_DIR in cmd:
            (path,) = _substituted(".venv/bin/python " + cmd, subs)  # the viewer's argument: the run's file
            assert Path(path).is_file() and Path(path).name == "recording.rrd"
            done += 1
    assert (root / "compare.rrd").is_file()  # runs.py compare --recording compare.rrd
    assert done == sum(
        c.startswith((".venv/bin/python experiments/runs.py", ".venv/bin/python experiments/figures.py"))
        or (c.startswith(".venv/bin/rerun") and RUN_DIR in c)
        for c in lines
    )


@pytest.mark.slow
def test_readme_sweep_line_runs_small_and_aggregates(tmp_path):
    """The README's first sweep with each swept key cut to two values and tiny sizes (its launcher as written):
    the sweep directory gets its tables and ``sweep.rrd`` (the rerun line's file), and aggregate.py re-aggregates it."""
    import os
    import subprocess
    import sys

    from hydra.core.override_parser.overrides_parser import OverridesParser

    from workbench.app.main import aggregate_main

    args = _compare_lines(multirun=True)[0]
    small = []
    for o in OverridesParser.create().parse_overrides(args):
        if o.is_sweep_override():
            small.append(f"{o.key_or_group}={','.join(list(o.sweep_string_iterator())[:2])}")
        else:
            small.append(o.input_line)
    sweep = tmp_path / "multirun" / "DATE" / "TIME"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RERUN_ANALYTICS": "0"}
    r = subprocess.run(
        [sys.executable, "experiments/compare.py", "-m", *small, "experiment=tiny", "run_index=off",
         "pipelines=[arx,cluster]", f"hydra.sweep.dir={sweep}"],
        cwd=ROOT, capture_output=True, text=True, timeout=600, env=env,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    (line,) = [c for c in _commands(_readme()) if c.startswith(".venv/bin/rerun") and SWEEP_DIR in c]
    assert (tmp_path / line.split()[1].replace(SWEEP_DIR, "multirun/DATE/TIME")).is_file()
    (agg,) = [c for c in _commands(_readme()) if "experiments/aggregate.py" in c]
    assert aggregate_main([a.replace(SWEEP_DIR, str(sweep)) for a in agg.split()[2:]]) == 0
    assert (sweep / "sweep.csv").is_file() and (sweep / "sweep.md").is_file()
