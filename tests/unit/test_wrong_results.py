"""Issue 32, classes 6 and 7 in the library: results that were silently wrong and tracebacks that became
a correct result or one clear ValueError (docs/reliability.md, "Reliability 4: silently wrong and tracebacks")."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from workbench.control.limits import ActuatorLimits
from workbench.control.loop import ModelPlant, track
from workbench.control.polynomial import PolynomialInverse
from workbench.core.dataset import Dataset
from workbench.narx.model import PolynomialNARX
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.parts import Estimator, FROLSSelection


def first_order():
    """y(k) = 0.5 y(k-1) + u(k-1): ȳ = 2 ū."""
    return PolynomialNARX("y", ["u"], ["y(k-1)", "u(k-1)"], [0.5, 1.0])


@pytest.mark.parametrize("u", [1.0, 1e14, -3e14, 1e200, 1e-200])
def test_equilibrium_of_a_large_or_small_input_is_found(u):
    eqs = first_order().equilibria([u])
    assert len(eqs) == 1 and eqs[0].stable
    assert eqs[0].y == pytest.approx(2 * u, rel=1e-9)


def test_quadratic_equilibria_at_a_large_input():
    # 0 = 0.1 + u - 0.5 ȳ - 0.01 ȳ²: ȳ = (-0.5 ± sqrt(0.25 + 0.04 (u + 0.1))) / 0.02
    m = PolynomialNARX("y", ["u"], ["y(k-1)", "u(k-1)", "y(k-1)^2", "1"], [0.5, 1.0, -0.01, 0.1])
    u = 1e14
    disc = math.sqrt(0.25 + 0.04 * (u + 0.1))
    got = [e.y for e in m.equilibria([u])]
    assert got == pytest.approx([(-0.5 - disc) / 0.02, (-0.5 + disc) / 0.02], rel=1e-9)


def test_a_cancelled_coefficient_is_still_dropped():
    # y(k-1)^2 and y(k-1)*y(k-2) cancel: the static model is linear, one equilibrium
    m = PolynomialNARX("y", ["u"], ["y(k-1)", "u(k-1)", "y(k-1)^2", "y(k-1)*y(k-2)"], [0.5, 1.0, 0.3, -0.3])
    eqs = m.equilibria([1e14])
    assert [e.y for e in eqs] == pytest.approx([2e14], rel=1e-9)


@pytest.mark.parametrize("u_bar", [{"u": np.array([1.0, 2.0])}, [np.array([1.0, 2.0])], {"u": "1"}, ["x"]])
def test_equilibria_with_an_array_or_text_for_one_channel_is_a_clear_error(u_bar):
    with pytest.raises(ValueError, match="one number"):
        first_order().equilibria(u_bar)


class Frame:
    """The part of a data frame's interface that fit reads: labelled columns."""

    def __init__(self, columns):
        self._data = dict(columns)
        self.columns = list(self._data)

    def __getitem__(self, name):
        return self._data[name]

    def __array__(self, dtype=None, copy=None):
        return np.column_stack(list(self._data.values())).astype(dtype or float)


def test_a_data_frames_columns_are_taken_by_label():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal(200), rng.standard_normal(200)
    frame = Frame({"b": b, "a": a})
    ds = Dataset.from_arrays(frame, a + 2 * b, dt=0.1, inputs=["a", "b"])
    np.testing.assert_array_equal(ds.inputs["a"], a)
    np.testing.assert_array_equal(ds.inputs["b"], b)
    assert list(Dataset.from_arrays(frame, a, dt=0.1).inputs) == ["b", "a"]
    with pytest.raises(ValueError, match=r"\['c'\] not in the data frame's columns"):
        Dataset.from_arrays(frame, a, dt=0.1, inputs=["a", "c"])


def _line_fit(scale_u=1.0, scale_y=1.0, degree=2, n_terms=4):
    rng = np.random.default_rng(1)
    u = rng.standard_normal(300)
    y = np.zeros(300)
    for k in range(1, 300):
        y[k] = 0.5 * y[k - 1] + u[k - 1] + 0.2 * u[k - 1] ** 2
    pipe = ClassicalPipeline(
        ylag=1, xlag=1, degree=degree, selection=FROLSSelection(n_terms=n_terms), estimator=Estimator(n_noise_terms=0)
    )
    return pipe.fit(u * scale_u, y * scale_y, inputs=["u"]), u


