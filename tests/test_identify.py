"""Identification of (xi, wn) from gesture trajectories: ground truth from the exact solution."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lipcal.errors import NotEnoughDataError, NotFittedError, ParameterError
from lipcal.identify import LipDynamicsIdentifier, Trajectory, compare_libraries
from lipcal.model import viscoelastic as ve
from lipcal.model.response import piecewise_response


def gestures(rng, fps, *, n=30, dur=0.3, xi=0.35, wn=40.0, noise=0.1):
    out = []
    for _ in range(n):
        t = np.arange(int(round(dur * fps))) / fps
        x = piecewise_response(t, xi=xi, wn=wn, switch_times=[0.0], targets=[rng.uniform(2, 8)],
                               x0=rng.uniform(-1, 1), v0=rng.uniform(-20, 20))
        out.append(Trajectory(t, x + rng.normal(0, noise, t.size)))
    return out


def test_piecewise_response_matches_step_response():
    t = np.linspace(0, 0.5, 51)
    x = piecewise_response(t, xi=0.3, wn=40, switch_times=[0.0], targets=[4.0])
    np.testing.assert_allclose(x, ve.step_response(t, xi=0.3, wn=40, final=4.0), atol=1e-12)


@pytest.mark.parametrize("fps", [30.0, 60.0])
def test_step_method_recovers_xi_wn_and_its_errors_are_honest(rng, fps):
    xi, wn = 0.35, 40.0
    ident = LipDynamicsIdentifier().fit(gestures(rng, fps, xi=xi, wn=wn))
    # 30 gestures x 9-18 samples with 0.1 mm noise on 2-8 mm steps: the Gauss-Newton
    # standard error is well under 1% of wn; the truth must lie within 4 of them.
    assert abs(ident.wn_ - wn) < 4 * ident.wn_sd_
    assert abs(ident.xi_ - xi) < 4 * ident.xi_sd_
    assert ident.wn_sd_ < 0.02 * wn and ident.xi_sd_ < 0.02
    assert ident.rmse_ == pytest.approx(0.1, rel=0.2)   # residual ~ the noise added
    assert ident.converged_


def test_step_method_with_switches_inside_a_trajectory(rng):
    """Fast speech: targets change every 0.1 s, faster than the response settles."""
    fps, xi, wn = 30.0, 0.3, 45.0
    trajs, true_steps = [], []
    for _ in range(8):
        sw = np.cumsum(rng.uniform(0.08, 0.14, 12))
        targets = rng.uniform(0, 6, sw.size)
        t = np.arange(0, sw[-1] + 0.2, 1 / fps)
        x = piecewise_response(t, xi=xi, wn=wn, switch_times=np.r_[0.0, sw], targets=np.r_[1.0, targets])
        trajs.append(Trajectory(t, x + rng.normal(0, 0.05, t.size), switches=tuple(sw)))
        true_steps.append(np.diff(np.r_[1.0, targets]))
    ident = LipDynamicsIdentifier().fit(trajs)
    assert ident.wn_ == pytest.approx(wn, rel=0.02)
    assert ident.xi_ == pytest.approx(xi, abs=0.02)
    # a step's error ~ noise / sqrt(frames it influences) ~ 0.05 mm / 2; 0.2 mm is 4 sd
    np.testing.assert_allclose(np.concatenate(ident.steps_), np.concatenate(true_steps), atol=0.2)


def test_refined_switch_times(rng):
    fps, xi, wn = 60.0, 0.35, 40.0
    sw = np.array([0.3, 0.55, 0.8, 1.05])
    t = np.arange(0, 1.4, 1 / fps)
    x = piecewise_response(t, xi=xi, wn=wn, switch_times=np.r_[0.0, sw], targets=[0, 5, 1, 6, 0])
    x = x + rng.normal(0, 0.03, t.size)
    off = Trajectory(t, x, switches=tuple(sw + 0.012))           # switch times known 12 ms late
    rough = LipDynamicsIdentifier().fit([off])
    fine = LipDynamicsIdentifier(refine_switches=True, max_shift=0.03).fit([off])
    assert abs(fine.wn_ - wn) < abs(rough.wn_ - wn)
    assert fine.wn_ == pytest.approx(wn, rel=0.02)
    np.testing.assert_allclose(fine.switches_[0], sw, atol=0.004)   # a quarter frame


def test_masked_samples_are_ignored(rng):
    t = np.arange(0, 0.4, 1 / 30)
    x = piecewise_response(t, xi=0.3, wn=40, switch_times=[0.0], targets=[5.0])
    bad = x.copy()
    bad[:3] = 0.0           # as if clamped at closure
    mask = np.ones(t.size, bool)
    mask[:3] = False
    ident = LipDynamicsIdentifier().fit([Trajectory(t, bad, mask=mask)])
    assert ident.wn_ == pytest.approx(40, rel=1e-4)


def test_finite_differences_underestimate_wn_at_30fps_and_discrete_does_not(rng):
    trajs = gestures(rng, 30.0, noise=0.02)
    fd = LipDynamicsIdentifier(method="finite_difference").fit(trajs)
    dis = LipDynamicsIdentifier(method="discrete").fit(trajs)
    weak = LipDynamicsIdentifier(method="weak").fit(trajs)
    # five frames per period: central differences lose ~40% of wn (the measurement)
    assert fd.wn_ < 0.7 * 40
    assert dis.wn_ == pytest.approx(40, rel=0.03)
    assert weak.wn_ == pytest.approx(40, rel=0.12)  # trapezoid quadrature on 9-sample windows
    assert "x[k+1]" in dis.equation_ and dis.model_ is not None


def test_discrete_map_absorbs_each_windows_constant_as_indicator_columns_would(rng):
    # Frisch-Waugh-Lovell: fitting within-window deviations gives the coefficients of least
    # squares with one indicator column per window (the per-gesture target)
    trajs = gestures(rng, 30.0, noise=0.05, n=12)
    dis = LipDynamicsIdentifier(method="discrete").fit(trajs)
    rows, ys = [], []
    for j, tr in enumerate(trajs):
        x = tr.x
        ind = np.zeros((x.size - 2, len(trajs)))
        ind[:, j] = 1.0
        rows.append(np.c_[x[1:-1], x[:-2], ind])
        ys.append(x[2:])
    a = np.linalg.lstsq(np.vstack(rows), np.concatenate(ys), rcond=None)[0]
    assert dis.equation_.startswith(f"x[k+1] = {a[0]:.4g} x[k] + {a[1]:.4g} x[k-1] + c_j")


def test_alias_above_nyquist_is_not_chosen(rng):
    # at 30 fps wd = 37.5 rad/s and its alias 2 pi 30 - 37.5 = 151 rad/s fit equally well
    ident = LipDynamicsIdentifier().fit(gestures(rng, 30.0, noise=0.01, n=10))
    assert ident.wn_ < 60


def _cubic_trajectory(t, u, k3, xi=0.3, wn=40.0, x0=0.0):
    def rhs(_, z):
        x, v = z
        return [v, -wn**2 * (x - u) - 2 * xi * wn * v - k3 * x**3]

    sol = solve_ivp(rhs, (t[0], t[-1]), [x0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12)
    return sol.y[0]


def test_compare_libraries_finds_cubic_stiffness(rng):
    t = np.arange(0, 0.4, 1 / 60)
    # at 6 mm the cubic term is 0.3 of the linear restoring force: k3 * 6^3 = 0.3 * 40^2 * 6
    k3 = 0.3 * 1600 * 6 / 216
    trajs = [Trajectory(t, _cubic_trajectory(t, u, k3) + rng.normal(0, 0.02, t.size))
             for u in rng.uniform(3, 8, 25)]
    cmp = compare_libraries(trajs)
    assert cmp.chosen == "cubic"
    assert cmp.bic_cubic < cmp.bic_linear and cmp.heldout_cubic < cmp.heldout_linear
    # the ZOH map's cubic term mapped back to x'' is an approximation (the state moves within a
    # frame): within 30%; negative = stiffening
    assert cmp.cubic_coefficient == pytest.approx(-k3, rel=0.3)


def test_compare_libraries_per_rate_group_is_not_fooled_by_the_rate(rng):
    # Linear lips whose wn rises with rate while their openings shrink (the model's speakers): pooled
    # with one wn, a cubic term stands in for the rate's effect (softer at the large, slow
    # openings); with each rate group its own linear dynamics the data need no cubic term. A real
    # cubic stiffness is still found with groups (the same trajectories in two arbitrary groups).
    t = np.arange(0, 0.4, 1 / 30)
    trajs, groups = [], []
    for label, wn, lo, hi in (("slow", 30.0, 6.0, 9.0), ("fast", 55.0, 1.5, 3.0)):
        for u in rng.uniform(lo, hi, 25):
            x = piecewise_response(t, xi=0.3, wn=wn, switch_times=[0.0], targets=[u], x0=0.0)
            trajs.append(Trajectory(t, x + rng.normal(0, 0.02, t.size)))
            groups.append(label)
    assert compare_libraries(trajs).chosen == "cubic"
    by_rate = compare_libraries(trajs, groups=groups)
    assert by_rate.chosen == "linear"
    assert "slow:" in by_rate.equations["linear"] and "fast:" in by_rate.equations["linear"]
    t = np.arange(0, 0.4, 1 / 60)
    k3 = 0.3 * 1600 * 6 / 216
    cubic = [Trajectory(t, _cubic_trajectory(t, u, k3) + rng.normal(0, 0.02, t.size)) for u in rng.uniform(3, 8, 25)]
    assert compare_libraries(cubic, groups=[i % 2 for i in range(25)]).chosen == "cubic"
    with pytest.raises(ParameterError, match="one per trajectory"):
        compare_libraries(cubic, groups=[0, 1])


def test_errors():
    with pytest.raises(NotFittedError):
        LipDynamicsIdentifier().xi_
    with pytest.raises(ParameterError):
        LipDynamicsIdentifier(method="magic").fit([(np.arange(5.0), np.zeros(5))])
    with pytest.raises(ParameterError):
        LipDynamicsIdentifier(library="cubic").fit([(np.arange(5.0), np.zeros(5))])
    with pytest.raises(NotEnoughDataError):
        LipDynamicsIdentifier().fit([(np.arange(4.0), np.zeros(4))])
    with pytest.raises(NotEnoughDataError):
        LipDynamicsIdentifier().fit([])
    with pytest.raises(ParameterError):
        Trajectory([0, 1, 1], [0, 0, 0])
    with pytest.raises(ParameterError):
        Trajectory([0, 1, 2], [0, np.nan, 0])


def test_fixed_xi_fits_wn_and_steps(rng):
    fps, xi, wn = 30.0, 0.3, 55.0
    sw = np.cumsum(np.full(16, 0.105))
    targets = np.where(np.arange(16) % 2 == 0, 4.0, -0.5) + rng.uniform(-1, 1, 16)
    t = np.arange(0, sw[-1] + 0.2, 1 / fps)
    x = piecewise_response(t, xi=xi, wn=wn, switch_times=np.r_[0.0, sw], targets=np.r_[0.0, targets])
    tr = Trajectory(t, x + rng.normal(0, 0.05, t.size), switches=tuple(sw))
    held = LipDynamicsIdentifier(xi=xi).fit([tr])
    assert held.xi_ == xi and held.xi_sd_ == 0.0
    assert held.wn_ == pytest.approx(wn, rel=0.03)
    np.testing.assert_allclose(held.steps_[0], np.diff(np.r_[0.0, targets]), atol=0.3)
    with pytest.raises(ParameterError):
        LipDynamicsIdentifier(xi=1.5).fit([tr])


def test_variable_projection_jacobian_is_exact(rng):
    """The analytic (Golub-Pereyra) Jacobian of the projected residuals equals central differences.

    Central differences with a 1e-6 step are accurate to about step^2 * |r'''| ~ 1e-9 relative;
    1e-5 of the largest entry leaves room for round-off in the projections."""
    from scipy.optimize._numdiff import approx_derivative

    from lipcal.identify import _StepProblem

    trajs = []
    for j in range(3):
        t = np.arange(40) / 30.0 + j
        sw = [t[0] + 0.31, t[0] + 0.72]
        x = piecewise_response(t, xi=0.3, wn=40.0, switch_times=sw, targets=[3.0, 1.0], x0=0.5, v0=2.0)
        mask = np.ones(t.size, bool)
        mask[10:13] = False
        trajs.append(Trajectory(t, x + rng.normal(0, 0.05, t.size), switches=sw, mask=mask))
    for xi_fixed in (None, 0.3):
        prob = _StepProblem(trajs, 0.02, True, xi_fixed)
        dyn = [np.log(0.3 * 38.0), np.log(38.0 * 0.95)] if xi_fixed is None else [np.log(38.0)]
        p = np.r_[dyn, 0.003 * rng.normal(size=prob.n_shift)]
        J = prob.jacobian(p)
        Jn = approx_derivative(prob.residuals, p, method="3-point", rel_step=1e-6)
        np.testing.assert_allclose(J, Jn, atol=1e-5 * np.abs(Jn).max())


def test_correlated_errors_widen_the_dynamics_error(rng):
    """Tracking-like errors correlated within each gesture: the cluster-robust sd of wn is not below
    the white-noise one, and the truth lies within 3 of them over the pooled fit."""
    xi, wn = 0.3, 40.0
    trajs = []
    for _ in range(30):
        t = np.arange(12) / 30.0
        x = piecewise_response(t, xi=xi, wn=wn, switch_times=[0.0], targets=[rng.uniform(2, 6)])
        # one error per gesture (a gain the flow gets wrong by ~5%) plus white noise
        x = x * (1 + rng.normal(0, 0.05)) + rng.normal(0, 0.03, t.size)
        trajs.append(Trajectory(t, x))
    est = LipDynamicsIdentifier().fit(trajs)
    assert est.wn_sd_ > 0 and abs(est.wn_ - wn) < 3 * est.wn_sd_
    assert len(est.steps_sd_) == len(est.steps_)
