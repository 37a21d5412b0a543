"""Datasets: transforms, scaling, noise, the MR damper recipe, CSV loading, save/load."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.data import (
    CSVData,
    CSVFile,
    CSVSets,
    DamperSets,
    DataBundle,
    Dataset,
    MRDamperData,
    Scaling,
    Simulation,
    add_noise,
    derive_channel,
    load_bundle,
    make_dataset,
    save_bundle,
    save_csv,
)
from workbench.systems import PARAMETER_SETS, simulate

DT = 0.002
T_COLUMN = CSVFile(time_column="t")
DAMPER_CSV = dict(inputs=["E", "v", "sign(v)"], output="F", aux=["x"])  # what data=csv_damper sets
FAST = dict(
    sets=DamperSets(
        sine_3hz_duration=1.0, sine_1hz_duration=1.0, loading_unloading_period=2.0, loading_unloading_cycles=1.0
    )
)


@pytest.fixture(scope="module")
def bundle() -> DataBundle:
    return MRDamperData().build(0)


@pytest.fixture(scope="module")
def clean() -> DataBundle:
    return MRDamperData(output_noise=0.0, scaling="none", **FAST).build(0)


# ---------------------------------------------------------------- transforms


def test_derived_channels() -> None:
    t = DT * np.arange(200)
    x = np.sin(2 * np.pi * t)
    ch = {"x": x}
    v = derive_channel("v", ch, DT)
    np.testing.assert_array_equal(v, np.gradient(x, DT, edge_order=2))
    np.testing.assert_array_equal(derive_channel("sign(v)", ch, DT), np.sign(v))
    d = derive_channel("diff(x)", ch, DT)
    assert d[0] == 0.0
    np.testing.assert_array_equal(d[1:], np.diff(x))
    np.testing.assert_array_equal(derive_channel("sign(diff(x))", ch, DT), np.sign(d))
    # a recorded velocity wins over the derivative of x
    vr = np.full(200, 3.0)
    np.testing.assert_array_equal(derive_channel("sign(v)", {"x": x, "v": -vr}, DT), -1.0)
    with pytest.raises(ValueError, match=r"unknown channel 'w'.*\['x'\].*sign\(\.\.\.\)"):
        derive_channel("sign(w)", ch, DT)


def test_make_dataset_units_and_nan_row() -> None:
    t = DT * np.arange(10)
    m = {"x": np.arange(10.0), "E": np.ones(10), "F": np.zeros(10)}
    ds = make_dataset(
        "a", t, m, inputs=["E", "v", "sign(v)"], output="F", aux=["x"], units={"x": "cm", "E": "V", "F": "N"}
    )
    assert ds.input_names == ("E", "v", "sign(v)")
    assert dict(ds.units) == {"E": "V", "v": "cm/s", "sign(v)": "1", "F": "N", "x": "cm"}
    m["E"] = m["E"].copy()
    m["E"][4] = np.inf
    with pytest.raises(ValueError, match=r"channel 'E' has a non-finite value inf at row 4"):
        make_dataset("a", t, m, inputs=["E"], output="F")


# ---------------------------------------------------------------- scaling


def test_scaling_round_trip_and_plain_dict(bundle: DataBundle) -> None:
    sc = bundle.scaling
    assert sc.kind == "maxabs"
    d = sc.to_dict()
    assert json.loads(json.dumps(d)) == d and Scaling.from_dict(d) == sc
    ident = bundle.identification
    for name, arr in ident.channels.items():
        assert np.max(np.abs(arr)) == pytest.approx(1.0, rel=1e-15), name
    raw = bundle.unscaled("identification")
    back = sc.apply(raw)
    for k in ident.channels:
        np.testing.assert_allclose(back.channel(k), ident.channel(k), rtol=1e-15, atol=0)
        np.testing.assert_allclose(raw.channel(k), ident.channel(k) * sc.scales[k], rtol=0, atol=0)
    with pytest.raises(ValueError, match="already scaled"):
        sc.apply(ident)
    with pytest.raises(ValueError, match="not scaled"):
        sc.invert(raw)


def test_scaling_fitted_on_identification_applied_unchanged(clean: DataBundle) -> None:
    b = MRDamperData(output_noise=0.0, **FAST).build(0)
    for name, ds in clean.validation.items():
        for k, arr in ds.channels.items():
            np.testing.assert_array_equal(b.validation[name].channel(k), arr / b.scaling.scales[k])
    assert b.scaling.scales["F"] == np.max(np.abs(clean.identification.output))
    assert clean.scaling.to_dict() == {"kind": "none", "scales": {}}
    with pytest.raises(ValueError, match=r"channel 'E'.*max \|value\| = 0.0"):
        Scaling.fit(Dataset("z", np.arange(3.0), {"E": np.zeros(3)}, np.ones(3)))
    with pytest.raises(ValueError, match=r"unknown scaling 'minmax'"):
        MRDamperData(scaling="minmax").build(0)


# ---------------------------------------------------------------- noise


def test_noise_std_is_the_fraction_of_the_signal_std() -> None:
    g = np.random.default_rng(0)
    m = {"a": g.standard_normal(20000) * 3.0, "b": np.sin(np.arange(20000) * 0.01)}
    noisy, stds = add_noise(m, {"a": 0.05}, 1)
    assert stds["a"] == pytest.approx(0.05 * m["a"].std()) and stds["b"] == 0.0
    assert np.std(noisy["a"] - m["a"]) == pytest.approx(stds["a"], rel=0.03)
    np.testing.assert_array_equal(noisy["b"], m["b"])
    # a channel's noise does not depend on the other channels' fractions
    noisy2, _ = add_noise(m, {"a": 0.05, "b": 0.1}, 1)
    np.testing.assert_array_equal(noisy2["a"], noisy["a"])
    with pytest.raises(ValueError, match=r"unknown channel\(s\) \['c'\]"):
        add_noise(m, {"c": 0.1}, 1)


def test_output_noise_on_identification_only_by_default(bundle: DataBundle, clean: DataBundle) -> None:
    noisy = bundle.unscaled("identification").output
    ref = clean.identification.output
    r = noisy - ref
    assert np.std(r) == pytest.approx(0.05 * np.std(ref), rel=0.1)
    meta = bundle.identification.metadata["noise"]
    assert meta["applied"] is True and meta["fractions"]["F"] == 0.05 and meta["on_validation"] is False
    assert bundle.validation["random"].metadata["noise"]["applied"] is False
    np.testing.assert_allclose(bundle.unscaled("random").output, clean.validation["random"].output, rtol=1e-14)


def test_input_noise_and_sign_of_noisy_velocity() -> None:
    b = MRDamperData(input_noise={"v": 0.1}, scaling="none", sets=FAST["sets"].replace(noise_on_validation=True)).build(
        4
    )
    c = MRDamperData(output_noise=0.0, scaling="none", **FAST).build(4)
    for ds in b.datasets.values():
        # sign(v) is the sign of the (noisy) velocity input, sample by sample
        np.testing.assert_array_equal(ds.inputs["sign(v)"], np.sign(ds.inputs["v"]))
        assert ds.metadata["noise"]["applied"] is True
    dv = b.identification.inputs["v"] - c.identification.inputs["v"]
    assert np.std(dv) == pytest.approx(0.1 * np.std(c.identification.inputs["v"]), rel=0.1)
    np.testing.assert_array_equal(b.identification.aux["x"], c.identification.aux["x"])  # x not noisy
    with pytest.raises(ValueError, match=r"input_noise names unknown channel\(s\) \['w'\]"):
        MRDamperData(input_noise={"w": 0.1}).build(0)


# ---------------------------------------------------------------- the recipe


def test_recipe_sets_and_shapes(bundle: DataBundle) -> None:
    assert list(bundle.validation) == ["random", "sine_3hz", "sine_1hz", "loading_unloading"]
    assert list(bundle.datasets) == ["identification", *bundle.validation]
    assert len(bundle.identification) == 1500 and len(bundle.validation["random"]) == 2500
    for name, ds in bundle.datasets.items():
        assert ds.name == name and ds.output_name == "F"
        assert ds.input_names == ("E", "v", "sign(v)") and "x" in ds.aux
        assert ds.units["F"] == "N" and ds.units["x"] == "cm" and ds.units["v"] == "cm/s"
        assert ds.metadata["seed"] == 0 and ds.metadata["scaled"] is True
        assert ds.metadata["recipe"]["params_name"] == "leva_piroddi_2002"
        assert ds.dt == pytest.approx(DT)
    # the random validation set continues the identification record in time
    assert bundle.validation["random"].t[0] == pytest.approx(1500 * DT)


def test_recipe_inputs_match_the_paper(bundle: DataBundle) -> None:
    full = np.r_[bundle.unscaled("identification").aux["x"], bundle.unscaled("random").aux["x"]]
    e = np.r_[bundle.unscaled("identification").inputs["E"], bundle.unscaled("random").inputs["E"]]
    assert full.std() == pytest.approx(0.35, rel=1e-12) and abs(full.mean()) < 1e-12
    assert e.min() >= 0.0 and e.max() <= 2.25
    assert e.mean() == pytest.approx(1.1, abs=0.02) and e.std() == pytest.approx(0.4, abs=0.02)
    s1 = bundle.unscaled("sine_1hz")
    t = s1.t
    np.testing.assert_allclose(s1.aux["x"], np.sin(2 * np.pi * t), atol=1e-12)
    np.testing.assert_allclose(s1.inputs["E"], np.sin(2 * np.pi * t) + 1.5, atol=1e-12)
    np.testing.assert_allclose(s1.inputs["v"], 2 * np.pi * np.cos(2 * np.pi * t), atol=1e-12)
    s3 = bundle.unscaled("sine_3hz")
    np.testing.assert_allclose(s3.aux["x"], np.sin(6 * np.pi * s3.t), atol=1e-12)
    np.testing.assert_allclose(s3.inputs["E"], 0.5 * np.sin(np.pi * s3.t) + 1.6, atol=1e-12)
    lu = bundle.unscaled("loading_unloading")
    assert np.ptp(lu.inputs["E"]) == 0.0 and lu.inputs["E"][0] == pytest.approx(1.1)
    half = len(lu) // 4  # 2 cycles by default: first half period rises
    assert np.all(np.diff(lu.aux["x"][:half]) > 0) and np.all(np.diff(lu.aux["x"][half : 2 * half]) < 0)


def test_force_is_the_damper_simulation(clean: DataBundle) -> None:
    """The sine_1hz force equals a direct simulation including the warm-up second."""
    s = clean.validation["sine_1hz"]
    tt = DT * np.arange(-500, len(s))
    r = simulate(
        np.sin(2 * np.pi * tt), np.sin(2 * np.pi * tt) + 1.5, dt=DT, velocity=2 * np.pi * np.cos(2 * np.pi * tt)
    )
    np.testing.assert_array_equal(s.output, r.force[500:])


def test_bit_identical_reproducibility(bundle: DataBundle) -> None:
    again = MRDamperData().build(0)
    assert again.fingerprint == bundle.fingerprint
    for name, ds in bundle.datasets.items():
        for k, arr in ds.channels.items():
            assert arr.tobytes() == again.datasets[name].channel(k).tobytes()
    g = MRDamperData().build(np.random.default_rng(0))
    assert g.fingerprint == bundle.fingerprint
    assert g.identification.metadata["seed"] == "generator"
    assert MRDamperData().build(1).fingerprint != bundle.fingerprint
    assert len(bundle.fingerprint) == 64


def test_config_friendly_constructor() -> None:
    d = MRDamperData(
        params=PARAMETER_SETS["spencer_1997"].to_dict(),
        n_samples=600,
        n_identification=300,
        validation=["random"],
        inputs=["E", "v"],
    )
    p = d.get_params()
    assert json.loads(json.dumps(p)) == p
    b = d.build(2)
    assert list(b.validation) == ["random"] and b.identification.input_names == ("E", "v")
    assert b.identification.metadata["recipe"]["params"]["x0"] == 14.3


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"params": "leva"}, r"unknown MR damper parameter set 'leva'.*leva_piroddi_2002"),
        ({"n_identification": 4000}, r"split longer than the record: n_identification=4000.*4000 samples"),
        ({"n_identification": 5000}, r"n_identification=5000"),
        ({"dt": 0.0}, r"dt must be positive.*0.0"),
        ({"dt": -0.002}, r"dt must be positive.*-0.002"),
        ({"simulation": Simulation(cutoff_hz=300.0)}, r"cutoff_hz=300.0.*Nyquist"),
        ({"validation": ["random", "sine"]}, r"unknown validation set\(s\) \['sine'\].*loading_unloading"),
        ({"inputs": ["E", "w"]}, r"unknown channel 'w'"),
    ],
)
def test_recipe_bad_input(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MRDamperData(**{**FAST, **kwargs}).build(0)


@pytest.mark.parametrize(
    "part, key, bad, match",
    [
        (Simulation, "transient", -1.0, "transient must be >= 0 seconds"),
        (Simulation, "x_std", -1, "x_std must be a non-negative finite number"),
        (Simulation, "e_std", float("nan"), "e_std must be a non-negative finite number"),
        (DamperSets, "sine_1hz_duration", -2.0, "sine_1hz_duration must be >= 0 seconds"),
        (DamperSets, "loading_unloading_shape", "square", "loading_unloading_shape must be one of"),
        (DamperSets, "noise_on_validation", "yes", "noise_on_validation must be true or false"),
        (CSVFile, "delimiter", ";;", "delimiter must be a single character"),
        (CSVFile, "dt", 0.0, "dt must be positive"),
        (CSVFile, "units", ["m"], "units must map names to names"),
        (CSVSets, "validation_fraction", 1.0, r"validation_fraction must be in \(0, 1\)"),
        (CSVSets, "scaling", "std", "scaling must be one of"),
    ],
)
def test_data_parts_refuse_a_bad_value_when_built_naming_the_field(part, key: str, bad, match: str) -> None:
    with pytest.raises(ValueError, match=rf"^{match}"):
        part(**{key: bad})


def test_the_damper_recipe_records_the_settings_flat_as_before() -> None:
    """The bundle's recipe names every setting at the top level (``transient``, not ``simulation.transient``):
    the compensation experiment reads it so; the parts' field names are distinct."""
    d = MRDamperData(simulation=Simulation(transient=0.5, substeps=2), **FAST)
    flat = d.flat_params()
    assert flat["transient"] == 0.5 and flat["substeps"] == 2 and flat["sine_3hz_duration"] == 1.0
    assert "simulation" not in flat and "sets" not in flat
    n_fields = len(Simulation.__dataclass_fields__) + len(DamperSets.__dataclass_fields__)
    assert len(flat) == len(d.get_params()) - 2 + n_fields  # no field name shared by a part and the top level
    assert set(MRDamperData.moved_keys) == set(flat) - set(d.get_params())


