"""The lip model's equations against closed-form algebra and numerical integration."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from lipcal.errors import ModelDomainError, ParameterError
from lipcal.model import viscoelastic as ve

XI_WN = [(0.1, 20.0), (0.35, 40.0), (0.6, 25.0), (0.9, 60.0)]


@pytest.mark.parametrize("xi,wn", XI_WN)
def test_step_response_solves_eq4(xi, wn):
    # m x'' + c x' + k x = F u(t) with m = 1, c = 2 xi wn, k = wn^2, F = k s.
    s = 5.0

    def rhs(t, y):
        x, dx = y
        return [dx, wn**2 * s - 2 * xi * wn * dx - wn**2 * x]

    t = np.linspace(0, 8 / (xi * wn), 400)
    sol = solve_ivp(rhs, (0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12)
    # The integrator is asked for 1e-10 relative accuracy; 1e-7 mm is far below it in absolute terms.
    assert_allclose(ve.step_response(t, xi=xi, wn=wn, final=s), sol.y[0], atol=1e-7)


@pytest.mark.parametrize("xi,wn", XI_WN)
def test_period_and_times(xi, wn):
    wd = wn * np.sqrt(1 - xi**2)
    assert_allclose(ve.period(xi=xi, wn=wn), 2 * np.pi / wd, rtol=1e-12)
    # Eq. 6 in the paper's form with m = 1, k = wn^2.
    assert_allclose(ve.period(xi=xi, wn=wn), 2 * np.pi * np.sqrt(1 / (wn**2 * (1 - xi**2))), rtol=1e-12)
    assert_allclose(ve.contraction_time(xi=xi, wn=wn), np.pi / (2 * wd), rtol=1e-12)
    tr = ve.rise_time(xi=xi, wn=wn)
    # Exact rise time: the response first reaches its final value there, and not before.
    assert_allclose(ve.step_response(tr, xi=xi, wn=wn), 1.0, atol=1e-12)
    before = np.linspace(1e-6, tr * (1 - 1e-6), 500)
    assert np.all(ve.step_response(before, xi=xi, wn=wn) < 1.0)
    # It exceeds T/4 for any damping (the paper's approximation holds only as xi -> 0).
    assert tr > ve.contraction_time(xi=xi, wn=wn)


def test_rise_time_tends_to_quarter_period():
    xi = 1e-6
    assert_allclose(ve.rise_time(xi=xi, wn=30.0), ve.contraction_time(xi=xi, wn=30.0), rtol=1e-5)


@pytest.mark.parametrize("xi", [0.1, 0.35, 0.7])
def test_first_peak_matches_response(xi):
    wn = 40.0
    t_peak = ve.period(xi=xi, wn=wn) / 2
    assert_allclose(ve.step_response(t_peak, xi=xi, wn=wn, final=2.0), ve.first_peak(xi=xi, final=2.0), rtol=1e-12)


def test_first_peak_overshoot_at_035_is_31_percent():
    # docs/model.md#s-final-value: "31% above s at xi = 0.35".
    assert_allclose(ve.first_peak(xi=0.35), 1.31, atol=0.005)


def test_stiffness_eq8_consistent_with_quarter_period():
    s, v, xi = 4.0, 90.0, 0.3
    wn = np.sqrt(ve.stiffness(s=s, v=v, xi=xi))
    assert_allclose(s / ve.contraction_time(xi=xi, wn=wn), v, rtol=1e-12)
    assert_allclose(ve.stiffness(s=s, v=v, xi=xi, mass=2.5), 2.5 * wn**2, rtol=1e-12)


def test_nonlinear_stiffness_units():
    # 5 mm in centimetres is 0.5: (1 + 0.25)^0.5; in millimetres (1 + 25)^0.5.
    assert_allclose(ve.nonlinear_stiffness(2.0, 5.0), 2.0 * 1.25**0.5, rtol=1e-12)
    assert_allclose(ve.nonlinear_stiffness(2.0, 5.0, nonlinear_unit_mm=1.0), 2.0 * 26**0.5, rtol=1e-12)
    assert_allclose(ve.nonlinear_stiffness(2.0, 5.0, alpha=1.0), 2.0 * 1.25, rtol=1e-12)
    assert ve.nonlinear_stiffness(2.0, 0.0) == 2.0


def test_eq11_is_paper_formula_in_its_own_unit():
    # Read with s in the eq. 10 unit (L = 1), eq. 11 is exactly the paper's printed formula.
    s, a, xi = 0.6, 500.0, 0.35
    paper = np.sqrt(4 * s * (1 - xi**2) * a / (np.pi**2 * np.sqrt(1 + s**2)))
    assert_allclose(ve.speed_from_displacement(s, force_per_mass=a, xi=xi, nonlinear_unit_mm=1.0), paper, rtol=1e-14)


GRID = [(xi, a, s) for xi in (0.05, 0.3, 0.6, 0.95) for a in (800.0, 6000.0, 20000.0) for s in (0.3, 2.0, 6.0, 15.0)]


@pytest.mark.parametrize("xi,a,s", GRID)
def test_eq11_and_corrected_eq12_are_inverses(xi, a, s):
    v = ve.speed_from_displacement(s, force_per_mass=a, xi=xi)
    assert_allclose(ve.displacement_from_speed(v, force_per_mass=a, xi=xi), s, rtol=1e-10)


@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.5, 0.8, 1.5])
def test_inverse_holds_for_other_alpha(alpha):
    xi, a = 0.35, 6000.0
    # For alpha > 0.5 eq. 11 rises only up to s = L / sqrt(2 alpha - 1): stay on that branch.
    top = 10.0 / np.sqrt(2 * alpha - 1) if alpha > 0.5 else 30.0
    for s in np.linspace(0.1, 0.95 * top, 7):
        v = ve.speed_from_displacement(s, force_per_mass=a, xi=xi, alpha=alpha)
        assert_allclose(ve.displacement_from_speed(v, force_per_mass=a, xi=xi, alpha=alpha), s, rtol=1e-8)


def test_printed_eq12_differs_from_inverse():
    # docs/model.md#eq-12: the printed eq. 12 (with (1 - xi^2) where algebra gives its square)
    # disagrees with eq. 11 by several percent at xi = 0.3.
    xi, a = 0.3, 6000.0
    s = np.array([2.0, 4.0, 6.0])
    v = ve.speed_from_displacement(s, force_per_mass=a, xi=xi)
    printed = ve.displacement_from_speed(v, force_per_mass=a, xi=xi, printed=True)
    # The printed form amounts to q * sqrt(1 - xi^2) in place of q, so for small s it is short by
    # 1 - sqrt(1 - xi^2) (4.6% at xi = 0.3), and by more as the nonlinearity grows.
    rel = 1 - printed / s
    assert np.all(rel >= (1 - np.sqrt(1 - xi**2)) * (1 - 1e-9))
    assert np.all(np.diff(rel) > 0)
    # The printed form evaluated by hand (in the eq. 10 unit, cm): the function is that formula.
    vu, au = v / 10.0, a / 10.0
    by_hand = 10.0 * np.sqrt(np.pi**4 * vu**4 / (16 * au**2 * (1 - xi**2) - np.pi**4 * vu**4))
    assert_allclose(printed, by_hand, rtol=1e-12)
    assert_allclose(ve.displacement_from_speed(v, force_per_mass=a, xi=xi), s, rtol=1e-12)


def test_existence_limit_raises_just_above_and_works_just_below():
    a, xi = 6000.0, 0.35
    limit = ve.speed_limit(force_per_mass=a, xi=xi)
    # docs/model.md#eq-12-limit: the bound with L = 10 mm: v^2 < 4 (1 - xi^2) a L / pi^2.
    assert_allclose(limit**2, 4 * (1 - xi**2) * a * 10.0 / np.pi**2, rtol=1e-12)
    s_below = ve.displacement_from_speed(limit * (1 - 1e-6), force_per_mass=a, xi=xi)
    assert np.isfinite(s_below) and s_below > 100.0  # the asymptote: s grows without bound
    with pytest.raises(ModelDomainError) as info:
        ve.displacement_from_speed(limit * (1 + 1e-6), force_per_mass=a, xi=xi)
    assert info.value.limit == pytest.approx(limit)
    assert "cannot move faster" in str(info.value)
    with pytest.raises(ModelDomainError):
        ve.displacement_from_speed(limit, force_per_mass=a, xi=xi)


def test_limit_for_alpha_above_half_is_eq11_maximum():
    a, xi, alpha = 6000.0, 0.35, 1.0
    s = np.linspace(0.01, 60, 20001)
    vmax = ve.speed_from_displacement(s, force_per_mass=a, xi=xi, alpha=alpha).max()
    assert_allclose(ve.speed_limit(force_per_mass=a, xi=xi, alpha=alpha), vmax, rtol=1e-6)
    assert ve.speed_limit(force_per_mass=a, xi=xi, alpha=0.3) == np.inf


def test_force_per_mass_from_gesture_inverts_eq11():
    s, v, xi = 5.0, 100.0, 0.4
    a = ve.force_per_mass_from_gesture(s=s, v=v, xi=xi)
    assert_allclose(ve.speed_from_displacement(s, force_per_mass=a, xi=xi), v, rtol=1e-12)


@pytest.mark.parametrize(
    "call",
    [
        lambda: ve.step_response(0.1, xi=1.0, wn=30),
        lambda: ve.step_response(0.1, xi=0.0, wn=30),
        lambda: ve.step_response(0.1, xi=0.3, wn=-1),
        lambda: ve.speed_from_displacement(-1.0, force_per_mass=100, xi=0.3),
        lambda: ve.speed_from_displacement(1.0, force_per_mass=0, xi=0.3),
        lambda: ve.displacement_from_speed(float("nan"), force_per_mass=100, xi=0.3),
        lambda: ve.nonlinear_stiffness(1.0, 1.0, alpha=-1),
        lambda: ve.displacement_from_speed(1.0, force_per_mass=100, xi=0.3, alpha=1.0, printed=True),
    ],
)
def test_nonsense_parameters_raise_parameter_error(call):
    with pytest.raises(ParameterError):
        call()


@settings(max_examples=60, deadline=None)
@given(
    xi=st.floats(0.01, 0.99),
    a=st.floats(100.0, 50000.0),
    s1=st.floats(0.05, 40.0),
    s2=st.floats(0.05, 40.0),
)
def test_speed_monotone_in_displacement_for_alpha_half(xi, a, s1, s2):
    # For alpha = 0.5, s / sqrt(1 + s^2) is strictly increasing: so is v(s), and so s(v).
    lo, hi = sorted((s1, s2))
    v_lo = ve.speed_from_displacement(lo, force_per_mass=a, xi=xi)
    v_hi = ve.speed_from_displacement(hi, force_per_mass=a, xi=xi)
    assert v_lo <= v_hi
    assert ve.displacement_from_speed(v_lo, force_per_mass=a, xi=xi) <= ve.displacement_from_speed(
        v_hi, force_per_mass=a, xi=xi) * (1 + 1e-9)


@settings(max_examples=60, deadline=None)
@given(xi=st.floats(0.01, 0.99), a1=st.floats(100.0, 50000.0), a2=st.floats(100.0, 50000.0),
       frac=st.floats(0.01, 0.99))
def test_more_force_less_displacement_at_same_speed(xi, a1, a2, frac):
    # keep_velocity: at a fixed speed, a larger F/m (faster rate) gives a smaller displacement.
    lo, hi = sorted((a1, a2))
    v = frac * ve.speed_limit(force_per_mass=lo, xi=xi)
    assert ve.displacement_from_speed(v, force_per_mass=hi, xi=xi) <= ve.displacement_from_speed(
        v, force_per_mass=lo, xi=xi) * (1 + 1e-9)
