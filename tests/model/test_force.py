"""Force per mass against rate (eqs. 1-3)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from lipcal.errors import OutOfRangeError, ParameterError
from lipcal.model.force import LinearForce, PiecewiseLinearForce, force_from_dict


def test_linear_values_and_range():
    f = LinearForce(slope=20.0, intercept=2000.0, valid_range=(100, 300))
    assert_allclose(f([100, 200, 300]), [4000, 6000, 8000])
    with pytest.raises(OutOfRangeError) as info:
        f(99.0)
    assert info.value.valid_range == (100.0, 300.0) and info.value.rate == 99.0
    assert f(350.0, extrapolate=True) == pytest.approx(9000.0)


def test_piecewise_is_continuous_at_knee_and_matches_paper_coefficients():
    f = PiecewiseLinearForce(knee=190, at_knee=5000, slope_low=8, slope_high=25, valid_range=(100, 320))
    eps = 1e-9
    assert_allclose(f(190 - eps), f(190 + eps), atol=1e-6)
    c1, d1, c2, d2 = f.paper_coefficients()
    r = np.array([110.0, 150.0, 189.0])
    assert_allclose(f(r), c1 * r + d1)
    r = np.array([191.0, 250.0, 320.0])
    assert_allclose(f(r), c2 * r + d2)
    assert f.slope_at(150) == 8 and f.slope_at(250) == 25


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(knee=400, at_knee=5000, slope_low=1, slope_high=1, valid_range=(100, 300)),
        dict(knee=200, at_knee=100, slope_low=10, slope_high=1, valid_range=(100, 300)),
        dict(knee=200, at_knee=float("nan"), slope_low=1, slope_high=1, valid_range=(100, 300)),
        dict(knee=200, at_knee=5000, slope_low=1, slope_high=1, valid_range=(300, 100)),
    ],
)
def test_piecewise_rejects_nonsense(kwargs):
    with pytest.raises(ParameterError):
        PiecewiseLinearForce(**kwargs)


def test_linear_rejects_nonpositive_force_in_range():
    with pytest.raises(ParameterError, match="positive"):
        LinearForce(slope=-50.0, intercept=1000.0, valid_range=(10, 100))


def test_nonsense_rates():
    f = LinearForce(slope=20.0, intercept=2000.0, valid_range=(100, 300))
    for bad in (-5, 0, float("nan"), float("inf")):
        with pytest.raises(ParameterError):
            f(bad, extrapolate=True)


def test_from_dict_reads_estimates_at_mean():
    f = force_from_dict({"model": "piecewise_linear", "knee": {"mean": 200, "sd": 5, "ci95": [190, 210]},
                         "at_knee": 3000.0, "slope_low": 5.0, "slope_high": 10.0, "valid_range": [100, 300]})
    assert f(200) == 3000.0
    with pytest.raises(ParameterError, match="unknown force model"):
        force_from_dict({"model": "quadratic", "valid_range": [1, 2]})


@settings(max_examples=80, deadline=None)
@given(knee=st.floats(120, 280), at_knee=st.floats(8000, 10000), s1=st.floats(0, 40), s2=st.floats(0, 40),
       r1=st.floats(100, 300), r2=st.floats(100, 300))
def test_force_monotone_in_rate_for_nonnegative_slopes(knee, at_knee, s1, s2, r1, r2):
    # EMG (and so F) grows with rate (Wohlert & Hammen 2000): non-negative slopes give a monotone F(R).
    # (at_knee >= 8000 > 40 * 180 keeps F positive down to R1 = 100, as the constructor demands.)
    f = PiecewiseLinearForce(knee=knee, at_knee=at_knee, slope_low=s1, slope_high=s2, valid_range=(100, 300))
    lo, hi = sorted((r1, r2))
    assert f(lo) <= f(hi) + 1e-9