# ---------------------------------------------------------------- CSV


def _record_csv(clean: DataBundle, path: Path) -> Path:
    ident, rand = clean.identification, clean.validation["random"]
    cols = {
        "time": np.r_[ident.t, rand.t],
        "x": np.r_[ident.aux["x"], rand.aux["x"]],
        "v": np.r_[ident.inputs["v"], rand.inputs["v"]],
        "E": np.r_[ident.inputs["E"], rand.inputs["E"]],
        "F": np.r_[ident.output, rand.output],
    }
    return save_csv(path, cols)


def test_csv_round_trip_reproduces_the_simulated_arrays(clean: DataBundle, tmp_path: Path) -> None:
    path = _record_csv(clean, tmp_path / "rec.csv")
    b = CSVData(
        str(path), file=CSVFile(time_column="time"), sets=CSVSets(n_identification=1500, scaling="none"), **DAMPER_CSV
    ).build(0)
    assert list(b.validation) == ["recorded"]
    for mine, ref in [(b.identification, clean.identification), (b.validation["recorded"], clean.validation["random"])]:
        np.testing.assert_array_equal(mine.t, ref.t)
        assert mine.input_names == ref.input_names
        for k, arr in ref.channels.items():
            np.testing.assert_array_equal(mine.channel(k), arr, err_msg=k)
    # with max-abs scaling both builders give the same scales and arrays
    bs = CSVData(str(path), file=CSVFile(time_column="time"), sets=CSVSets(n_identification=1500), **DAMPER_CSV).build(
        0
    )
    ms = MRDamperData(output_noise=0.0, **FAST).build(0)
    assert bs.scaling == ms.scaling
    for k, arr in ms.identification.channels.items():
        np.testing.assert_array_equal(bs.identification.channel(k), arr)
    # renaming, a sampling step instead of a time column, a fraction split
    r = CSVData(
        str(path),
        file=CSVFile(dt=DT, columns={"F": "force", "E": "volt"}),
        inputs=["volt", "sign(diff(x))"],
        output="force",
        aux=["x"],
        sets=CSVSets(validation_fraction=0.25, scaling="none"),
    ).build(0)
    assert len(r.identification) == 3000 and len(r.validation["recorded"]) == 1000
    np.testing.assert_array_equal(
        r.identification.output,
        clean.identification.output[:1500].tolist() + clean.validation["random"].output[:1500].tolist(),
    )
    np.testing.assert_allclose(r.identification.t, DT * np.arange(3000), rtol=0, atol=0)