def test_equation_after_a_fit_on_inputs_of_1e299_prints_the_coefficient():
    f, _ = _line_fit(scale_u=1e299)
    text = f.equation()
    assert "u(k-1)^2" in text
    assert "e-599" in text  # 0.2 / (1e299)², beyond the float range: printed, not an OverflowError


def test_bound_is_checked_in_the_users_units():
    f, u = _line_fit()
    for bad in (-1, 0, "big", True, math.nan):
        with pytest.raises(ValueError, match=f"got {bad!r}"):
            f.simulate(u[:, None], [0.0], bound=bad)
        with pytest.raises(ValueError, match="bound must be a number"):
            first_order().simulate(u, [0.0], bound=bad)


def test_predict_with_a_huge_integer_horizon_is_the_free_run():
    f, u = _line_fit()
    y = f.simulate(u[:, None], [0.0]).y
    np.testing.assert_allclose(f.predict(u[:, None], 10**20, y=y), f.predict(u[:, None], None, y=y))


def _loop(n=60):
    model = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [0.5, 1.0])
    f = SimpleNamespace(model=model, input_names=("E",), output_name="F")
    inv = PolynomialInverse(f, "E", {"E": 1.0, "F": 1.0}).bind({}, n=n)
    target = 1.0 + 0.2 * np.sin(np.arange(n) / 5.0)
    return inv, target


def test_track_refuses_a_nan_target_naming_the_sample():
    inv, target = _loop()
    target[17] = np.nan
    with pytest.raises(ValueError, match="target.*17"):
        track(inv, ModelPlant(inv, 60, [0.0]), target, ActuatorLimits(0.0, 2.25), initial_command=1.0)


def test_track_refuses_an_initial_command_outside_the_limits():
    inv, target = _loop()
    with pytest.raises(ValueError, match=r"initial_command 5.0 is outside the actuator limits \[0.0, 2.25\]"):
        track(inv, ModelPlant(inv, 60, [0.0]), target, ActuatorLimits(0.0, 2.25), initial_command=5.0)
    res = track(inv, ModelPlant(inv, 60, [0.0]), target, ActuatorLimits(0.0, 2.25), initial_command=2.25)
    assert res.command.max() <= 2.25 and res.command.min() >= 0.0


@pytest.mark.parametrize("dt", [0.0, -1.0, math.nan, math.inf])
def test_track_refuses_a_sample_interval_that_is_not_positive(dt):
    inv, target = _loop()
    with pytest.raises(ValueError, match="dt must be"):
        track(inv, ModelPlant(inv, 60, [0.0]), target, ActuatorLimits(0.0, 2.25, rate=10.0), initial_command=1.0, dt=dt)
    with pytest.raises(ValueError, match="dt must be"):
        ActuatorLimits(0.0, 2.25, rate=10.0).interval(1.0, dt)


def test_track_refuses_a_target_longer_than_the_inverses_record():
    inv, target = _loop(n=60)
    longer = np.concatenate([target, target])
    with pytest.raises(ValueError, match="target has 120 samples but the inverse was bound to a record of 60"):
        track(inv, ModelPlant(inv, 120, [0.0]), longer, ActuatorLimits(0.0, 2.25), initial_command=1.0)


# -- a second round (docs/reliability.md, "Reliability 4: ... classes 1, 4, 6, 7, 8", the new cases) --------


def test_a_model_saved_by_its_own_save_loads_back(tmp_path):
    """``fitted.save(path)`` then ``workbench.load_model(path)`` (the package's own example): the file
    carried no checksum and was refused ("carries no checksum ... refused")."""
    from workbench import load_model

    f, u = _line_fit()
    path = f.save(tmp_path / "m.json", metadata={"note": "by hand", "value": math.nan, "n": np.int64(3)})
    back = load_model(path)
    np.testing.assert_array_equal(back.model.theta, f.model.theta)
    assert back.simulate(u[:, None], [0.0]).y.tolist() == f.simulate(u[:, None], [0.0]).y.tolist()
    assert json.loads(path.read_text())["run"] == {"note": "by hand", "value": None, "n": 3}


def test_metadata_that_is_not_json_is_named_by_its_key(tmp_path):
    f, _ = _line_fit()
    with pytest.raises(ValueError, match=r"metadata\['when'\]: value .* of type object is not JSON-serialisable"):
        f.save(tmp_path / "m.json", metadata={"when": object()})
    assert not (tmp_path / "m.json").exists()


