"""``DataBundle`` (identification + validation sets + scaling + fingerprint), the builders' shared
split/scale steps, and ``save_bundle``/``load_bundle`` (npz + JSON header, no pickle)."""

from __future__ import annotations

import hashlib
import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.files import read_input_bytes
from workbench.core.io import atomic_write, json_safe, unique_keys
from workbench.data.scaling import Scaling


def _hash_array(h: hashlib._Hash, key: str, a: np.ndarray) -> None:
    h.update(key.encode("utf-8") + b"\0")
    h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())


def fingerprint(datasets: Sequence[Dataset], scaling: Scaling) -> str:
    """sha256 (hex) of every dataset's name, channel names and float64 little-endian
    arrays (t, inputs in order, output, aux in order) and of the scaling."""
    h = hashlib.sha256()
    for ds in datasets:
        h.update(b"dataset\0" + ds.name.encode("utf-8") + b"\0")
        _hash_array(h, "t", ds.t)
        for k, v in ds.inputs.items():
            _hash_array(h, "in:" + k, v)
        _hash_array(h, "out:" + ds.output_name, ds.output)
        for k, v in ds.aux.items():
            _hash_array(h, "aux:" + k, v)
    h.update(json.dumps(scaling.to_dict(), sort_keys=True).encode("utf-8"))
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class DataBundle:
    """Identification set, ordered validation sets, the scaling and a fingerprint.

    ``fingerprint`` is computed from the arrays when empty; a given one that does not
    match the arrays raises ``ValueError`` (e.g. a corrupted file). Two bundles are
    equal when their fingerprints are (same arrays, names and scaling).

    The system's declarations for the hysteresis analysis (docs/design.md, "Contracts"):
    ``loops`` the (x, y) channel-name pairs whose loops are analysed (the damper:
    ``(("x", "F"), ("v", "F"))``; the Bouc–Wen oscillator: ``(("u", "y"), ("y", "z"))``),
    each name a channel (input, output or aux) of every set; ``multi_valued`` the
    multi-valued input φ of the bounding structure (the damper: ``"sign(v)"``), an input
    of every set, or None. They describe the data, not its arrays: not in the fingerprint.
    """

    identification: Dataset
    validation: Mapping[str, Dataset]
    scaling: Scaling
    fingerprint: str = ""
    metadata: Mapping[str, Any] = field(default_factory=dict)
    loops: tuple[tuple[str, str], ...] = ()
    multi_valued: str | None = None

    def __post_init__(self) -> None:
        val = dict(self.validation)
        for k, ds in val.items():
            if not isinstance(ds, Dataset):
                raise ValueError(f"validation set {k!r} is not a Dataset")
        object.__setattr__(self, "validation", MappingProxyType(val))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))
        object.__setattr__(self, "loops", check_loops(self.loops, [self.identification, *val.values()]))
        object.__setattr__(
            self, "multi_valued", check_multi_valued(self.multi_valued, [self.identification, *val.values()])
        )
        fp = fingerprint([self.identification, *val.values()], self.scaling)
        if self.fingerprint and self.fingerprint != fp:
            raise ValueError(f"fingerprint mismatch: given {self.fingerprint}, arrays give {fp}")
        object.__setattr__(self, "fingerprint", fp)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, DataBundle) and other.fingerprint == self.fingerprint

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickled as its constructor's arguments (the read-only mappings as dicts): unpickling checks the
        arrays against the fingerprint again (a bundle sent to a worker process arrives verified)."""
        return (
            DataBundle,
            (
                self.identification,
                dict(self.validation),
                self.scaling,
                self.fingerprint,
                dict(self.metadata),
                self.loops,
                self.multi_valued,
            ),
        )

    def __hash__(self) -> int:
        return hash(self.fingerprint)

    @property
    def datasets(self) -> dict[str, Dataset]:
        """``{"identification": ..., **validation}`` in order."""
        return {"identification": self.identification, **self.validation}

    def unscaled(self, name: str) -> Dataset:
        """One set (``"identification"`` or a validation name) back in physical units."""
        sets = self.datasets
        if name not in sets:
            raise ValueError(f"no dataset {name!r}; available: {list(sets)}")
        ds = sets[name]
        return self.scaling.invert(ds) if ds.metadata.get("scaled", False) else ds

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the bundle as ``.npz`` + JSON at ``path`` (``load_bundle`` reads it back with its fingerprint checked)."""
        return save_bundle(self, path)


