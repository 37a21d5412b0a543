"""A cache of simulated data bundles keyed by the hash of their recipe (docs/design.md, "Data cache").

A sweep over pipeline settings builds the same data in every job; a builder that declares itself
``cacheable`` (a deterministic simulation of its constructor parameters and the seed, e.g.
:class:`~workbench.data.oscillator.BoucWenData`) is simulated once per recipe. The recipe — the
builder's class, its parameters, the seed and :data:`CACHE_VERSION` — is hashed (sha256) into the file
name ``<key>.npz`` (:func:`~workbench.data.bundle.save_bundle`), with a ``<key>.json`` record beside it:
the recipe, the sha256 of the archive's bytes and the bundle's fingerprint. A cached bundle is used only
when all three check out (the recipe equals the one asked for, the bytes hash to the recorded sha256,
the arrays to the recorded fingerprint); anything else — a missing or unreadable record, a truncated
or edited archive, another recipe under the key — is logged as a warning and the data regenerated and
stored again. Writes are atomic (a temporary file renamed over the target), so parallel sweep jobs
never read a half-written archive.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any

from workbench.core.files import read_input_bytes
from workbench.core.io import atomic_write, read_json
from workbench.data.bundle import MAX_BUNDLE_BYTES, DataBundle, bundle_bytes, load_bundle

log = logging.getLogger("workbench.data")

#: bump when a simulator's numbers change for the same recipe (invalidates every cached bundle)
CACHE_VERSION = 1


def recipe(builder: Any, seed: int) -> dict[str, Any]:
    """What a cached bundle is the result of: the builder's class and parameters, the seed, the cache version."""
    cls = type(builder)
    return {
        "builder": f"{cls.__module__}.{cls.__qualname__}",
        "params": builder.get_params(),
        "seed": int(seed),
        "version": CACHE_VERSION,
    }


def recipe_key(rec: dict[str, Any]) -> str:
    """sha256 (hex) of the canonical JSON of a recipe."""
    return hashlib.sha256(json.dumps(rec, sort_keys=True, default=str).encode("utf-8")).hexdigest()


def is_cacheable(builder: Any) -> bool:
    """True for a builder that declares ``cacheable = True`` and has ``get_params`` (its recipe)."""
    return bool(getattr(builder, "cacheable", False)) and callable(getattr(builder, "get_params", None))


def _verified(path: Path, record_path: Path, rec: dict[str, Any]) -> tuple[DataBundle | None, str]:
    """The cached bundle if every check passes, else (None, why not)."""
    if not path.exists() and not record_path.exists():
        return None, ""
    try:
        record = read_json(record_path)  # a FIFO or a link to /dev/zero: refused, not read
        data = read_input_bytes(path, MAX_BUNDLE_BYTES, "cached data bundle")
    except (OSError, ValueError) as exc:
        return None, f"unreadable ({type(exc).__name__}: {exc})"
    if not isinstance(record, dict) or record.get("recipe") != json.loads(json.dumps(rec, default=str)):
        return None, "its record is for another recipe"
    if hashlib.sha256(data).hexdigest() != record.get("sha256"):
        return None, "the archive's sha256 does not match its record (truncated or modified)"
    try:
        bundle = load_bundle(path, data)
    except ValueError as exc:
        return None, f"the archive does not load ({exc})"
    if bundle.fingerprint != record.get("fingerprint"):
        return None, "the bundle's fingerprint does not match its record"
    return bundle, ""


def cached_build(builder: Any, seed: int, cache_dir: str | os.PathLike[str]) -> tuple[DataBundle, str]:
    """``builder.build(seed)`` through the cache in ``cache_dir``: (bundle, "hit" | "stored" | "regenerated").

    A builder that is not ``cacheable`` is built directly ("uncached").
    """
    if not is_cacheable(builder):
        return builder.build(seed), "uncached"
    rec = recipe(builder, seed)
    key = recipe_key(rec)
    root = Path(cache_dir)
    path, record_path = root / f"{key}.npz", root / f"{key}.json"
    bundle, why = _verified(path, record_path, rec)
    if bundle is not None:
        log.info("data: cached bundle %s (recipe and sha256 verified)", path)
        return bundle, "hit"
    if why:
        log.warning("data: cached bundle %s is not usable: %s; regenerating", path, why)
    bundle = builder.build(seed)
    _store(bundle, rec, path, record_path)
    return bundle, "regenerated" if why else "stored"


def _store(bundle: DataBundle, rec: dict[str, Any], path: Path, record_path: Path) -> None:
    """Write the archive, then its record (a reader checks the record's sha256 against the archive)."""
    try:
        data = bundle_bytes(bundle)
        atomic_write(path, data)  # a link, a FIFO or a directory in its place: refused (UnsafePathError)
        record = {"recipe": rec, "sha256": hashlib.sha256(data).hexdigest(), "fingerprint": bundle.fingerprint}
        atomic_write(record_path, json.dumps(record, indent=1, default=str))
    except (OSError, ValueError) as exc:  # a read-only or full disk, a link: the run goes on without the cache
        log.warning("data: could not store the bundle in the cache %s (%s)", path.parent, exc)
