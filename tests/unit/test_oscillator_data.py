"""``BoucWenData`` (data=bouc_wen): records against the simulator, noise on training only, scaling,
declarations, the config mirror, and the CSV round trip through ``CSVData``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.core.validation import as_generator
from workbench.data import BoucWenData, CSVData, CSVFile, Multisine, Sweep, save_csv
from workbench.systems import bouc_wen as bw
from workbench.systems import excitations as ex

SMALL = dict(multisine=Multisine(samples_per_period=512, n_periods=3), sweep=Sweep(rate=60.0), upsample=20)


@pytest.fixture(scope="module")
def small():
    return BoucWenData(**SMALL).build(7)


def test_records_are_the_simulator_s_with_noise_on_the_training_periods_only(small) -> None:
    g_train, g_test, g_noise = as_generator(7).spawn(3)  # the builder's documented spawning order
    train = bw.multisine_record(
        ex.multisine(g_train, n=512), 3, transient_periods=1, noise_std=bw.TRAINING_NOISE_STD, rng=g_noise
    )
    test = bw.multisine_record(ex.multisine(g_test, n=512), 1, transient_periods=1)
    sweep = bw.sweep_record(ex.sine_sweep(rate=60.0))
    ident, val = small.unscaled("identification"), small.unscaled("validation")
    assert len(ident) == 2 * 512 and len(val) == 512
    y_train = np.r_[ident.output, val.output]
    np.testing.assert_allclose(y_train, train.y, rtol=1e-15, atol=0)
    np.testing.assert_allclose(np.r_[ident.inputs["u"], val.inputs["u"]], train.u, rtol=1e-15, atol=0)
    np.testing.assert_allclose(np.r_[ident.aux["z"], val.aux["z"]], train.z, rtol=1e-15, atol=0)
    noise = y_train - train.y_clean
    assert abs(np.std(noise) / 8e-6 - 1) < 0.1 and abs(np.mean(noise)) < 1e-6  # 1536 samples of N(0, 8e-6²)
    np.testing.assert_allclose(small.unscaled("multisine_test").output, test.y_clean, rtol=1e-15, atol=0)
    np.testing.assert_allclose(small.unscaled("sine_sweep").output, sweep.y_clean, rtol=1e-15, atol=0)
    assert len(small.validation["sine_sweep"]) == ex.sine_sweep(rate=60.0).n
    # time axes at 750 Hz; the validation period continues the identification periods
    np.testing.assert_allclose(np.r_[ident.t, val.t], np.arange(3 * 512) / 750.0, rtol=0, atol=1e-12)
    assert small.validation["multisine_test"].metadata["noise"]["applied"] is False


def test_scaling_units_and_declarations(small) -> None:
    assert list(small.validation) == ["validation", "multisine_test", "sine_sweep"]
    ident = small.unscaled("identification")
    for ch in ("u", "y", "z"):
        assert small.scaling.scale(ch) == float(np.max(np.abs(ident.channel(ch))))
    for ds in small.datasets.values():
        assert dict(ds.units) == {"u": "N", "y": "m", "z": "N"}
        assert ds.input_names == ("u",) and ds.output_name == "y" and list(ds.aux) == ["z"]
    assert small.loops == (("u", "y"), ("y", "z")) and small.multi_valued is None
    assert 5e-4 < float(np.std(ident.output)) < 8e-4  # y std ≈ 6.6e-4 m (docs/design.md)


def test_same_seed_same_fingerprint_and_other_seed_new_phases() -> None:
    a, b = BoucWenData(**SMALL).build(3), BoucWenData(**SMALL).build(3)
    assert a.fingerprint == b.fingerprint
    assert BoucWenData(**SMALL).build(4).fingerprint != a.fingerprint


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"multisine": {"validation_periods": 3}}, r"validation_periods=3 leaves no identification period"),
        ({"validation": ["test"]}, r"validation: \['test'\] must be distinct names out of"),
        ({"aux": ["w"]}, r"aux: unknown channel\(s\) \['w'\]"),
        ({"noise_std": -1.0}, r"noise_std must be >= 0"),
        ({"multisine": {"n_periods": 0}}, r"n_periods must be an integer >= 1"),
        ({"params": {"A": 1.0}}, r"params: unknown Bouc–Wen parameter.*system=noel_schoukens_2016"),
        ({"scaling": "std"}, r"unknown scaling 'std'"),
    ],
)
def test_bad_settings(kw, match) -> None:
    with pytest.raises(ValueError, match=match):
        if "multisine" in kw:  # a bad part field is refused when the part is built
            kw = {"multisine": SMALL["multisine"].replace(**kw["multisine"])}
        BoucWenData(**{**SMALL, **kw}).build(0)


def test_config_mirrors_the_builder_and_the_parameter_table(compose_cfg) -> None:
    from hydra.utils import instantiate

    cfg = compose_cfg(["data=bouc_wen", "system=noel_schoukens_2016"])
    builder = instantiate(cfg.data, _convert_="all")
    assert isinstance(builder, BoucWenData)
    defaults = BoucWenData().get_params()
    assert builder.get_params() == {**defaults, "params": bw.PARAMETER_SETS["noel_schoukens_2016"].to_dict()}
    assert bw.resolve_params(dict(cfg.system.params)) == bw.PARAMETER_SETS["noel_schoukens_2016"]


def write_csv_files(bundle, root: Path) -> dict[str, str]:
    """Every set of ``bundle`` (physical units) as ``root/<name>.csv`` with columns t, u, y, z."""
    out = {}
    for name in bundle.datasets:
        ds = bundle.unscaled(name)
        out[name] = str(
            save_csv(root / f"{name}.csv", {"t": ds.t, "u": ds.inputs["u"], "y": ds.output, "z": ds.aux["z"]})
        )
    return out


def csv_builder(files: dict[str, str]) -> CSVData:
    return CSVData(
        identification=files["identification"],
        validation={k: v for k, v in files.items() if k != "identification"},
        inputs=["u"],
        output="y",
        aux=["z"],
        file=CSVFile(time_column="t", units={"u": "N", "y": "m", "z": "N"}),
        loops=[["u", "y"], ["y", "z"]],
    )


def test_csv_round_trip_gives_the_same_bundle(small, tmp_path: Path) -> None:
    raw = BoucWenData(**SMALL, scaling="none").build(7)  # the physical arrays, before any scaling
    back = csv_builder(write_csv_files(raw, tmp_path)).build(0)
    assert back.fingerprint == small.fingerprint  # same names, arrays (repr floats are exact) and scales
    assert back.loops == small.loops and back.multi_valued == small.multi_valued
    for name, ds in small.datasets.items():
        assert dict(back.datasets[name].units) == dict(ds.units)


def test_tiny_preset_sizes_each_data_source(compose_cfg) -> None:
    """experiment=tiny takes its record sizes from conf/preset/tiny_<data>.yaml (issue 15, item 9)."""
    bwc = compose_cfg(["experiment=tiny", "data=bouc_wen", "system=noel_schoukens_2016"])
    assert bwc.data.multisine.samples_per_period == 1024 and bwc.data.multisine.n_periods == 3
    assert compose_cfg(["experiment=tiny"]).data.n_samples == 900
    assert compose_cfg(["experiment=tiny", "data=mr_damper_sine"]).data.n_samples == 900
    assert (
        compose_cfg([]).data.n_samples == 4000
        and compose_cfg(["data=bouc_wen"]).data.multisine.samples_per_period == 8192
    )


# -- the benchmark's measured training record (workbench/data/records) ---------------------------------------------


def _record_columns() -> np.ndarray:
    """The shipped record's u and y columns read by NumPy (an independent parser), (40960, 2)."""
    from workbench.data.oscillator import BENCHMARK_TRAINING_RECORD

    return np.loadtxt(BENCHMARK_TRAINING_RECORD, delimiter=",", skiprows=1, usecols=(1, 2))


