"""Recorded data as a first-class source: separate validation files, required channels, one
missing-columns error, units, declarations (loops, multi-valued input), the damper preset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from workbench.data import CSVData, CSVFile, CSVSets, DataBundle, load_bundle, read_csv, save_bundle, save_csv

DT = 0.01


def _record(path: Path, n: int, seed: int) -> Path:
    """A recorded ARX system y(k) = 0.6 y(k-1) + 1e-3 (0.5 u(k-1) + 0.2 u(k-2)) (millimetre-sized, as the
    oscillator's), with z = 40 tanh(800 y)."""
    t = DT * np.arange(n)
    u = np.random.default_rng(seed).standard_normal(n)
    y = scipy.signal.lfilter([0.0, 0.5e-3, 0.2e-3], [1.0, -0.6], u)
    return save_csv(path, {"t": t, "u": u, "y": y, "z": 40.0 * np.tanh(y * 800)})


@pytest.fixture()
def files(tmp_path: Path) -> dict[str, Path]:
    return {
        "ident": _record(tmp_path / "train.csv", 300, 0),
        "test": _record(tmp_path / "test.csv", 120, 1),
        "sweep": _record(tmp_path / "sweep.csv", 80, 2),
    }


def _generic(files: dict[str, Path], **kw) -> CSVData:
    args = dict(
        identification=str(files["ident"]),
        validation={"test": str(files["test"]), "sweep": str(files["sweep"])},
        inputs=["u"],
        output="y",
        aux=["z"],
        file=CSVFile(time_column="t", units={"u": "N", "y": "m", "z": "N"}),
    )
    return CSVData(**{**args, **kw})


def test_separate_validation_files_are_named_ordered_and_scaled_with_the_identification_scales(files) -> None:
    b = _generic(files).build(0)
    assert list(b.validation) == ["test", "sweep"]
    assert len(b.identification) == 300  # n_identification defaults to the whole identification file
    raw = {k: read_csv(files[k]) for k in files}
    for name, key in (("identification", "ident"), ("test", "test"), ("sweep", "sweep")):
        ds = b.datasets[name]
        for ch in ("u", "y", "z"):
            scale = float(np.max(np.abs(raw["ident"][ch])))  # max-abs of the identification file
            assert b.scaling.scale(ch) == scale
            np.testing.assert_array_equal(ds.channel(ch), raw[key][ch] / scale)
        np.testing.assert_allclose(b.unscaled(name).output, raw[key]["y"], rtol=1e-15, atol=0)
        np.testing.assert_array_equal(ds.t, raw[key]["t"])
        assert ds.metadata["how"]["file"] == str(files[key])


def test_identification_file_split_and_extra_files(files) -> None:
    b = _generic(files, sets=CSVSets(n_identification=200)).build(0)
    assert list(b.validation) == ["recorded", "test", "sweep"]
    assert len(b.identification) == 200 and len(b.validation["recorded"]) == 100
    # the old single-file form: path + a split
    one = CSVData(
        str(files["ident"]), inputs=["u"], output="y", file=CSVFile(time_column="t"), sets=CSVSets(n_identification=250)
    ).build(0)
    assert list(one.validation) == ["recorded"] and len(one.validation["recorded"]) == 50


def test_units_reach_every_dataset(files) -> None:
    b = _generic(files).build(0)
    for ds in b.datasets.values():
        assert dict(ds.units) == {"u": "N", "y": "m", "z": "N"}
    d = CSVData(
        str(files["ident"]),
        inputs=["u", "ddt(u)"],
        output="y",
        file=CSVFile(time_column="t", units={"u": "N", "y": "m"}),
        sets=CSVSets(n_identification=250),
    ).build(0)
    assert d.identification.units["ddt(u)"] == "N/s"


def test_one_error_lists_every_missing_column_with_the_available_ones(files) -> None:
    c = CSVData(
        str(files["ident"]),
        inputs=["u", "E", "sign(v)"],
        output="F",
        aux=["x2"],
        file=CSVFile(time_column="time"),
        sets=CSVSets(n_identification=200),
    )
    with pytest.raises(ValueError) as e:
        c.build(0)
    msg = str(e.value)
    for col in ("'time' (time column)", "'F'", "'E'", "'v'", "'x2'"):  # sign(v) needs v (or x)
        assert col in msg, (col, msg)
    assert "available columns: ['t', 'u', 'y', 'z']" in msg
    assert msg.count("missing column") == 1


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"identification": None}, r"no data file: set data.path .* or data.identification"),
        ({"path": "x.csv"}, r"give data.path or data.identification, not both"),
        ({"validation": ["a.csv"]}, r"validation must map set names to CSV paths"),
        ({"validation": {"recorded": "a.csv"}}, r"set name 'recorded' is reserved"),
        ({"loops": [["u", "q"]]}, r"loops: channel\(s\) \['q'\] of pair \['u', 'q'\] not in dataset 'identification'"),
        ({"loops": [["u"]]}, r"loops: each entry must be an \[x, y\] pair"),
        ({"multi_valued": "z"}, r"multi_valued: 'z' is not an input of dataset 'identification'; inputs: \['u'\]"),
    ],
)
def test_bad_settings_name_the_key(files, kw, match) -> None:
    with pytest.raises(ValueError, match=match):
        _generic(files, **kw).build(0)


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"delimiter": ";;"}, r"^delimiter must be a single character.*';;'"),
        ({"delimiter": ""}, r"^delimiter must be a single character"),
        ({"units": ["m"]}, r"^units must map names to names"),
    ],
)
def test_bad_file_settings_are_refused_when_the_part_is_built(kw, match) -> None:
    with pytest.raises(ValueError, match=match):
        CSVFile(**kw)


