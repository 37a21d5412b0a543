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
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from workbench.app.main import run
from workbench.core.io import with_checksum
from workbench.data import MRDamperData, load_bundle, save_bundle
from workbench.narx import PolynomialNARX
from workbench.pipelines.polynomial import PolynomialFitted
from workbench.pipelines.rbf import RBFFitted

from ..conftest import ROOT

SOURCES = sorted((ROOT / "workbench").rglob("*.py"))
#: the one module allowed to import pickle: it hands pipelines, data and results between this process and
#: its own worker processes (in memory, as multiprocessing itself does); it never reads a file
IPC_MODULE = ROOT / "workbench" / "runs" / "workers.py"


def _calls(tree, owner_names, attr):
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == attr
            and isinstance(node.func.value, ast.Name)
            and node.func.value.id in owner_names
        ):
            yield node


def _kw(call, name):
    return next((k.value for k in call.keywords if k.arg == name), None)


def test_no_pickle_anywhere_in_the_library():
    for path in SOURCES:
        tree = ast.parse(path.read_text())
        if path == IPC_MODULE:  # only bytes received from this process are unpickled there: no file, no load()
            assert not list(_calls(tree, {"pickle"}, "load")) and "open(" not in path.read_text(), path
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = [a.name for a in node.names] + ([node.module] if isinstance(node, ast.ImportFrom) else [])
                assert not any(
                    m and m.split(".")[0] in ("pickle", "cPickle", "dill", "joblib", "cloudpickle") for m in mods
                ), f"{path}: imports a pickle module"
        for call in _calls(tree, {"np", "numpy"}, "load"):
            v = _kw(call, "allow_pickle")
            assert isinstance(v, ast.Constant) and v.value is False, (
                f"{path}:{call.lineno}: np.load without allow_pickle=False"
            )
        for call in _calls(tree, {"torch"}, "load"):
            v = _kw(call, "weights_only")
            assert isinstance(v, ast.Constant) and v.value is True, (
                f"{path}:{call.lineno}: torch.load without weights_only=True"
            )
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
    for bad, cls, msg in [
        (rbf, PolynomialFitted, "not a PolynomialFitted document"),
        (doc, PolynomialNARX, "not a PolynomialNARX document"),
        ({**doc, "version": 99}, PolynomialFitted, "unsupported PolynomialFitted version 99"),
        ({**doc["model"], "version": 2}, PolynomialNARX, "unsupported PolynomialNARX version 2"),
        ([1, 2], PolynomialNARX, "kind='list'"),
        ("text", PolynomialFitted, "kind='str'"),
    ]:
        with pytest.raises(ValueError, match=msg):
            cls.from_dict(bad)
    assert fitted.model.n_parameters == len(doc["model"]["terms"])


@pytest.mark.parametrize(
    "mutation",
    [
        {"inputs": 5},
        {"terms": None},
        {"theta": {"a": 1}},
        {"theta": "abc"},
        {"theta": [1.0]},
        {"terms": ["y(k-1)", "y(k-1)"]},
        {"terms": ["y(k-1", "x1(k-1)"]},
        {"noise_terms": 7},
        {"theta": [float("nan")] * 2},
        {"output": "x1"},
        {"terms": [1, 2]},
    ],
)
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


FITTED_MUTATIONS = {
    "drop:pipeline": (lambda d: d.pop("pipeline"), "lacks key 'pipeline'"),
    "drop:channels": (lambda d: d.pop("channels"), "lacks key 'channels'"),
    "drop:output_name": (lambda d: d.pop("output_name"), "lacks key 'output_name'"),
    "drop:model": (lambda d: d.pop("model"), "lacks key 'model'"),
    "channels=5": (lambda d: d.__setitem__("channels", 5), "malformed"),
    "duplicate channel [E,E,v]": (lambda d: d["channels"].__setitem__(1, d["channels"][0]), "repeat a channel"),
    "one channel fewer": (lambda d: d["channels"].pop(), "2 channels .* for a model of 3 inputs"),
    "one channel more": (lambda d: d["channels"].append("x"), "4 channels"),
    "multi_valued not a channel": (lambda d: d.__setitem__("multi_valued", ["nope"]), "multi_valued"),
    "output_name a number": (lambda d: d.__setitem__("output_name", 3), "output_name must be"),
}


