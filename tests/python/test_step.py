"""uslc.step: the CLI's step experiment, numpy out without copies."""

import numpy as np
import pytest

import uslc
from conftest import run_cli


def test_step_indicators_equal_the_clis():
    result = uslc.step("exp(-2*s)/(10*s+1)", pid=(2.0, 0.2, 0.5, 50.0), duration=60.0, ts=0.01)
    cli = run_cli("step", "--plant", "exp(-2*s)/(10*s+1)", "--pid", "2,0.2,0.5,50",
                  "--duration", "60", "--ts", "0.01", "--json")
    assert result.indicators == cli  # every field, bit for bit (JSON nulls as None)
    assert result.standard["overshoot"] == cli["standard"]["overshoot"]
    assert result.diverged is False


def test_step_arrays_are_numpy_views_of_the_simulation():
    result = uslc.step("8/(s^2+0.878*s+21.5)", pid=(90, 3, 1), duration=2.0, ts=0.001)
    for name in ("t", "r", "y", "u", "e"):
        array = getattr(result, name)
        assert isinstance(array, np.ndarray) and array.dtype == np.float64
        assert array.shape == (2001,)
        assert not array.flags["OWNDATA"]  # the library's buffer, handed over, not copied
    np.testing.assert_allclose(result.t, np.arange(2001) * 0.001, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(result.e, result.r - result.y)


def test_num_den_is_the_same_plant_as_its_text():
    text = uslc.step("(0.5*s+2)/(s^2+3*s+2)", pid=(1, 1, 0))
    arrays = uslc.step((np.array([0.5, 2.0]), [1, 3, 2]), pid=(1, 1, 0))
    np.testing.assert_array_equal(text.y, arrays.y)
    assert text.indicators == arrays.indicators


def test_open_loop_and_discrete():
    open_loop = uslc.step("1/(s+1)", open_loop=True, duration=10.0, ts=0.01)
    assert open_loop.standard["steady_state"] == pytest.approx(1.0, abs=1e-9)
    discrete = uslc.step("1/(s+1)", pid=(1, 1, 0), mode="discrete", ts=0.01)
    cli = run_cli("step", "--plant", "1/(s+1)", "--pid", "1,1,0", "--mode", "discrete",
                  "--ts", "0.01", "--json")
    assert discrete.indicators == cli


@pytest.mark.parametrize("kwargs, message", [
    ({"plant": "1/(s+"}, "1/(s+"),
    ({"plant": "1/(s+1)", "pid": (1, 2)}, "pid: expected (kp, ki, kd) or (kp, ki, kd, n)"),
    ({"plant": "1/(s+1)", "ts": -1.0}, "sample time must be finite and > 0"),
    ({"plant": "1/(s+1)", "mode": "analog"}, "mode: expected"),
    ({"plant": "1/(s+1)", "band": 1.5}, "band must be in (0, 1)"),
    ({"plant": ([1], [])}, "the denominator has no coefficients"),
    ({"plant": 3.0}, "plant: expected a transfer function string or (num, den)"),
])
def test_step_bad_input_is_a_value_error(kwargs, message):
    with pytest.raises(ValueError) as error:
        uslc.step(**kwargs)
    assert message in str(error.value)
