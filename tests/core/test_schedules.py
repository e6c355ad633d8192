import numpy as np
import pytest

from qlearn import schedules
from qlearn.errors import QLearnError


def test_linear_schedule_values():
    s = schedules.linear(1.0, 0.1, 0.5)
    # reaches 0.1 after half of a budget of 1000, linear before
    assert float(s.value(0, 1000)) == pytest.approx(1.0)
    assert float(s.value(250, 1000)) == pytest.approx(0.55)
    assert float(s.value(500, 1000)) == pytest.approx(0.1)
    assert float(s.value(900, 1000)) == pytest.approx(0.1)


def test_exponential_schedule_values():
    s = schedules.exponential(1.0, 0.05, 0.99)
    assert float(s.value(10, 100)) == pytest.approx(0.99**10, rel=1e-5)
    assert float(s.value(10_000, 100)) == pytest.approx(0.05)


def test_polynomial_step_size():
    s = schedules.polynomial(0.8)
    np.testing.assert_allclose(np.asarray(s.value_per_visit(np.array([1, 2, 10]))), [1.0, 2**-0.8, 10**-0.8], rtol=1e-6)


def test_parse_round_trip_and_errors():
    for text in ["linear:1.0,0.05,0.5", "exponential:1.0,0.01,0.999", "poly:0.8"]:
        assert str(schedules.parse("epsilon", text)) == text
    assert schedules.parse("epsilon", "0.25") == schedules.constant(0.25)
    with pytest.raises(QLearnError, match="linear"):
        schedules.parse("epsilon", "lnear:1,0,1")
    with pytest.raises(QLearnError, match="takes 3"):
        schedules.parse("epsilon", "linear:1,0")
    with pytest.raises(QLearnError, match="epsilon must be a number or a schedule"):
        schedules.parse("epsilon", "abc")


def test_schedule_bounds_are_refused_with_one_sentence():
    with pytest.raises(QLearnError, match="fraction"):
        schedules.linear(1.0, 0.1, 0.0)  # reaching the end after 0% of the budget is no schedule
    with pytest.raises(QLearnError, match="decay"):
        schedules.exponential(1.0, 0.1, 1.5)
    # a constant's value does not depend on time (and is finite at t = 0)
    c = schedules.parse("epsilon", 0.25)
    np.testing.assert_array_equal(np.asarray(c.value(np.array([0.0, 7.0]), 10.0)), [0.25, 0.25])