SHORT = {"multisine": Multisine(samples_per_period=1024, n_periods=3), "sweep": Sweep(f1=20.0, rate=40.0)}


def test_the_measured_record_gives_the_training_periods_and_the_test_sets_stay_simulated():
    from workbench.data import BoucWenData

    rec = BoucWenData(training_record="benchmark", aux=[], **SHORT).build(0)
    sim = BoucWenData(aux=[], **SHORT).build(0)
    raw = _record_columns()
    n = 1024  # transient period 1 dropped; periods 2-3 identify, period 4 validates (scaling round trip: 1 ulp)
    ident, val = rec.unscaled("identification"), rec.unscaled("validation")
    np.testing.assert_allclose(ident.inputs["u"], raw[n : 3 * n, 0], rtol=1e-15, atol=0)
    np.testing.assert_allclose(ident.output, raw[n : 3 * n, 1], rtol=1e-15, atol=0)
    np.testing.assert_allclose(val.output, raw[3 * n : 4 * n, 1], rtol=1e-15, atol=0)
    for name in ("multisine_test", "sine_sweep"):  # the same seed simulates the same test records
        ratio = rec.scaling.scales["y"] / sim.scaling.scales["y"]  # each bundle scaled by its own identification
        np.testing.assert_allclose(rec.validation[name].output * ratio, sim.validation[name].output, rtol=1e-14)
    recipe = rec.metadata["recipe"]
    assert recipe["builder"]["training_record"] == "benchmark" and len(recipe["training_record_sha256"]) == 64
    assert rec.fingerprint != sim.fingerprint
    assert not BoucWenData(training_record="benchmark").cacheable and BoucWenData().cacheable


def test_a_training_record_that_cannot_serve_is_refused_by_name(tmp_path, monkeypatch):
    from workbench.data import BoucWenData, oscillator

    with pytest.raises(ValueError, match=r"aux: \['z'\] with training_record='benchmark'"):
        BoucWenData(training_record="benchmark", **SHORT).build(0)
    with pytest.raises(ValueError, match=r"has 40960 rows; transient_periods=1 \+ n_periods=5 .* need 49152"):
        BoucWenData(training_record="benchmark", aux=[]).build(0)
    other = tmp_path / "rec.csv"
    other.write_text("t,u,x\n" + "".join(f"{i},{i * 0.1},{i}\n" for i in range(5000)))
    with pytest.raises(ValueError, match=r"lacks column\(s\) \['y'\]"):
        BoucWenData(training_record=str(other), aux=[], **SHORT).build(0)
    changed = tmp_path / "changed.csv"
    data = oscillator.BENCHMARK_TRAINING_RECORD.read_bytes()
    changed.write_bytes(data[:-2] + (b"9" if data[-2:-1] != b"9" else b"8") + data[-1:])
    monkeypatch.setattr(oscillator, "BENCHMARK_TRAINING_RECORD", changed)
    with pytest.raises(ValueError, match="is not the benchmark's record"):
        BoucWenData(training_record="benchmark", aux=[], **SHORT).build(0)
    with pytest.raises(ValueError, match="training_record must be null, 'benchmark' or a CSV path"):
        BoucWenData(training_record=3, aux=[], **SHORT).build(0)
