import atexit
import functools
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings as hypothesis_settings

ROOT = Path(__file__).resolve().parent.parent
CONF = ROOT / "conf"

os.environ.setdefault("RERUN_ANALYTICS", "0")
#: the test session's scratch root (its run index and data cache), removed when the process exits, a usage error
#: included (before, every session left both behind in the temporary directory: 677, 280 MB, on one machine)
SESSION_SCRATCH = Path(tempfile.mkdtemp(prefix="workbench-tests-"))
atexit.register(functools.partial(shutil.rmtree, SESSION_SCRATCH, ignore_errors=True))
# the runs the tests make are recorded in a run index of the test session, never in the checkout's outputs/
os.environ.setdefault("WORKBENCH_RUN_INDEX", str(SESSION_SCRATCH / "index" / "runs.sqlite"))
# The property tests draw the same examples on every run and machine (CI runs a fresh clone, with no example
# database), so an unchanged tree passes or fails alike everywhere; HYPOTHESIS_PROFILE=explore draws new examples
# (how y(k) = 5e-324's equilibrium was found, tests/reliability/test_properties.py).
hypothesis_settings.register_profile("deterministic", derandomize=True, database=None)
hypothesis_settings.register_profile("explore", derandomize=False)
hypothesis_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))
#: the simulated data the tests' runs cache (``data_cache``, default ``outputs/.cache/data`` of the working
#: directory): one cache for the session, outside the checkout
DATA_CACHE = SESSION_SCRATCH / "data-cache"
DATA_CACHE.mkdir()
#: where runs land by default in the checkout: a test leaves nothing there (its runs go to tmp_path, through
#: ``output_dir``, ``hydra.run.dir`` or ``hydra.sweep.dir``)
RUN_ROOTS = (ROOT / "outputs", ROOT / "multirun")


def run_root_entries() -> set[str]:
    """The entries of the checkout's run roots, two levels deep (``outputs/DATE/TIME-x``, ``outputs/.cache``)."""
    out = set()
    for root in RUN_ROOTS:
        if root.is_dir():
            for p in root.iterdir():
                out.add(str(p.relative_to(ROOT)))
                if p.is_dir():
                    out.update(str(q.relative_to(ROOT)) for q in p.iterdir())
    return out


@pytest.fixture(autouse=True)
def _no_run_left_in_the_checkout():
    """Fail a test that leaves a run directory (or the data cache) in the checkout's ``outputs/`` or
    ``multirun/`` (issue 34: one test run left six)."""
    before = run_root_entries()
    yield
    new = sorted(run_root_entries() - before)
    if new:
        pytest.fail(f"the test left {new} in the checkout: give its runs tmp_path (output_dir, hydra.run.dir)")


@pytest.fixture(scope="session")
def compose_cfg():
    """compose(overrides) -> the composed conf/compare.yaml (structured schemas registered)."""
    from hydra import compose, initialize_config_dir

    from workbench.app.schema import register

    register()

    def _compose(overrides=()):
        overrides = list(overrides)
        if not any(o.startswith("data_cache=") for o in overrides):
            overrides.insert(0, f"data_cache={DATA_CACHE}")
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            return compose("compare", overrides=overrides)

    return _compose


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The default run (no ``-m``) leaves out the tests marked ``slow`` (docs/usage.md says which); ``-m slow``
    runs them, ``-m "slow or not slow"`` everything (the benchmarks' own conftest keeps them out of a run that
    does not name ``tests/benchmarks`` or ``-m bench``)."""
    if config.option.markexpr:
        return
    slow = [it for it in items if it.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [it for it in items if it.get_closest_marker("slow") is None]