def check_loops(loops: Any, datasets: Sequence[Dataset]) -> tuple[tuple[str, str], ...]:
    """``loops`` as a tuple of (x, y) name pairs, each name a channel of every dataset; else ValueError."""
    if isinstance(loops, str) or not isinstance(loops, Sequence):
        raise ValueError(f"loops must be a list of [x, y] channel-name pairs, got {loops!r}")
    out = []
    for pair in loops:
        if isinstance(pair, str) or not isinstance(pair, Sequence) or len(pair) != 2:
            raise ValueError(f"loops: each entry must be an [x, y] pair of channel names, got {pair!r}")
        x, y = (str(c) for c in pair)
        if x == y:
            raise ValueError(f"loops: pair {[x, y]} names one channel twice")
        for ds in datasets:
            missing = [c for c in (x, y) if c not in ds.channels]
            if missing:
                raise ValueError(
                    f"loops: channel(s) {missing} of pair {[x, y]} not in dataset {ds.name!r}; "
                    f"channels: {list(ds.channels)}"
                )
        out.append((x, y))
    if len(set(out)) != len(out):
        raise ValueError(f"loops: repeated pairs in {[list(p) for p in out]}")
    return tuple(out)


def check_multi_valued(name: Any, datasets: Sequence[Dataset]) -> str | None:
    """``name`` if it is an input of every dataset taking only the values -1, 0 and +1 (φ of the paper's
    bounding structure, one branch per sign; or None); else ValueError naming the channel. A continuous
    channel declared multi-valued would give a bounding structure with no meaning."""
    if name is None:
        return None
    name = str(name)
    for ds in datasets:
        if name not in ds.inputs:
            raise ValueError(
                f"multi_valued: {name!r} is not an input of dataset {ds.name!r}; inputs: {list(ds.input_names)}"
            )
        values = np.asarray(ds.inputs[name], dtype=float)
        other = values[~np.isin(values, (-1.0, 0.0, 1.0))]
        if other.size:
            raise ValueError(
                f"multi_valued: {name!r} must take only the values -1, 0 and +1 (a sign channel such as "
                f"sign(v)); in dataset {ds.name!r} it takes {other.size} other value(s), e.g. {other[0]:.6g}"
            )
    return name


#: the most samples a simulated data source may produce in one build (all records, transients included):
#: about 5 times the damper's full run; a record of 10^8 samples would hold GBs and simulate for hours
MAX_SIMULATED_SAMPLES = 5_000_000


def check_total_samples(total: int, detail: str) -> None:
    """ValueError naming the settings (``detail``) when a build would simulate more than
    :data:`MAX_SIMULATED_SAMPLES` samples; checked before anything is simulated."""
    if total > MAX_SIMULATED_SAMPLES:
        raise ValueError(
            f"{detail} would simulate {total} samples, above the limit of {MAX_SIMULATED_SAMPLES} samples "
            f"(about {8 * total / 2**20:.0f} MB per channel); use fewer samples or a larger dt"
        )


def _split_point(n_total: int, n_identification: int, need_rest: bool, what: str) -> int:
    n_id = int(n_identification)
    if n_id < 1:
        raise ValueError(f"n_identification must be >= 1, got {n_identification!r}")
    if n_id > n_total or (need_rest and n_id >= n_total):
        raise ValueError(
            f"split longer than the record: n_identification={n_id} but {what} has {n_total} samples"
            + (" (the validation part would be empty)" if need_rest and n_id == n_total else "")
        )
    return n_id


def _finish(
    ident: Dataset,
    validation: dict[str, Dataset],
    scaling_kind: str,
    metadata: dict[str, Any],
    loops: Sequence[Sequence[str]] = (),
    multi_valued: str | None = None,
) -> DataBundle:
    """Scaling fitted on ``ident`` and applied to every set; the bundle with the system's declarations
    (``loops`` checked by :func:`check_loops`)."""
    scaling = Scaling.fit(ident, scaling_kind)
    ident_s = scaling.apply(ident)
    val_s = {k: scaling.apply(v) for k, v in validation.items()}
    return DataBundle(ident_s, val_s, scaling, metadata=metadata, loops=loops, multi_valued=multi_valued)


def check_parts(builder: Any, parts: Mapping[str, type]) -> None:
    """ValueError naming the attribute when one of a data builder's ``parts`` (``{attribute: part class}``) is not
    an instance of its class (a dict passed from Python instead of the part, say)."""
    for key, cls in parts.items():
        value = getattr(builder, key)
        if not isinstance(value, cls):
            raise ValueError(f"{key}: must be a {cls.__module__}.{cls.__name__}, got {value!r}")


def _plain(x: Any) -> Any:
    """JSON-friendly copy for metadata (see :func:`workbench.core.io.json_safe`, strict)."""
    return json_safe(x, strict=True)


def _str_list(value: Any, name: str) -> list[str]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ValueError(f"{name} must be a list of names, got {value!r}")
    return [str(v) for v in value]


def _seed_info(seed: Any) -> Any:
    return int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) else "generator"


