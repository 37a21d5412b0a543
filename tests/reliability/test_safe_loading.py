"""Safe loading: JSON/npz/state dicts only (no pickle); wrong kind, version or a corrupted
document gives a clear ValueError."""
from __future__ import annotations

import ast
import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from workbench.data import MRDamperData, load_bundle, save_bundle
from workbench.app.main import run
from workbench.narx import PolynomialNARX
from workbench.pipelines.polynomial import PolynomialFitted
from workbench.pipelines.rbf import RBFFitted

from ..conftest import ROOT

SOURCES = sorted((ROOT / "workbench").rglob("*.py"))


def _calls(tree, owner_names, attr):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == attr \
                and isinstance(node.func.value, ast.Name) and node.func.value.id in owner_names:
            yield node


def _kw(call, name):
    return next((k.value for k in call.keywords if k.arg == name), None)


def test_no_pickle_anywhere_in_the_library():
    for path in SOURCES:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = [a.name for a in node.names] + ([node.module] if isinstance(node, ast.ImportFrom) else [])
                assert not any(m and m.split(".")[0] in ("pickle", "cPickle", "dill", "joblib", "cloudpickle")
                               for m in mods), f"{path}: imports a pickle module"
        for call in _calls(tree, {"np", "numpy"}, "load"):
            v = _kw(call, "allow_pickle")
            assert isinstance(v, ast.Constant) and v.value is False, f"{path}:{call.lineno}: np.load without allow_pickle=False"
        for call in _calls(tree, {"torch"}, "load"):
            v = _kw(call, "weights_only")
            assert isinstance(v, ast.Constant) and v.value is True, f"{path}:{call.lineno}: torch.load without weights_only=True"
        assert "allow_pickle=True" not in path.read_text(), path


@pytest.fixture(scope="module")
def outputs(compose_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("models")
    run(compose_cfg(["experiment=tiny", "tracking=off", "pipelines=[cluster,rbf]"]), output_dir=out)
    return out / "models"


# -- polynomial models ---------------------------------------------------------------------

def test_polynomial_model_round_trips_and_refuses_other_kinds(outputs):
    doc = json.loads((outputs / "cluster.json").read_text())
    fitted = PolynomialFitted.from_dict(doc)
    assert PolynomialNARX.from_dict(doc["model"]).to_dict() == doc["model"]
    rbf = json.loads((outputs / "rbf.json").read_text())
    for bad, cls, msg in [(rbf, PolynomialFitted, "not a PolynomialFitted document"),
                          (doc, PolynomialNARX, "not a PolynomialNARX document"),
                          ({**doc, "version": 99}, PolynomialFitted, "unsupported PolynomialFitted version 99"),
                          ({**doc["model"], "version": 2}, PolynomialNARX, "unsupported PolynomialNARX version 2"),
                          ([1, 2], PolynomialNARX, "kind='list'"), ("text", PolynomialFitted, "kind='str'")]:
        with pytest.raises(ValueError, match=msg):
            cls.from_dict(bad)
    assert fitted.model.n_parameters == len(doc["model"]["terms"])


@pytest.mark.parametrize("mutation", [
    {"inputs": 5}, {"terms": None}, {"theta": {"a": 1}}, {"theta": "abc"}, {"theta": [1.0]},
    {"terms": ["y(k-1)", "y(k-1)"]}, {"terms": ["y(k-1", "x1(k-1)"]}, {"noise_terms": 7},
    {"theta": [float("nan")] * 2}, {"output": "x1"}, {"terms": [1, 2]},
])
def test_corrupted_polynomial_model_document(mutation):
    doc = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [0.5, 0.1]).to_dict()
    with pytest.raises(ValueError):
        PolynomialNARX.from_dict({**doc, **mutation})


@pytest.mark.parametrize("key", ["output", "inputs", "terms", "theta"])
def test_polynomial_model_document_missing_a_key(key):
    doc = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [0.5, 0.1]).to_dict()
    doc.pop(key)
    with pytest.raises(ValueError, match=f"lacks key '{key}'"):
        PolynomialNARX.from_dict(doc)


@pytest.mark.parametrize("mutation", ["drop:pipeline", "drop:channels", "drop:output_name", "drop:model",
                                      "channels=5"])
def test_corrupted_fitted_polynomial_document(outputs, mutation):
    doc = json.loads((outputs / "cluster.json").read_text())
    if mutation.startswith("drop:"):
        doc.pop(mutation[5:])
    else:
        doc["channels"] = 5
    with pytest.raises(ValueError):
        PolynomialFitted.from_dict(doc)


# -- RBF -----------------------------------------------------------------------------------

def _copy_rbf(outputs, tmp_path):
    for ext in (".json", ".pt"):
        (tmp_path / f"m{ext}").write_bytes((outputs / f"rbf{ext}").read_bytes())
    return tmp_path / "m"