def test_csv_noise_uses_the_same_code(tmp_path: Path) -> None:
    t = DT * np.arange(400)
    path = save_csv(tmp_path / "r.csv", {"t": t, "x": np.sin(t * 9), "E": np.cos(t), "F": np.sin(t * 7)})
    a = CSVData(str(path), file=T_COLUMN, sets=CSVSets(n_identification=200), output_noise=0.05, **DAMPER_CSV).build(3)
    b = CSVData(str(path), file=T_COLUMN, sets=CSVSets(n_identification=200), output_noise=0.05, **DAMPER_CSV).build(3)
    assert a.fingerprint == b.fingerprint
    assert a.identification.metadata["noise"]["applied"] is True
    assert a.validation["recorded"].metadata["noise"]["applied"] is False
    assert a.identification.input_names == ("E", "v", "sign(v)")


def _write(path: Path, text: str) -> str:
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    "text,kwargs,match",
    [
        ("t,x,E\n0,0,1\n0.002,1,1\n", {}, r"missing column 'F'; available columns: \['t', 'x', 'E'\]"),
        (
            "t,x,E,F\n0,0,1,2\n0.002,abc,1,2\n0.004,1,1,1\n",
            {},
            r"column 'x' has a non-numeric value 'abc' at data row 1 \(line 3\)",
        ),
        (
            "t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.004,1,nan,1\n0.006,1,inf,1\n",
            {},
            r"column 'E' has a non-finite value 'nan' at data row 2 \(line 4\)",
        ),
        (
            "t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.005,1,1,1\n0.006,1,1,1\n",
            {},
            r"non-uniform time steps in column 't'.*data rows 1 and 2",
        ),
        (
            "t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.004,1,1,1\n",
            {"n_identification": 3},
            r"split longer than the record: n_identification=3.*3 samples",
        ),
        ("t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.004,1,1,1\n", {"time_column": None}, r"give file.time_column or file.dt"),
        ("t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.004,1,1,1\n", {"time_column": None, "dt": 0.0}, r"dt must be positive.*0.0"),
        (
            "t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.004,1,1,1\n",
            {"time_column": None, "dt": -1.0},
            r"dt must be positive.*-1.0",
        ),
        ("t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.004,1,1,1\n", {"dt": 0.001}, r"dt=0.001 disagrees"),
        (
            "t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.004,1,1,1\n",
            {"time_column": "time"},
            r"missing column 'time' \(time column\)",
        ),
        ("t,x,E,F\n0,0,1,2\n0.002,1,1\n", {}, r"data row 1 \(line 3\) has 3 fields"),
        ("t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.004,1,1,1\n", {"columns": {"G": "F"}}, r"columns to rename \['G'\]"),
        (
            "t,x,E,F\n0,0,1,2\n0.002,1,1,2\n0.004,1,1,1\n",
            {"scaling": "std"},
            r"scaling must be one of \['maxabs', 'none'\], got 'std'",
        ),
    ],
)
def test_csv_bad_input(tmp_path: Path, text: str, kwargs: dict, match: str) -> None:
    file = {"time_column": "t", **{k: v for k, v in kwargs.items() if k in CSVFile.__dataclass_fields__}}
    sets = {"n_identification": 2, **{k: v for k, v in kwargs.items() if k in CSVSets.__dataclass_fields__}}
    with pytest.raises(ValueError, match=match):
        CSVData(_write(tmp_path / "bad.csv", text), file=CSVFile(**file), sets=CSVSets(**sets), **DAMPER_CSV).build(0)


