import os
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONF = ROOT / "conf"

os.environ.setdefault("RERUN_ANALYTICS", "0")
# the runs the tests make are recorded in a run index of the test session, never in the checkout's outputs/
os.environ.setdefault(
    "WORKBENCH_RUN_INDEX", str(Path(tempfile.mkdtemp(prefix="workbench-test-index-")) / "runs.sqlite")
)


@pytest.fixture(scope="session")
def compose_cfg():
    """compose(overrides) -> the composed conf/compare.yaml (structured schemas registered)."""
    from hydra import compose, initialize_config_dir

    from workbench.app.schema import register

    register()

    def _compose(overrides=()):
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            return compose("compare", overrides=list(overrides))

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