@pytest.mark.parametrize("mutation", list(FITTED_MUTATIONS))
def test_corrupted_fitted_polynomial_document(outputs, mutation):
    doc = json.loads((outputs / "cluster.json").read_text())
    mutate, msg = FITTED_MUTATIONS[mutation]
    mutate(doc)
    with pytest.raises(ValueError, match=msg):
        PolynomialFitted.from_dict(doc)


# -- RBF -----------------------------------------------------------------------------------


def _copy_rbf(outputs, tmp_path):
    (tmp_path / "m.json").write_bytes((outputs / "rbf.json").read_bytes())
    return tmp_path / "m.json"


def test_rbf_model_is_one_file_and_round_trips(outputs, tmp_path):
    assert sorted(p.name for p in outputs.iterdir()) == ["cluster.json", "rbf.json"]  # no separate .pt
    path = _copy_rbf(outputs, tmp_path)
    d = json.loads(path.read_text())
    m = RBFFitted.load(path)
    assert m.n_centers == d["n_centers"] and RBFFitted.load(tmp_path / "m").n_centers == d["n_centers"]
    assert m.document(d["run"]) == d  # exact float round trip, checksum included
    assert {"run_id", "data_fingerprint", "pipeline"} <= set(d["run"])


def test_rbf_wrong_kind_version_or_invalid_json_names_the_file(outputs, tmp_path):
    path = _copy_rbf(outputs, tmp_path)
    d = json.loads(path.read_text())
    for doc, msg in [
        ({**d, "kind": "PolynomialNARX"}, "not a RBFNARX document"),
        ({**d, "version": 9}, "unsupported RBFNARX version 9"),
    ]:
        path.write_text(json.dumps(doc))
        with pytest.raises(ValueError, match=msg) as exc:
            RBFFitted.load(path)
        assert str(path) in str(exc.value)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="unreadable JSON") as exc:
        RBFFitted.load(path)
    assert str(path) in str(exc.value)


def _drop_row(a):
    return a[:-1]