# ---------------------------------------------------------------- save / load


def test_save_load_round_trip(bundle: DataBundle, tmp_path: Path) -> None:
    path = save_bundle(bundle, tmp_path / "b.npz")
    back = load_bundle(path)
    assert back.fingerprint == bundle.fingerprint
    assert back.scaling == bundle.scaling
    assert list(back.datasets) == list(bundle.datasets)
    for name, ds in bundle.datasets.items():
        other = back.datasets[name]
        assert other.input_names == ds.input_names and list(other.aux) == list(ds.aux)
        assert dict(other.units) == dict(ds.units)
        assert other.metadata["noise"]["fractions"] == ds.metadata["noise"]["fractions"]
        for k, arr in ds.channels.items():
            assert other.channel(k).tobytes() == arr.tobytes()
        np.testing.assert_array_equal(other.t, ds.t)
    np.testing.assert_array_equal(back.unscaled("sine_1hz").output, bundle.unscaled("sine_1hz").output)


def test_load_rejects_foreign_files(bundle: DataBundle, tmp_path: Path) -> None:
    p = tmp_path / "other.npz"
    np.savez(p, a=np.zeros(3))
    with pytest.raises(ValueError, match="no header"):
        load_bundle(p)
    hdr = {"kind": "something.else", "version": 1}
    np.savez(p, header=np.frombuffer(json.dumps(hdr).encode(), dtype=np.uint8))
    with pytest.raises(ValueError, match=r"file kind 'something.else' is not 'workbench.DataBundle'"):
        load_bundle(p)
    hdr = {"kind": "workbench.DataBundle", "version": 99}
    np.savez(p, header=np.frombuffer(json.dumps(hdr).encode(), dtype=np.uint8))
    with pytest.raises(ValueError, match="version 99"):
        load_bundle(p)
    txt = tmp_path / "x.npz"
    txt.write_text("hello")
    with pytest.raises(ValueError, match="not a data bundle"):
        load_bundle(txt)
    # tampered arrays: the stored fingerprint no longer matches
    good = save_bundle(bundle, tmp_path / "g.npz")
    with np.load(good, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["d0_out"] = arrays["d0_out"] * 1.0001
    np.savez(tmp_path / "t.npz", **arrays)
    with pytest.raises(ValueError, match="fingerprint mismatch"):
        load_bundle(tmp_path / "t.npz")


def test_bundle_equality_and_no_scaling_metadata(clean: DataBundle, bundle: DataBundle) -> None:
    assert clean == MRDamperData(output_noise=0.0, scaling="none", **FAST).build(0)
    assert clean != bundle and len({clean, bundle}) == 2
    ds = clean.identification
    assert ds.metadata["scaled"] is False and ds.metadata["scaling"] == {"kind": "none", "scales": {}}
    assert clean.unscaled("identification") is ds
