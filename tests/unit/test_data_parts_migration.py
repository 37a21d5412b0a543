"""A run recorded before the data sources had parts (flat ``data.transient``, ``data.time_column``, …) is
rebuilt as it was: ``workbench.app.config.recorded_data_config`` moves its keys into their parts."""

from __future__ import annotations

from workbench.app.config import data_builder, recorded_data_config
from workbench.data.damper import MOVED_KEYS


def test_an_old_flat_damper_config_rebuilds_the_same_data(compose_cfg):
    from workbench.app.config import plain

    new = plain(compose_cfg(["data.n_samples=900", "data.n_identification=500"]))
    old = {**new, "data": {k: v for k, v in new["data"].items() if k not in ("simulation", "sets")}}
    for key, path in MOVED_KEYS.items():  # the layout of a run recorded before the parts
        part, field = path.split(".")
        old["data"][key] = new["data"][part][field]
    got = recorded_data_config(old)["data"]
    assert {k: got[k] for k in ("simulation", "sets")} == {k: {**new["data"][k]} for k in ("simulation", "sets")}
    a, b = data_builder(recorded_data_config(old)).build(2), data_builder(new).build(2)
    assert a.fingerprint == b.fingerprint
    assert recorded_data_config(new) == new  # a current config passes unchanged