def test_rbf_round_trip_and_wrong_kind_or_version(outputs, tmp_path):
    prefix = _copy_rbf(outputs, tmp_path)
    m = RBFFitted.load(prefix)
    assert m.n_centers == json.loads((outputs / "rbf.json").read_text())["n_centers"]
    d = json.loads((outputs / "rbf.json").read_text())
    (tmp_path / "m.json").write_text(json.dumps({**d, "kind": "PolynomialNARX"}))
    with pytest.raises(ValueError, match="not a RBFNARX document"):
        RBFFitted.load(prefix)
    (tmp_path / "m.json").write_text(json.dumps({**d, "version": 9}))
    with pytest.raises(ValueError, match="unsupported RBFNARX version 9"):
        RBFFitted.load(prefix)
    (tmp_path / "m.json").write_text("{not json")
    with pytest.raises(ValueError):  # json.JSONDecodeError is a ValueError
        RBFFitted.load(prefix)
    (tmp_path / "m.json").write_text(json.dumps(d))
    torch.save({"foo": torch.zeros(2)}, tmp_path / "m.pt")
    with pytest.raises(ValueError, match="lacks key 'centers'"):
        RBFFitted.load(prefix)


class _Payload:
    """A pickle that would create a marker file if it were ever unpickled."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_malicious_state_file_is_never_executed(outputs, tmp_path):
    prefix = _copy_rbf(outputs, tmp_path)
    marker = tmp_path / "pwned"
    torch.save({"centers": _Payload(marker)}, tmp_path / "m.pt")
    with pytest.raises(Exception):
        RBFFitted.load(prefix)
    assert not marker.exists()


@pytest.mark.parametrize("content", ["garbage", "pickle"])
def test_wrong_state_file_gives_value_error(outputs, tmp_path, content):
    prefix = _copy_rbf(outputs, tmp_path)
    if content == "garbage":
        (tmp_path / "m.pt").write_text("this is not a torch file")
    else:
        torch.save({"centers": _Payload(tmp_path / "pwned")}, tmp_path / "m.pt")
    with pytest.raises(ValueError):
        RBFFitted.load(prefix)


# -- data bundles ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def bundle_file(tmp_path_factory):
    b = MRDamperData(n_samples=300, n_identification=200, validation=["random"]).build(0)
    return b, save_bundle(b, tmp_path_factory.mktemp("bundle") / "b.npz")


def _rewrite(src: Path, dst: Path, header=None, drop=None, extra=None) -> Path:
    with np.load(src, allow_pickle=False) as z:
        arrays = dict(z)
    h = json.loads(arrays["header"].tobytes())
    if header:
        header(h)
    arrays["header"] = np.frombuffer(json.dumps(h).encode(), dtype=np.uint8)
    if drop:
        arrays.pop(drop)
    arrays.update(extra or {})
    np.savez(dst, **arrays)
    return dst


def test_bundle_round_trip(bundle_file):
    b, path = bundle_file
    assert load_bundle(path) == b


@pytest.mark.parametrize("case, match", [
    ("kind", "file kind 'PolynomialNARX' is not"), ("version", "bundle version 2 is not supported"),
    ("fingerprint", "fingerprint mismatch"), ("no_array", "corrupted data bundle"),
    ("no_datasets", "corrupted data bundle"), ("scaling_type", "corrupted data bundle"),
    ("datasets_type", "corrupted data bundle"), ("no_header", "no header"),
    ("object_array", "allow_pickle=False"), ("short_array", "has 200 samples, time vector has 3"),
    ("text", "not a data bundle file"), ("pickle", "not a data bundle file"), ("npy", "expected an .npz archive"),
    ("missing", "not a data bundle file"),
])
def test_bad_bundle_files(bundle_file, tmp_path, case, match):
    _, src = bundle_file
    dst = tmp_path / "bad.npz"
    if case == "kind":
        _rewrite(src, dst, header=lambda h: h.__setitem__("kind", "PolynomialNARX"))
    elif case == "version":
        _rewrite(src, dst, header=lambda h: h.__setitem__("version", 2))
    elif case == "fingerprint":
        _rewrite(src, dst, header=lambda h: h.__setitem__("fingerprint", "0" * 64))
    elif case == "no_array":
        _rewrite(src, dst, drop="d0_t")
    elif case == "no_datasets":
        _rewrite(src, dst, header=lambda h: h.pop("datasets"))
    elif case == "scaling_type":
        _rewrite(src, dst, header=lambda h: h.__setitem__("scaling", "maxabs"))
    elif case == "datasets_type":
        _rewrite(src, dst, header=lambda h: h.__setitem__("datasets", 5))
    elif case == "no_header":
        _rewrite(src, dst, drop="header")
    elif case == "object_array":
        _rewrite(src, dst, extra={"d0_t": np.array([object()], dtype=object)})
    elif case == "short_array":
        _rewrite(src, dst, extra={"d0_t": np.zeros(3)})
    elif case == "text":
        dst.write_text("hello")
    elif case == "pickle":
        dst.write_bytes(pickle.dumps({"a": 1}))
    elif case == "npy":
        dst = tmp_path / "bad.npy"
        np.save(dst, np.zeros(3))
    else:
        dst = tmp_path / "absent.npz"
    with pytest.raises(ValueError, match=match):
        load_bundle(dst)