# ----------------------------------------------------------------------------
# save / load
# ----------------------------------------------------------------------------

BUNDLE_KIND = "workbench.DataBundle"
BUNDLE_VERSION = 1
#: the largest data bundle read (bytes; a cache entry): far above the 10^7-sample records the workbench handles
MAX_BUNDLE_BYTES = 4 * 2**30


def save_bundle(bundle: DataBundle, path: str | os.PathLike[str]) -> Path:
    """Write ``bundle`` (:func:`bundle_bytes`) to ``path`` atomically, never through a link."""
    return atomic_write(path, bundle_bytes(bundle))


def bundle_bytes(bundle: DataBundle) -> bytes:
    """``bundle`` as the bytes of an ``.npz`` of float64 arrays plus a JSON header (no pickle)."""
    header: dict[str, Any] = {
        "kind": BUNDLE_KIND,
        "version": BUNDLE_VERSION,
        "fingerprint": bundle.fingerprint,
        "scaling": bundle.scaling.to_dict(),
        "metadata": _plain(bundle.metadata),
        "datasets": [],
        "loops": [list(p) for p in bundle.loops],
        "multi_valued": bundle.multi_valued,
    }
    arrays: dict[str, np.ndarray] = {}
    for i, ds in enumerate(bundle.datasets.values()):
        header["datasets"].append(
            {
                "name": ds.name,
                "output_name": ds.output_name,
                "inputs": list(ds.inputs),
                "aux": list(ds.aux),
                "units": dict(ds.units),
                "metadata": _plain(ds.metadata),
            }
        )
        arrays[f"d{i}_t"] = ds.t
        arrays[f"d{i}_out"] = ds.output
        for j, v in enumerate(ds.inputs.values()):
            arrays[f"d{i}_in{j}"] = v
        for j, v in enumerate(ds.aux.values()):
            arrays[f"d{i}_aux{j}"] = v
    arrays["header"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def load_bundle(path: str | os.PathLike[str], data: bytes | None = None) -> DataBundle:
    """Read a file written by ``save_bundle`` (``data``: its bytes, already read by the caller), through
    ``core.files.read_input_bytes`` (a FIFO, a device or a file above :data:`MAX_BUNDLE_BYTES` is refused);
    wrong kind/version or a fingerprint that does not match the arrays -> ``ValueError``."""
    p = os.fspath(path)
    try:
        raw = data if data is not None else read_input_bytes(p, MAX_BUNDLE_BYTES, "data bundle")
        npz = np.load(io.BytesIO(raw), allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{p}: not a data bundle file ({exc})") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise ValueError(f"{p}: not a data bundle file (expected an .npz archive)")
    with npz:
        if "header" not in npz.files:
            raise ValueError(f"{p}: not a data bundle file (no header)")
        try:
            header = json.loads(npz["header"].tobytes().decode("utf-8"), object_pairs_hook=unique_keys)
        except (UnicodeDecodeError, ValueError) as exc:
            raise ValueError(f"{p}: unreadable bundle header ({exc})") from None
        if not isinstance(header, dict) or header.get("kind") != BUNDLE_KIND:
            kind = header.get("kind") if isinstance(header, dict) else None
            raise ValueError(f"{p}: file kind {kind!r} is not {BUNDLE_KIND!r}")
        if header.get("version") != BUNDLE_VERSION:
            raise ValueError(
                f"{p}: bundle version {header.get('version')!r} is not supported (expected {BUNDLE_VERSION})"
            )
        sets = []
        try:  # a truncated or hand-edited archive: missing arrays/keys, wrong types
            for i, d in enumerate(header["datasets"]):
                sets.append(
                    Dataset(
                        name=d["name"],
                        t=npz[f"d{i}_t"],
                        inputs={k: npz[f"d{i}_in{j}"] for j, k in enumerate(d["inputs"])},
                        output=npz[f"d{i}_out"],
                        output_name=d["output_name"],
                        aux={k: npz[f"d{i}_aux{j}"] for j, k in enumerate(d["aux"])},
                        units=d["units"],
                        metadata=d["metadata"],
                    )
                )
            if not sets:
                raise ValueError(f"{p}: bundle has no datasets")
            scaling = Scaling.from_dict(header["scaling"])
            fp = header["fingerprint"]
            loops = [tuple(p) for p in header.get("loops", [])]
            multi_valued = header.get("multi_valued")
        except (KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"{p}: corrupted data bundle ({type(exc).__name__}: {exc})") from None
    return DataBundle(
        identification=sets[0],
        validation={ds.name: ds for ds in sets[1:]},
        scaling=scaling,
        fingerprint=fp,
        metadata=header.get("metadata", {}),
        loops=tuple(loops),
        multi_valued=multi_valued,
    )
