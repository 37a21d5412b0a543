"""Make the viewer screenshots of the README (docs/img/*.png) with the real rerun viewer.

    apt-get install -y mesa-vulkan-drivers        # once: the headless viewer renders with lavapipe
    RERUN_ANALYTICS=0 PYTHONPATH=$PWD .venv/bin/python docs/img/make_screenshots.py /tmp/shots [IMAGE_DIR]

Shoots every tab of the default comparison (``experiments/compare.py`` defaults), of a two-job sweep in which
the noise-free classical model diverges (``-m data.output_noise=0,0.05 pipelines=[classical,cluster]``, and that
job's own recording) and of the oscillator experiment (``experiment=bouc_wen``), and the first tab of
``experiments/bounding_structure.py``: each recording is written again with the tab to show active
(``write_recording(..., active_tab=)``, ``write_sweep_recording(..., active_tab=)``; on the command line
``tracking.active_tab=<tab>``: a headless screenshot shows the active tab only) and only the subtrees that tab
shows, and piped into ``rerun --headless --screenshot-to`` (stdin: a file argument goes through the
viewer's catalog and is not shown in time). Screens are 1600×900 logical pixels, saved at that size.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
IMG = ROOT / "docs" / "img"
VIEWER = Path(sys.executable).with_name("rerun")
SIZE = (1600, 900)
#: what a tab shows, as the subtrees its recording logs: the headless viewer shoots a full recording (8 MB, ~60
#: small views of the validation tab) before it has drawn every view, so each shot logs only what its tab needs
SET_TAB = {"log_equilibria": False, "log_selection": False, "log_training": False}
LEAN = {"log_data": False, "log_loops": False, "log_equilibria": False, "log_selection": False, "log_training": False}
TAB_LOGS = {
    "bounding structures": {**LEAN, "log_loops": True, "log_equilibria": True},
    "model validation": LEAN,
    "selection & training": {**LEAN, "log_selection": True, "log_training": True},
    "summary & models": LEAN,
}
#: every tab of the default run: file name -> tab
RUN_TABS = {
    "run_random.png": "random",
    "run_refined.png": "sine_3hz",  # the cluster and oe models before refinement, dimmed
    "run.png": "sine_1hz",
    "run_loading_unloading.png": "loading_unloading",
    "run_bounding.png": "bounding structures",
    "run_validation.png": "model validation",
    "run_selection.png": "selection & training",
    "run_summary.png": "summary & models",
}
SWEEP = ["-m", "data.output_noise=0,0.05", "pipelines=[classical,cluster]"]
#: every tab of the oscillator run (experiment=bouc_wen): its sets, then the fixed tabs
OSC_TABS = {
    "bouc_wen_validation.png": "validation",
    "bouc_wen.png": "multisine_test",
    "bouc_wen_sweep.png": "sine_sweep",
    "bouc_wen_bounding.png": "bounding structures",
    "bouc_wen_model_validation.png": "model validation",
    "bouc_wen_selection.png": "selection & training",
    "bouc_wen_summary.png": "summary & models",
}


def screenshot(rrd: Path, png: Path, attempts: int = 3) -> None:
    """``_screenshot`` with retries: the headless viewer sometimes exits 102 when started right after another."""
    for k in range(attempts):
        try:
            return _screenshot(rrd, png, 19877 + k)
        except subprocess.CalledProcessError:
            if k == attempts - 1:
                raise
            time.sleep(3.0)


def _screenshot(rrd: Path, png: Path, port: int) -> None:
    env = {**os.environ, "RERUN_ANALYTICS": "0", "RUST_LOG": "error"}
    xdg = Path(env.get("XDG_RUNTIME_DIR") or (rrd.parent / "xdg"))
    xdg.mkdir(mode=0o700, exist_ok=True)
    env["XDG_RUNTIME_DIR"] = str(xdg)
    with open(rrd, "rb") as fh:
        subprocess.run(
            [
                str(VIEWER),
                "--bind",
                "127.0.0.1",
                "--port",
                str(port),
                "--headless",
                "--renderer",
                "vulkan",
                "--window-size",
                f"{SIZE[0]}x{SIZE[1]}",
                "--screenshot-to",
                str(png),
                "-",
            ],
            stdin=fh,
            env=env,
            check=True,
            timeout=180,
            capture_output=True,
        )
    try:  # the viewer writes at the display scale (2×): store the logical size (RGB: a palette merges the
        from PIL import Image  # pipeline colours)

        Image.open(png).convert("RGB").resize(SIZE, Image.LANCZOS).save(png, optimize=True)
    except ImportError:
        pass


def shoot_run(report, cfg, tabs, out: Path, img: Path) -> list[str]:
    """One screenshot per tab of a run: the recording written again with that tab active and only the subtrees
    it shows (:data:`TAB_LOGS`; a set's tab: its data, loops and series)."""
    import dataclasses

    from workbench.app.config import tracking_options
    from workbench.tracking import write_recording

    base = tracking_options(cfg)
    for png, tab in tabs.items():
        opts = dataclasses.replace(base, **TAB_LOGS.get(tab, SET_TAB))
        rrd = write_recording(report, out / f"{png}.rrd", opts, active_tab=tab)
        screenshot(rrd, img / png)
    return list(tabs)


def main(out: Path, img: Path = IMG) -> None:
    sys.path.insert(0, str(ROOT))
    from hydra import compose, initialize_config_dir

    from workbench.app.main import run
    from workbench.app.schema import register
    from workbench.experiment.sweep import collect
    from workbench.tracking import write_sweep_recording

    out.mkdir(parents=True, exist_ok=True)
    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("compare", overrides=["run_index=off"])
    report = run(cfg, output_dir=out / "run")
    shots = shoot_run(report, cfg, RUN_TABS, out, img)
    sweep = out / "sweep"
    subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "compare.py"), *SWEEP, f"hydra.sweep.dir={sweep}", "run_index=off"],
        check=True,
        cwd=ROOT,
        capture_output=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    diverged = next(
        r
        for r in sorted(sweep.iterdir())
        if r.is_dir()
        and (r / "recording.rrd").exists()
        and "data.output_noise=0\n" in (r / ".hydra" / "overrides.yaml").read_text()
    )
    screenshot(diverged / "recording.rrd", img / "run_diverged.png")  # noise-free: classical diverges
    shots.append("run_diverged.png")
    table = collect(sweep)
    sweep_tabs = {"sweep_metrics.png": 0, **{f"sweep_{s}.png": f"runs on {s}" for s in table.sets}}
    sweep_tabs["sweep_summary.png"] = "sweep summary"
    for png, tab in sweep_tabs.items():
        rrd = write_sweep_recording(table, out / f"{png}.rrd", active_tab=tab)
        screenshot(rrd, img / png)
    shots += list(sweep_tabs)
    paper = out / "bounding_structure"
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "experiments" / "bounding_structure.py"),
            f"output_dir={paper}",
            f"hydra.run.dir={paper}",
        ],
        check=True,
        cwd=ROOT,
        capture_output=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    screenshot(paper / "recording.rrd", img / "bounding_structure.png")  # its first tab: Example 3.1
    shots.append("bounding_structure.png")
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        osc_cfg = compose("compare", overrides=["experiment=bouc_wen", "run_index=off"])
    osc = run(osc_cfg, output_dir=out / "bouc_wen")
    shots += shoot_run(osc, osc_cfg, OSC_TABS, out, img)
    print("\n".join(str(img / p) for p in shots))


if __name__ == "__main__":
    main(
        Path(sys.argv[1] if len(sys.argv) > 1 else "/tmp/screenshots"), Path(sys.argv[2]) if len(sys.argv) > 2 else IMG
    )