#: (mutation of the document, expected message): a consistent-looking but wrong document (checksum
#: recomputed after the edit, so that the field checks themselves are exercised)
RBF_MUTATIONS = {
    "x_std zero": (lambda d: d["x_std"].__setitem__(0, 0.0), "x_std must be positive"),
    "x_std all zero": (lambda d: d.__setitem__("x_std", [0.0] * len(d["x_std"])), "x_std must be positive"),
    "x_std negative": (lambda d: d["x_std"].__setitem__(-1, -1.0), "x_std must be positive"),
    "x_std NaN": (lambda d: d["x_std"].__setitem__(0, float("nan")), "x_std holds non-finite"),
    "x_std short": (lambda d: d["x_std"].pop(), "x_std has shape"),
    "x_mean long": (lambda d: d["x_mean"].append(0.0), "x_mean has shape"),
    "x_mean text": (lambda d: d.__setitem__("x_mean", "abc"), "x_mean is not an array"),
    "y_std zero": (lambda d: d.__setitem__("y_std", 0.0), "y_std must be positive"),
    "y_std negative": (lambda d: d.__setitem__("y_std", -2.0), "y_std must be positive"),
    "y_std text": (lambda d: d.__setitem__("y_std", "1"), "y_std must be a finite number"),
    "y_std inf": (lambda d: d.__setitem__("y_std", float("inf")), "y_std must be a finite number"),
    "y_mean null": (lambda d: d.__setitem__("y_mean", None), "y_mean must be a finite number"),
    "y_range short": (lambda d: d.__setitem__("y_range", [0.0]), "y_range must be"),
    "centres one short": (
        lambda d: d["parameters"].__setitem__("centers", d["parameters"]["centers"][:-1]),
        "'centers' has shape",
    ),
    "centres wrong width": (lambda d: [r.pop() for r in d["parameters"]["centers"]], "'centers' has shape"),
    "widths wrong": (
        lambda d: d["parameters"].__setitem__("log_width", d["parameters"]["log_width"][:-1]),
        "'log_width' has shape",
    ),
    "weights longer (16-centre JSON, 8-centre weights)": (
        lambda d: d["parameters"].__setitem__("weight", d["parameters"]["weight"] * 2),
        "has shape",
    ),
    "bias vector": (lambda d: d["parameters"].__setitem__("bias", [0.0, 1.0]), "'bias' has shape"),
    "linear short": (lambda d: d["parameters"]["linear"].pop(), "'linear' has shape"),
    "NaN centre": (lambda d: d["parameters"]["centers"][0].__setitem__(0, float("nan")), "non-finite"),
    "missing weight": (lambda d: d["parameters"].pop("weight"), "lacks key 'weight'"),
    "parameters not a mapping": (lambda d: d.__setitem__("parameters", [1, 2]), "must be a mapping"),
    "duplicate channel": (lambda d: d["input_names"].__setitem__(1, d["input_names"][0]), "repeat a channel"),
    "one channel fewer": (lambda d: d["input_names"].pop(), "has shape"),
    "one channel more": (lambda d: d["input_names"].append("extra"), "has shape"),
    "channels as a string": (lambda d: d.__setitem__("input_names", "E,v"), "must be a list of names"),
    "channel not a string": (lambda d: d["input_names"].__setitem__(0, 3), "must be a list of names"),
    "ylag zero": (lambda d: d.__setitem__("ylag", 0), "ylag must be an integer >= 1"),
    "xlag text": (lambda d: d.__setitem__("xlag", "3"), "xlag must be an integer"),
    "xlag bool": (lambda d: d.__setitem__("xlag", True), "xlag must be an integer"),
    "n_centers disagrees": (lambda d: d.__setitem__("n_centers", d["n_centers"] * 2), "n_centers"),
    "missing output_name": (lambda d: d.pop("output_name"), "lacks key 'output_name'"),
    "missing x_std": (lambda d: d.pop("x_std"), "lacks key 'x_std'"),
}


@pytest.mark.parametrize("case", list(RBF_MUTATIONS))
def test_corrupted_rbf_document_is_refused_naming_the_file(outputs, tmp_path, case):
    mutate, msg = RBF_MUTATIONS[case]
    path = _copy_rbf(outputs, tmp_path)
    d = json.loads(path.read_text())
    mutate(d)
    path.write_text(json.dumps(with_checksum(d)))
    with pytest.raises(ValueError, match=msg) as exc:
        RBFFitted.load(path)
    assert str(path) in str(exc.value)


@pytest.mark.parametrize("case", list(RBF_MUTATIONS)[:8])
def test_any_edit_of_a_checksummed_rbf_file_is_detected(outputs, tmp_path, case):
    mutate, _ = RBF_MUTATIONS[case]
    path = _copy_rbf(outputs, tmp_path)
    d = json.loads(path.read_text())
    mutate(d)
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="checksum"):
        RBFFitted.load(path)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.floats(0.0, 1.0, exclude_max=True))
def test_truncated_rbf_file_is_a_value_error_naming_it(outputs, tmp_path, fraction):
    raw = (outputs / "rbf.json").read_bytes()
    path = tmp_path / "cut.json"
    path.write_bytes(raw[: int(fraction * len(raw))])
    with pytest.raises(ValueError) as exc:
        RBFFitted.load(path)
    assert str(path) in str(exc.value)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 10**9), st.sampled_from(b"0123456789.-eE,]}x"))
