"""Make the viewer screenshots of the README (docs/img/*.png) with the real rerun viewer.

    apt-get install -y mesa-vulkan-drivers        # once: the headless viewer renders with lavapipe
    RERUN_ANALYTICS=0 PYTHONPATH=$PWD .venv/bin/python docs/img/make_screenshots.py /tmp/shots [IMAGE_DIR]

Runs the default comparison (``experiments/compare.py`` defaults), a two-job sweep in which the
noise-free classical model diverges (``-m data.output_noise=0,0.05 pipelines=[classical,cluster]``) and
``experiments/bounding_structure.py`` and the oscillator experiment (``experiment=bouc_wen``),
writes each recording again with the tab to show active (``write_recording(..., active_tab=)``,
``write_sweep_recording(..., active_tab=)``: a headless screenshot shows the active tab only), and
pipes each into ``rerun --headless --screenshot-to`` (stdin: a file argument goes through the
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
RUN_TABS = {
    "run.png": "sine_1hz",
    "run_refined.png": "sine_3hz",
    "run_summary.png": "summary & models",
    "run_selection.png": "selection & training",
}
SWEEP = ["-m", "data.output_noise=0,0.05", "pipelines=[classical,cluster]"]
SWEEP_TABS = {"sweep.png": "runs on sine_1hz", "sweep_metrics.png": 0}
OSC_TABS = {"bouc_wen.png": "multisine_test", "bouc_wen_sweep.png": "sine_sweep"}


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


def main(out: Path, img: Path = IMG) -> None:
    sys.path.insert(0, str(ROOT))
    from hydra import compose, initialize_config_dir

    from workbench.app.config import tracking_options
    from workbench.app.main import run
    from workbench.app.schema import register
    from workbench.experiment.sweep import collect
    from workbench.tracking import TrackingOptions, write_recording, write_sweep_recording

    out.mkdir(parents=True, exist_ok=True)
    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("compare", overrides=[])
    report = run(cfg, output_dir=out / "run")
    for png, tab in RUN_TABS.items():
        rrd = write_recording(report, out / f"{png}.rrd", tracking_options(cfg), active_tab=tab)
        screenshot(rrd, img / png)
    # the model-validation tab holds ~60 small 2-D views: the headless viewer shoots the full 8 MB recording
    # before it has drawn them all, so this one recording leaves out the subtrees that tab does not show
    lean = TrackingOptions(
        log_data=False, log_loops=False, log_equilibria=False, log_selection=False, log_training=False
    )
    rrd = write_recording(report, out / "run_validation.png.rrd", lean, active_tab="model validation")
    screenshot(rrd, img / "run_validation.png")
    sweep = out / "sweep"
    subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "compare.py"), *SWEEP, f"hydra.sweep.dir={sweep}"],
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
    table = collect(sweep)
    for png, tab in SWEEP_TABS.items():
        rrd = write_sweep_recording(table, out / f"{png}.rrd", active_tab=tab)
        screenshot(rrd, img / png)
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
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        osc_cfg = compose("compare", overrides=["experiment=bouc_wen"])
    osc = run(osc_cfg, output_dir=out / "bouc_wen")
    for png, tab in OSC_TABS.items():
        rrd = write_recording(osc, out / f"{png}.rrd", tracking_options(osc_cfg), active_tab=tab)
        screenshot(rrd, img / png)
    shots = [*RUN_TABS, "run_validation.png", "run_diverged.png", *SWEEP_TABS, "bounding_structure.png", *OSC_TABS]
    print("\n".join(str(img / p) for p in shots))


if __name__ == "__main__":
    main(
        Path(sys.argv[1] if len(sys.argv) > 1 else "/tmp/screenshots"), Path(sys.argv[2]) if len(sys.argv) > 2 else IMG
    )