def test_units_of_unknown_channels_name_file_units(files) -> None:
    with pytest.raises(ValueError, match=r"file.units: unknown channel\(s\) \['w'\]"):
        _generic(files, file=CSVFile(time_column="t", units={"w": "N"})).build(0)


def test_validation_files_must_share_the_sampling_step(files, tmp_path: Path) -> None:
    cols = read_csv(files["test"])
    p = save_csv(tmp_path / "slow.csv", {"t": 2 * np.asarray(cols["t"]), **{k: cols[k] for k in ("u", "y", "z")}})
    with pytest.raises(ValueError, match=r"validation 'fast'.*sampling step 0.02.* differs from .*0.01"):
        _generic(files, validation={"fast": str(p)}).build(0)


def test_declarations_reach_the_bundle_and_survive_save_load(files, tmp_path: Path) -> None:
    b = _generic(files, loops=[["u", "y"], ["y", "z"]]).build(0)
    assert b.loops == (("u", "y"), ("y", "z")) and b.multi_valued is None
    back = load_bundle(save_bundle(b, tmp_path / "b.npz"))
    assert back.loops == b.loops and back.multi_valued is None and back.fingerprint == b.fingerprint
    # declarations describe the data, not its arrays: not in the fingerprint
    assert _generic(files).build(0).fingerprint == b.fingerprint


def test_damper_preset_keeps_the_old_defaults(compose_cfg, tmp_path: Path) -> None:
    t = 0.002 * np.arange(2000)
    x = np.sin(2 * np.pi * t)
    p = save_csv(tmp_path / "d.csv", {"t": t, "x": x, "E": 1 + 0 * t, "F": 50 * np.cos(2 * np.pi * t) + 10 * x})
    from hydra.utils import instantiate

    cfg = compose_cfg(["data=csv_damper", f"data.path={p}"])
    b = instantiate(cfg.data, _convert_="all").build(0)
    assert isinstance(b, DataBundle)
    assert b.identification.input_names == ("E", "v", "sign(v)") and b.identification.output_name == "F"
    assert len(b.identification) == 1500 and list(b.identification.aux) == ["x"]
    assert b.loops == (("x", "F"), ("v", "F")) and b.multi_valued == "sign(v)"
    assert b.identification.units["v"] == "cm/s"


def test_generic_csv_config_has_no_damper_defaults(compose_cfg) -> None:
    cfg = compose_cfg(["data=csv"])
    for key in ("inputs", "output"):
        assert cfg.data._get_node(key)._is_missing(), key  # "???": required, Hydra names the key
    assert list(cfg.data.aux) == [] and cfg.data.sets.n_identification is None and cfg.data.path is None


# ------------------------------------------- through the application (issue 15: no tracebacks, presets compose)


def _report(compose_cfg, overrides, out: Path):
    from workbench.app.config import to_run_spec
    from workbench.runs import run

    return run(to_run_spec(compose_cfg(["tracking=off", *overrides])))


@pytest.mark.parametrize(
    "overrides,match",
    [
        ([], "data.inputs"),  # a required key, named by Hydra
        (["data.inputs=[u]", "data.output=y"], "data: no data file: set data.path"),
        (["data.path=rec.csv"], "data.inputs"),
        (["data.path=rec.csv", "data.inputs=[u]"], "data.output"),
        (
            [
                "data.path=REC",
                "data.inputs=[u]",
                "data.output=y",
                "data.file.time_column=t",
                "data.file.delimiter=';;'",
            ],
            "delimiter must be a single character",
        ),
    ],
)
def test_csv_config_mistakes_are_one_line_errors(compose_cfg, files, tmp_path: Path, overrides, match) -> None:
    overrides = [o.replace("REC", str(files["ident"])) for o in overrides]
    rep = _report(compose_cfg, ["data=csv", "pipelines=[classical]", *overrides], tmp_path)
    assert rep.failed and rep.error is not None and match in rep.error, rep.error


def test_tiny_preset_composes_with_data_csv(compose_cfg, files, tmp_path: Path) -> None:
    rep = _report(
        compose_cfg,
        [
            "experiment=tiny",
            "data=csv",
            f"data.identification={files['ident']}",
            f"data.validation={{test: '{files['test']}'}}",
            "data.inputs=[u]",
            "data.output=y",
            "data.file.time_column=t",
            "data.file.units={u: N, y: m}",
            "pipelines=[classical]",
        ],
        tmp_path,
    )
    assert not rep.failed, rep.error
    v = rep.summary["pipelines"]["classical"]["validation"]["test"]
    assert v["unit"] == "m" and v["rmse_physical"] == pytest.approx(rep.data.scaling.scale("y") * v["rmse"], rel=1e-12)
    assert rep.summary["data"]["units"] == {"u": "N", "y": "m"}
    na = rep.summary["data"]["validation"]["test"]["not_applicable"]
    assert na == {"loop_area": "no loop pair declared by the data"}