def test_byte_edits_of_an_rbf_file_never_load_silently(outputs, tmp_path, where, byte):
    """One byte replaced anywhere: a ValueError naming the file, or the very model that was saved."""
    raw = bytearray((outputs / "rbf.json").read_bytes())
    i = where % len(raw)
    same = raw[i] == byte
    raw[i] = byte
    path = tmp_path / "edit.json"
    path.write_bytes(bytes(raw))
    try:
        m = RBFFitted.load(path)
    except ValueError as exc:
        assert str(path) in str(exc)
        return
    # loaded: the byte was the same, or the edit hit nothing the model is made of (e.g. the key "checksum")
    assert same or m.to_dict(include_parameters=True) == ORIGINAL(outputs).to_dict(include_parameters=True)


def ORIGINAL(outputs):
    return RBFFitted.load(outputs / "rbf.json")


# the two-file format of earlier versions (<name>.json without parameters + <name>.pt): still read,
# through torch.load(weights_only=True), and checked the same way


def _legacy_pair(outputs, tmp_path, state=None):
    m = RBFFitted.load(outputs / "rbf.json")
    (tmp_path / "m.json").write_text(json.dumps(m.to_dict()))
    torch.save(m.state_dict() if state is None else state, tmp_path / "m.pt")
    return m, tmp_path / "m"


def test_legacy_pair_loads(outputs, tmp_path):
    m, prefix = _legacy_pair(outputs, tmp_path)
    assert RBFFitted.load(prefix).to_dict() == m.to_dict()
    (tmp_path / "m.pt").unlink()
    with pytest.raises(FileNotFoundError, match="m.pt"):
        RBFFitted.load(prefix)


def test_legacy_pair_with_mismatched_weights_is_refused(outputs, tmp_path):
    """A crash between the two renames of earlier versions: 16-centre weights beside an 8-centre JSON."""
    m = RBFFitted.load(outputs / "rbf.json")
    state = {k: torch.cat([v, v]) if v.ndim else v for k, v in m.state_dict().items() if k != "linear"}
    state["linear"] = m.state_dict()["linear"]
    _, prefix = _legacy_pair(outputs, tmp_path, state)
    with pytest.raises(ValueError, match="n_centers = 8 but the parameters hold 16 centres") as exc:
        RBFFitted.load(prefix)
    assert "m.json" in str(exc.value)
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
    _, prefix = _legacy_pair(outputs, tmp_path)
    marker = tmp_path / "pwned"
    torch.save({"centers": _Payload(marker)}, tmp_path / "m.pt")
    with pytest.raises(ValueError, match="m.pt"):  # refused by the weights-only unpickler, naming the file
        RBFFitted.load(prefix)
    assert not marker.exists()


@pytest.mark.parametrize("content", ["garbage", "pickle", "tensor"])
def test_wrong_state_file_gives_value_error(outputs, tmp_path, content):
    _, prefix = _legacy_pair(outputs, tmp_path)
    if content == "garbage":
        (tmp_path / "m.pt").write_text("this is not a torch file")
    elif content == "pickle":
        torch.save({"centers": _Payload(tmp_path / "pwned")}, tmp_path / "m.pt")
    else:
        torch.save(torch.zeros(3), tmp_path / "m.pt")
    with pytest.raises(ValueError, match="m.pt"):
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


@pytest.mark.parametrize(
    "case, match",
    [
        ("kind", "file kind 'PolynomialNARX' is not"),
        ("version", "bundle version 2 is not supported"),
        ("fingerprint", "fingerprint mismatch"),
        ("no_array", "corrupted data bundle"),
        ("no_datasets", "corrupted data bundle"),
        ("scaling_type", "corrupted data bundle"),
        ("datasets_type", "corrupted data bundle"),
        ("no_header", "no header"),
        ("object_array", "allow_pickle=False"),
        ("short_array", "has 200 samples, time vector has 3"),
        ("text", "not a data bundle file"),
        ("pickle", "not a data bundle file"),
        ("npy", "expected an .npz archive"),
        ("missing", "not a data bundle file"),
    ],
)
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
