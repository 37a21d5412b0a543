"""Issue 32, classes 6 and 7 in the library: results that were silently wrong and tracebacks that became
a correct result or one clear ValueError (docs/reliability.md, "Reliability 4: silently wrong and tracebacks")."""

from __future__ import annotations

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
    f = SimpleNamespace(model=model, channels=("E",), output_name="F")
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