def test_inputs_of_unequal_lengths_are_named_with_their_shapes():
    """Two channels of 300 and 299 samples given as a mapping: NumPy's concatenation message before."""
    rng = np.random.default_rng(2)
    a, b = rng.standard_normal(300), rng.standard_normal(300)
    y = np.zeros(300)
    for k in range(1, 300):
        y[k] = 0.5 * y[k - 1] + a[k - 1] - b[k - 1]
    pipe = ClassicalPipeline(ylag=1, xlag=1, degree=1, selection=FROLSSelection(n_terms=3))
    f = pipe.fit(np.c_[a, b], y, inputs=["a", "b"])
    with pytest.raises(
        ValueError, match=r"u: every channel must be one-dimensional .* \{'a': \(300,\), 'b': \(299,\)\}"
    ):
        f.simulate({"a": a, "b": b[:-1]}, [0.0])
    assert f.simulate({"a": a, "b": b}, [0.0]).y.shape == (300,)


@pytest.mark.parametrize("horizons", [[1.5], [2, "3"], [True]])
def test_a_horizon_that_is_not_an_integer_is_refused(horizons):
    f, u = _line_fit()
    y = f.simulate(u[:, None], [0.0]).y
    with pytest.raises(ValueError, match="horizons must be positive integers"):
        f.predict_horizons(u[:, None], horizons, y=y)
    assert list(f.predict_horizons(u[:, None], [2.0, 1], y=y)) == [1, 2]


def test_equilibria_many_refuses_rows_of_another_width():
    """(3, 2) points for a one-input model were reshaped into six one-input points."""
    m = first_order()
    with pytest.raises(ValueError, match=r"U must have shape \(G, 1\) .* got \(3, 2\)"):
        m.equilibria_many(np.ones((3, 2)))
    assert [e[0].y for e in m.equilibria_many(np.array([1.0, 2.0]))] == pytest.approx([2.0, 4.0])
    assert m.equilibria_many(np.ones((0, 1))) == []


def test_equilibria_where_the_static_polynomial_overflows_say_so():
    """u = 1e200 in y(k) = 0.5 y(k-1) + u(k-1)^2: the coefficient 1e400 overflows; it was reported as a
    degenerate model ('every ȳ is an equilibrium')."""
    m = PolynomialNARX("y", ["u"], ["y(k-1)", "u(k-1)^2"], [0.5, 1.0])
    with pytest.raises(ValueError, match="too large: a coefficient of the static polynomial overflows float64"):
        m.equilibria([1e200])
    assert m.equilibria([1e100])[0].y == pytest.approx(2e200, rel=1e-9)


@pytest.mark.parametrize("digits", [-1, 0, 2.5, "4"])
def test_equation_digits_must_be_a_positive_integer(digits):
    f, _ = _line_fit()
    with pytest.raises(ValueError, match=f"digits must be an integer >= 1, got {digits!r}"):
        f.equation(digits=digits)


@pytest.mark.parametrize("bound", [math.nan, -1.0, 0, "big"])
def test_track_refuses_a_bound_that_is_not_positive(bound):
    """A NaN, zero or negative bound stopped the loop at its first step as 'diverged'; a text one raised a
    TypeError from the loop."""
    inv, target = _loop()
    with pytest.raises(ValueError, match=f"bound must be a number > 0 .* got {bound!r}"):
        track(inv, ModelPlant(inv, 60, [0.0]), target, ActuatorLimits(0.0, 2.25), initial_command=1.0, bound=bound)


def test_actuator_limits_take_numpy_numbers():
    lim = ActuatorLimits(np.float32(0.0), np.int64(2), rate=np.float64(5.0))
    assert lim.interval(1.0, np.float32(0.1)) == pytest.approx((0.5, 1.5))
    with pytest.raises(ValueError, match="limits.lo must be a finite number, got np.True_"):
        ActuatorLimits(np.bool_(True), 2.0)


def test_an_inverse_with_a_zero_scale_is_refused_naming_the_channel():
    f = SimpleNamespace(model=first_order(), input_names=("E",), output_name="F")
    with pytest.raises(ValueError, match=r"scales\['E'\] must be a positive finite number .* got 0.0"):
        PolynomialInverse(f, "E", {"E": 0.0, "F": 1.0})
    inv = PolynomialInverse(f, "E", {"E": 1.0, "F": 1.0})
    with pytest.raises(ValueError, match="n must be the record's length, an integer >= 1, got -5"):
        inv.bind({}, n=-5)


def test_a_fit_on_no_samples_says_so():
    pipe = ClassicalPipeline(ylag=1, xlag=1, degree=1)
    with pytest.raises(ValueError, match="u and y hold no samples"):
        pipe.fit(np.zeros(0), np.zeros(0), inputs=["u"])
