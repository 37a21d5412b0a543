"""Make the viewer screenshots of the README (docs/img/*.png) with the real rerun viewer.

    apt-get install -y mesa-vulkan-drivers        # once: the headless viewer renders with lavapipe
    RERUN_ANALYTICS=0 PYTHONPATH=$PWD .venv/bin/python docs/img/make_screenshots.py /tmp/shots [IMAGE_DIR]

Shoots every tab of the default comparison (``experiments/compare.py`` defaults), of a two-job sweep in which
the noise-free classical model diverges (``-m data.output_noise=0,0.05 pipelines=[classical,cluster]``, and that
job's own recording) and of the oscillator experiment (``experiment=bouc_wen``), and the first tab of
``experiments/bounding_structure.py``: each recording is written again with the tab to show active
(``write_recording(..., active_tab=)``, ``write_sweep_recording(..., active_tab=)``; on the command line
``tracking.active_tab=<tab>``: a screenshot shows the active tab only), opened in a headless viewer of its own
(``rerun --headless``, driven through ``rerun.experimental.ViewerClient``) and shot once the viewer has had time
to draw every view (``--screenshot-to`` shoots the first painted frame, before a large recording has reached
every view). Screens are 1600×900 logical pixels, saved at that size.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
IMG = ROOT / "docs" / "img"
VIEWER = Path(sys.executable).with_name("rerun")
SIZE = (1600, 900)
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
#: noise-free, the classical model sized by AIC alone (its size before issue 31: ``choice=criterion``) diverges on
#: three of the four sets; chosen by held-out free-run error it stays bounded
SWEEP = [
    "-m",
    "data.output_noise=0,0.05",
    "pipelines=[classical,cluster]",
    "catalog.classical.selection.choice=criterion",
]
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
    """``_screenshot`` with retries: the headless viewer sometimes fails to start right after another."""
    for k in range(attempts):
        try:
            return _screenshot(rrd, png, 19877 + k)
        except Exception:
            if k == attempts - 1:
                raise
            time.sleep(3.0)


def _screenshot(rrd: Path, png: Path, port: int, settle_s: float = 4.0) -> None:
    """A headless viewer of its own (1600×900), the recording opened in it, the time cursor following the
    latest data (the end of every record), and the screenshot taken once the viewer has painted twice with
    ``settle_s`` between: ``--screenshot-to`` shoots the first painted frame, before a large recording has
    reached every view."""
    import tempfile

    from rerun.experimental import ViewerClient

    home = Path(tempfile.mkdtemp(prefix="viewer-"))  # a fresh viewer state: no blueprint kept from the last shot
    env = {**os.environ, "RERUN_ANALYTICS": "0", "RUST_LOG": "error"}
    for key in ("XDG_RUNTIME_DIR", "XDG_DATA_HOME", "XDG_CONFIG_HOME", "XDG_CACHE_HOME"):
        (home / key).mkdir(mode=0o700)
        env[key] = str(home / key)
    args = ["--bind", "127.0.0.1", "--port", str(port), "--headless", "--renderer", "vulkan"]
    args += ["--window-size", f"{SIZE[0]}x{SIZE[1]}"]
    viewer = subprocess.Popen(
        [str(VIEWER), *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    client = None
    try:
        for _ in range(120):
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                client.get_state()
                break
            except Exception:
                client = None
                time.sleep(0.5)
        if client is None:
            raise RuntimeError(f"the headless viewer on port {port} did not start")
        client.open(str(rrd.resolve()))
        with contextlib.suppress(ConnectionError):  # a recording without timelines (the paper's) has none to follow
            client.set_time(play_state="following")
        for _ in range(2):
            time.sleep(settle_s)
            client.save_screenshot(str(png.resolve()))
    finally:
        # the viewer's own process group: ``rerun`` is a wrapper that would leave its binary running
        with contextlib.suppress(ProcessLookupError):
            os.killpg(viewer.pid, signal.SIGTERM)
        try:
            viewer.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(viewer.pid, signal.SIGKILL)
        shutil.rmtree(home, ignore_errors=True)
    try:  # the viewer writes at the display scale: store the logical size (RGB: a palette merges the
        from PIL import Image  # pipeline colours)

        Image.open(png).convert("RGB").resize(SIZE, Image.LANCZOS).save(png, optimize=True)
    except ImportError:
        pass


def shoot_run(report, cfg, tabs, out: Path, img: Path) -> list[str]:
    """One screenshot per tab of a run: the whole recording written again with that tab active."""
    from workbench.app.config import tracking_options
    from workbench.tracking import write_recording

    opts = tracking_options(cfg)
    for png, tab in tabs.items():
        rrd = write_recording(report, out / f"{png}.rrd", opts, active_tab=tab)
        screenshot(rrd, img / png)
    return list(tabs)


def shoot_sweep(out: Path, img: Path) -> list[str]:
    """The sweep :data:`SWEEP`: its noise-free job's own recording on the tab of a set where the classical model
    diverged, and every tab of the sweep recording."""
    import json

    from workbench.runs.sweep import collect
    from workbench.tracking import write_sweep_recording

    sweep = out / "sweep"
    subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "compare.py"), *SWEEP, f"hydra.sweep.dir={sweep}", "run_index=off"],
        check=True,
        cwd=ROOT,
        capture_output=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    job = next(
        r
        for r in sorted(sweep.iterdir())
        if r.is_dir()
        and (r / "recording.rrd").exists()
        and "data.output_noise=0\n" in (r / ".hydra" / "overrides.yaml").read_text()
    )
    val = json.loads((job / "summary.json").read_text())["pipelines"]["classical"]["validation"]
    diverged = [s for s, v in val.items() if v.get("diverged")]
    if "sine_1hz" not in diverged:  # the job's recording opens on the loop set's tab, sine_1hz
        raise RuntimeError(f"the noise-free classical model of {job} diverged on {diverged}, not on sine_1hz")
    rrd = job / "recording.rrd"
    screenshot(rrd, img / "run_diverged.png")
    table = collect(sweep)
    tabs = {"sweep_metrics.png": 0, **{f"sweep_{s}.png": f"runs on {s}" for s in table.sets}}
    tabs["sweep_summary.png"] = "sweep summary"
    for png, tab in tabs.items():
        screenshot(write_sweep_recording(table, out / f"{png}.rrd", active_tab=tab), img / png)
    return ["run_diverged.png", *tabs]


def main(out: Path, img: Path = IMG) -> None:
    sys.path.insert(0, str(ROOT))
    from hydra import compose, initialize_config_dir

    from workbench.app.main import run
    from workbench.app.schema import register

    out.mkdir(parents=True, exist_ok=True)
    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("compare", overrides=["run_index=off"])
    report = run(cfg, output_dir=out / "run")
    shots = shoot_run(report, cfg, RUN_TABS, out, img)
    shots += shoot_sweep(out, img)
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
