"""The data cache: a cacheable builder simulates once per recipe; the cached bundle is used only when its
recipe, its bytes' sha256 and its fingerprint all check out, anything else is regenerated with a warning."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from workbench.data import BoucWenData, MRDamperData, Multisine, Sweep
from workbench.data.cache import cached_build, recipe, recipe_key

SMALL = dict(multisine=Multisine(samples_per_period=256, n_periods=2), sweep=Sweep(rate=150.0), upsample=4)


class Counting(BoucWenData):
    """BoucWenData counting its simulations."""

    builds = 0

    def build(self, seed=0):
        type(self).builds += 1
        return super().build(seed)


@pytest.fixture()
def builder():
    Counting.builds = 0
    return Counting(**SMALL)


def _paths(tmp_path, builder, seed):
    key = recipe_key(recipe(builder, seed))
    return tmp_path / f"{key}.npz", tmp_path / f"{key}.json"


def test_second_build_is_a_verified_hit_with_the_same_arrays(builder, tmp_path) -> None:
    first, how = cached_build(builder, 3, tmp_path)
    assert how == "stored" and Counting.builds == 1
    again, how = cached_build(Counting(**SMALL), 3, tmp_path)
    assert how == "hit" and Counting.builds == 1
    assert again.fingerprint == first.fingerprint
    np.testing.assert_array_equal(again.identification.output, first.identification.output)
    record = json.loads(_paths(tmp_path, builder, 3)[1].read_text())
    assert (
        record["recipe"]["params"]["multisine"]["samples_per_period"] == 256
        and record["fingerprint"] == first.fingerprint
    )


def test_other_settings_or_seed_are_other_recipes(builder, tmp_path) -> None:
    cached_build(builder, 3, tmp_path)
    assert cached_build(builder, 4, tmp_path)[1] == "stored"
    assert (
        cached_build(Counting(**{**SMALL, "multisine": SMALL["multisine"].replace(rms=40.0)}), 3, tmp_path)[1]
        == "stored"
    )
    assert Counting.builds == 3
    assert len(list(tmp_path.glob("*.npz"))) == 3


@pytest.mark.parametrize("damage", ["truncate", "flip", "record", "recipe", "missing_record"])
def test_a_damaged_entry_is_regenerated_and_said_so(builder, tmp_path, caplog, damage) -> None:
    first, _ = cached_build(builder, 3, tmp_path)
    npz, rec = _paths(tmp_path, builder, 3)
    if damage == "truncate":
        npz.write_bytes(npz.read_bytes()[:1000])
    elif damage == "flip":  # same length, one byte changed: only the sha256 can tell
        data = bytearray(npz.read_bytes())
        data[len(data) // 2] ^= 0xFF
        npz.write_bytes(bytes(data))
    elif damage == "record":
        rec.write_text("{not json")
    elif damage == "recipe":
        r = json.loads(rec.read_text())
        r["recipe"]["seed"] = 99
        rec.write_text(json.dumps(r))
    else:
        rec.unlink()
    with caplog.at_level(logging.WARNING, logger="workbench.data"):
        again, how = cached_build(builder, 3, tmp_path)
    assert how == "regenerated" and Counting.builds == 2
    assert "regenerating" in caplog.text
    assert again.fingerprint == first.fingerprint
    assert cached_build(builder, 3, tmp_path)[1] == "hit"  # stored again, intact


def test_builders_that_are_not_cacheable_are_built_directly(tmp_path) -> None:
    b = MRDamperData(n_samples=400, n_identification=200)
    bundle, how = cached_build(b, 0, tmp_path)
    assert how == "uncached" and not list(tmp_path.iterdir())
    assert bundle.fingerprint == b.build(0).fingerprint


def test_an_unwritable_cache_warns_and_still_returns_the_data(builder, tmp_path, caplog) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with caplog.at_level(logging.WARNING, logger="workbench.data"):
        bundle, how = cached_build(builder, 3, blocker / "cache")
    assert how == "stored" and bundle.fingerprint and "could not store" in caplog.text
