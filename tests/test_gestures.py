"""Tests of lipcal.gestures on exact second-order trajectories and on the synthesizer's animations.

Ground truth: a region driven by piecewise-constant targets moves exactly as the
superposition of the unit-step responses of lipcal.model.viscoelastic (the system is
linear), so a trajectory with known changes, targets, wn and xi is exact.
"""

import numpy as np
import pytest

from lipcal.errors import NotEnoughDataError, ParameterError
from lipcal.gestures import assign_utterances, find_gestures, fit_gestures
from lipcal.model import viscoelastic as ve

NOISE = 0.05  # mm, tracking noise of the tests (0.14 px at 0.36 mm/px)


def trajectory(t, changes, levels, *, wn, xi):
    """Exact response to targets levels[k] from changes[k-1] on (levels[0] before the first change)."""
    x = np.full_like(t, levels[0], dtype=float)
    for c, a, b in zip(changes, levels[:-1], levels[1:]):
        x += (b - a) * ve.step_response(t - c, xi=xi, wn=wn)
    return x


def v_model(s, wn, xi):
    return s / ve.contraction_time(xi=xi, wn=wn)


# ------------------------------------------------------------ isolated gestures
@pytest.mark.parametrize("fps", [30, 60])
def test_settled_gestures_recover_s_v_wn_xi(fps, rng):
    wn, xi = 30.0, 0.35
    changes = [0.3, 1.0, 1.7, 2.4]
    levels = [0.0, 6.0, 0.0, 4.0, 0.5]
    t = np.arange(0, 3.2, 1 / fps)
    x = trajectory(t, changes, levels, wn=wn, xi=xi) + rng.normal(0, NOISE, t.size)
    fit = fit_gestures(t, x, region="lower_lip")
    g = fit.gestures
    assert [h.kind for h in g] == ["opening", "closing", "opening", "closing"]
    # Each gesture settles over 0.7 s (>= 20 frames): the final value is known to
    # ~NOISE/sqrt(20) = 0.01 mm and the ringing fixes wn and xi; 5% on s and v (0.2-0.3 mm)
    # leaves room for the change time being found to a fraction of a frame.
    for h, c, a, b in zip(g, changes, levels[:-1], levels[1:]):
        assert h.onset == pytest.approx(c, abs=0.5 / fps)
        assert h.s == pytest.approx(b - a, rel=0.05)
        assert h.v == pytest.approx(v_model(b - a, wn, xi), rel=0.05)
        assert h.start_level == pytest.approx(a, abs=0.15) and h.final == pytest.approx(b, abs=0.15)
        assert h.wn == pytest.approx(wn, rel=0.05)
        assert h.xi == pytest.approx(xi, abs=0.03)
        assert not h.cut_off
        assert h.rmse < 2 * NOISE
    assert fit.wn[0] == pytest.approx(wn, rel=0.02) and fit.xi[0] == pytest.approx(xi, abs=0.02)
    assert fit.rmse == pytest.approx(NOISE, rel=0.3)
    # the peak overshoots s (first peak of eq. 5 is 31% above s at xi = 0.35) and comes near T/2
    first = g[0]
    assert first.peak - first.onset == pytest.approx(ve.period(xi=xi, wn=wn) / 2, abs=1.5 / fps)


# -------------------------------------------------------------- fast speech
@pytest.mark.parametrize("fps", [30, 60])
def test_fast_gestures_give_the_final_value_not_the_reached_peak(fps, rng):
    # 0.1 s per target (300 syllables/min, two gestures a syllable): the lip never settles;
    # the data's extrema overshoot the targets by 40-60%
    wn, xi = 40.0, 0.3
    changes = 0.3 + 0.1 * np.arange(16)
    levels = [0.0] + [5.0 if i % 2 == 0 else 0.5 for i in range(16)]
    t = np.arange(0, 2.3, 1 / fps)
    x = trajectory(t, changes, levels, wn=wn, xi=xi) + rng.normal(0, NOISE, t.size)
    fit = fit_gestures(t, x, region="lower_lip")
    inner = [g for g in fit.gestures if 0.35 < g.onset < 1.85]  # steps of 4.5 mm
    assert len(inner) == 15
    reached = []
    for g in inner:
        # 3-6 frames a gesture, continuity across 16 gestures: s to 5% (the covariance gives ~1-2%)
        assert abs(g.s) == pytest.approx(4.5, rel=0.05)
        assert abs(g.v) == pytest.approx(v_model(4.5, wn, xi), rel=0.05)
        win = (t >= g.onset) & (t <= g.offset)
        reached.append(np.max(np.abs(x[win] - g.start_level)))
    # what "peak minus start" would have said: 20% or more above s; the test can tell them apart
    assert np.mean(reached) > 1.2 * 4.5
    assert fit.wn[0] == pytest.approx(wn, rel=0.05) and fit.xi[0] == pytest.approx(xi, abs=0.03)


def test_gestures_cut_off_before_they_reach_their_target(rng):
    # 70 ms per target with a rise time of 78 ms (wn 25, xi 0.3): the lip turns back before
    # it first reaches the target, so the data never show s; 60 fps gives 4 frames a gesture
    wn, xi = 25.0, 0.3
    changes = 0.3 + 0.07 * np.arange(14)
    levels = [0.0] + [4.0 if i % 2 == 0 else 0.0 for i in range(14)]
    t = np.arange(0, 1.8, 1 / 60)
    x = trajectory(t, changes, levels, wn=wn, xi=xi) + rng.normal(0, NOISE, t.size)
    fit = fit_gestures(t, x, region="lower_lip")
    inner = [g for g in fit.gestures if 0.33 < g.onset < 1.2]
    assert len(inner) >= 10
    assert all(g.cut_off for g in inner)
    # four frames a gesture: the fit's covariance gives each step a standard error of ~5%;
    # each within three of them, and their mean (14 gestures) within 3%
    for g in inner:
        assert abs(abs(g.s) - 4.0) < 3 * g.s_sd
        assert g.s_sd < 0.1 * 4.0
    assert np.mean([abs(g.s) for g in inner]) == pytest.approx(4.0, rel=0.03)
    swing = np.ptp(x[(t > 0.5) & (t < 1.2)])
    assert swing < 0.85 * 4.0  # the data's swing falls well short of s


def test_known_damping_and_frequency_can_be_given(rng):
    wn, xi = 40.0, 0.3
    changes = 0.3 + 0.1 * np.arange(16)
    levels = [0.0] + [5.0 if i % 2 == 0 else 0.5 for i in range(16)]
    t = np.arange(0, 2.3, 1 / 30)
    x = trajectory(t, changes, levels, wn=wn, xi=xi) + rng.normal(0, NOISE, t.size)
    fit = fit_gestures(t, x, region="lower_lip", xi=xi, wn=wn)
    assert fit.wn_sd[0] == 0.0 and fit.xi_sd[0] == 0.0
    assert all(g.dynamics == "shared" and g.wn == pytest.approx(wn) for g in fit.gestures)
    inner = [g for g in fit.gestures if 0.35 < g.onset < 1.85]
    # with the dynamics known only the changes and steps are fitted: 2%
    assert all(abs(g.s) == pytest.approx(4.5, rel=0.02) for g in inner)


# ------------------------------------------------------------- missing frames
def test_missing_frames_are_bridged_and_long_gaps_split_runs(rng):
    wn, xi = 30.0, 0.35
    changes = [0.3, 1.0, 2.6, 3.3]
    levels = [0.0, 6.0, 0.0, 5.0, 0.0]
    t = np.arange(0, 4.0, 1 / 60)
    x = trajectory(t, changes, levels, wn=wn, xi=xi) + rng.normal(0, NOISE, t.size)
    x[rng.random(t.size) < 0.15] = np.nan  # 15% of frames of low confidence
    x[(t > 0.55) & (t < 0.62)] = np.nan  # a short gap (bridged)
    x[(t > 1.6) & (t < 2.2)] = np.nan  # a 0.6 s gap (splits the series)
    fit = fit_gestures(t, x, region="lower_lip")
    assert len(fit.runs) == 2
    g = fit.gestures
    assert [h.kind for h in g] == ["opening", "closing", "opening", "closing"]
    for h, a, b in zip(g, levels[:-1], levels[1:]):
        assert h.s == pytest.approx(b - a, rel=0.05)
    assert all(np.isfinite([h.s, h.v, h.wn, h.xi, h.rmse]).all() for h in g)
    # the fitted response, drawn again from the fit: the noiseless curve to within the noise, run by run
    model = fit.response(t)
    assert len(fit.states) == len(fit.runs)
    assert np.isnan(model[(t > 1.65) & (t < 2.15)]).all()          # between the runs: no model
    inside = np.isfinite(model)
    truth = trajectory(t, changes, levels, wn=wn, xi=xi)
    assert np.sqrt(np.mean((model[inside] - truth[inside]) ** 2)) < 2 * NOISE


def test_no_movement_is_an_error_with_counts(rng):
    t = np.arange(0, 2, 1 / 30)
    with pytest.raises(NotEnoughDataError, match="no gestures in 60 frames") as err:
        find_gestures(t, rng.normal(0, NOISE, t.size), region="lower_lip")
    assert err.value.found == 0
    # movements of 0.3 mm: found, but rejected as too small (the reasons are kept and counted)
    x = trajectory(t, [0.3, 1.0], [0.0, 0.3, 0.0], wn=30.0, xi=0.35) + rng.normal(0, 0.01, t.size)
    fit = fit_gestures(t, x, region="lower_lip", min_amplitude_mm=0.5)
    # each is rejected as too small or, when the fit cannot pin such a small step down, as undetermined
    assert fit.gestures == () and sum(fit.reasons().values()) == 2
    assert set(fit.reasons()) <= {"too small", "undetermined"}
    with pytest.raises(NotEnoughDataError, match=r"\(2 candidates: "):
        find_gestures(t, x, region="lower_lip")
    with pytest.raises(NotEnoughDataError, match="8 are needed"):
        find_gestures(t[:5], x[:5], region="lower_lip")


def test_bad_input():
    t = np.arange(10) / 30
    with pytest.raises(ParameterError, match="one length"):
        fit_gestures(t, np.zeros(9), region="lower_lip")
    with pytest.raises(ParameterError, match="increase"):
        fit_gestures(t[::-1], np.zeros(10), region="lower_lip")
    with pytest.raises(ParameterError, match="infinite"):
        fit_gestures(t, np.r_[np.inf, np.zeros(9)], region="lower_lip")
    with pytest.raises(ParameterError, match="contact"):
        fit_gestures(t, np.zeros(10), region="lower_lip", contact=np.zeros(10))
    with pytest.raises(ParameterError, match="xi"):
        fit_gestures(t, np.zeros(10), region="lower_lip", xi=1.5)


# ----------------------------------------------------------------- the synthesizer
@pytest.fixture(scope="session")
def animations():
    from lipcal.profile import default_profile
    from lipcal.synth import animate

    p = default_profile()
    return {rate: animate("八百标兵奔北坡，炮兵并排北边跑。", profile=p, rate=rate, fps=30.0) for rate in (190, 286)}


def _truth_steps(anim, region):
    return np.array([g.target - g.start_target for g in anim.gestures if g.region == region and g.kind == "opening"])


@pytest.mark.parametrize("rate", [190, 286])
def test_lower_lip_of_an_animation(animations, rate, rng):
    # visible lips stop at contact (bilabial closure): those frames are censored
    anim = animations[rate]
    truth = anim.regions["lower_lip"]
    x = anim.lower_lip + rng.normal(0, NOISE, anim.n_frames)
    fit = fit_gestures(anim.t, x, region="lower_lip", contact=anim.aperture <= 1e-9)
    opening = [g for g in fit.gestures if g.kind == "opening"]
    n_true = len(_truth_steps(anim, "lower_lip"))
    assert len(opening) >= n_true - 2
    # the mean opening step is what the synthesizer scales to s(R); the closure depth under
    # contact is seen only through the approach to it, so 10% (the project's goal for s and v)
    assert np.mean([g.s for g in opening]) == pytest.approx(np.mean(_truth_steps(anim, "lower_lip")), rel=0.10)
    assert np.mean([g.v for g in opening]) == pytest.approx(truth.v, rel=0.10)
    assert fit.wn[0] == pytest.approx(truth.wn, rel=0.05)
    assert fit.xi[0] == pytest.approx(truth.xi, abs=0.05)


def test_upper_lip_with_the_lower_lips_change_times(animations, rng):
    # the upper lip's steps are small (3 mm) and the lower lip pushes it at contact: alone, its
    # wn and the change times trade off; the two lips move for the same syllables, so the lower
    # lip's fitted change times are given and only (wn, xi) and the steps are fitted: 10%
    anim = animations[190]
    contact = anim.aperture <= 1e-9
    lower = fit_gestures(anim.t, anim.lower_lip + rng.normal(0, NOISE, anim.n_frames), region="lower_lip",
                         contact=contact)
    truth = anim.regions["upper_lip"]
    x = anim.upper_lip + rng.normal(0, NOISE, anim.n_frames)
    fit = fit_gestures(anim.t, x, region="upper_lip", contact=contact, changes=lower.changes)
    opening = [g for g in fit.gestures if g.kind == "opening"]
    assert len(opening) >= len(_truth_steps(anim, "upper_lip")) - 2
    assert np.mean([g.s for g in opening]) == pytest.approx(np.mean(_truth_steps(anim, "upper_lip")), rel=0.10)
    assert np.mean([g.v for g in opening]) == pytest.approx(truth.v, rel=0.10)
    assert fit.wn[0] == pytest.approx(truth.wn, rel=0.10)
    assert fit.xi[0] == pytest.approx(truth.xi, abs=0.05)


def test_fit_lips_fits_both(animations, rng):
    from lipcal.gestures import fit_lips

    anim = animations[286]
    n = anim.n_frames
    fits = fit_lips(anim.t, anim.upper_lip + rng.normal(0, NOISE, n), anim.lower_lip + rng.normal(0, NOISE, n),
                    contact_mm=3 * NOISE)
    assert set(fits) == {"upper_lip", "lower_lip"}
    np.testing.assert_array_equal(fits["upper_lip"].changes, fits["lower_lip"].changes[
        (fits["lower_lip"].changes > anim.t[0]) & (fits["lower_lip"].changes < anim.t[-1])])
    for region, fit in fits.items():
        opening = [g.s for g in fit.gestures if g.kind == "opening"]
        # 286/min at 30 fps, the hardest case: 15% on the mean opening step
        assert np.mean(opening) == pytest.approx(np.mean(_truth_steps(anim, region)), rel=0.15)


def test_fit_lips_residual_stays_at_the_noise_under_round_off_sized_changes(animations, rng):
    """286/min at 30 fps, 0.05 mm noise, and the same input with 0.001 mm more: every fit explains the
    frames to within the noise (a least-squares fit with one parameter per two or three frames can only
    be below it). Merging near-coincident changes and refitting from where the first fit stopped once
    converged far away here (residual 0.32 mm of the lower lip, 6 of 14 openings kept)."""
    from lipcal.gestures import fit_lips

    anim = animations[286]
    n = anim.n_frames
    up = anim.upper_lip + rng.normal(0, NOISE, n)
    lo = anim.lower_lip + rng.normal(0, NOISE, n)
    for seed in range(3):
        e = np.random.default_rng(seed).normal(0, 0.001, (2, n)) if seed else np.zeros((2, n))
        fits = fit_lips(anim.t, up + e[0], lo + e[1], contact_mm=3 * NOISE)
        for region, fit in fits.items():
            assert fit.rmse <= NOISE, (seed, region, fit.rmse)
            n_open = sum(g.kind == "opening" for g in fit.gestures)
            assert n_open >= len(_truth_steps(anim, region)) // 2, (seed, region, n_open)


# ---------------------------------------------------------------- utterances, scale
def test_assign_utterances():
    from lipcal.rate import Utterance

    t = np.arange(0, 4.0, 1 / 60)
    x = trajectory(t, [0.4, 1.0, 2.9, 3.4], [0.0, 5.0, 0.0, 5.0, 0.0], wn=30.0, xi=0.35)
    g = find_gestures(t, x, region="lower_lip")
    utts = [Utterance(0.5, 1.2, 3, 257.0, "audio"), Utterance(3.0, 3.5, 2, 240.0, "audio")]
    assigned = assign_utterances(g, utts)
    assert [h.utterance for h in assigned] == [0, 0, 1, 1]
    assert [h.utterance for h in assign_utterances(g, utts, margin=0.0)] == [-1, 0, -1, 1]
    with pytest.raises(ParameterError, match="margin"):
        assign_utterances(g, utts, margin=-1)


# ------------------------------------------------------------------ the fit's parts
def test_levenberg_marquardt_takes_minpacks_steps(rng):
    # MINPACK's lmder on the Cholesky factor of the normal equations: on a sum of decaying
    # exponentials (a classic nonlinear least-squares problem) the same evaluations as scipy's
    # method="lm" and the same minimum, to round-off amplified by the problem's condition
    from scipy.optimize import least_squares

    from lipcal.gestures import _levenberg_marquardt

    t = np.linspace(0.0, 3.0, 60)
    y = 2.0 * np.exp(-0.7 * t) + 1.0 * np.exp(-3.0 * t) + rng.normal(0, 0.01, t.size)

    def fun(p):
        return p[0] * np.exp(-p[2] * t) + p[1] * np.exp(-p[3] * t) - y

    def jac(p):
        e2, e3 = np.exp(-p[2] * t), np.exp(-p[3] * t)
        return np.column_stack([e2, e3, -p[0] * t * e2, -p[1] * t * e3])

    p0 = np.array([1.0, 1.0, 0.5, 2.0])
    for tol in (1e-8, 1e-5):
        ref = least_squares(fun, p0, jac=jac, method="lm", x_scale="jac", ftol=tol, xtol=tol, max_nfev=400)
        got = _levenberg_marquardt(fun, jac, p0, ftol=tol, xtol=tol, max_nfev=400)
        assert got.nfev == ref.nfev
        np.testing.assert_allclose(got.x, ref.x, rtol=1e-6)
        assert got.cost == pytest.approx(ref.cost, rel=1e-9)


def test_closed_form_jacobian_matches_differences(rng):
    # every column of the run's Jacobian (log wn, the logistic of xi, change times, amplitudes)
    # against central differences of the uncensored residuals: 1e-6 of the column's size
    from lipcal.gestures import _FullProblem, _RunProblem

    t = np.arange(0, 2.0, 1 / 30)
    changes = np.array([0.3, 0.8, 1.1, 1.6])
    x = trajectory(t, changes, [0.0, 5.0, -0.5, 4.0, 0.0], wn=35.0, xi=0.3) + rng.normal(0, NOISE, t.size)
    prob = _RunProblem(t, x, x < 0.2, t[0])
    full = _FullProblem(prob, changes.size, wn0=30.0, xi0=0.35, fix_wn=False, fix_xi=False)
    c = changes + 0.01
    beta, _ = prob.residual(38.0, 0.25, c)
    q = full.pack(38.0, 0.25, c, beta)
    J = full._evaluate(q, censor=False)[1]
    for i in range(q.size):
        h = 1e-6 * max(1.0, abs(q[i]))
        up, dn = q.copy(), q.copy()
        up[i] += h
        dn[i] -= h
        col = (full._evaluate(up, censor=False)[0] - full._evaluate(dn, censor=False)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, i], col, atol=1e-6 * np.abs(col).max() + 1e-9)


def test_a_change_before_the_run_goes_into_the_start_state():
    # the fit's model with a change before the run's start equals the response from the start
    # whose state holds that change's motion (what the gestures and the residual are computed with)
    from lipcal.gestures import _basis, _state_at_start
    from lipcal.model.response import response_with_states

    t = np.arange(0.0, 1.5, 1 / 30)
    changes = np.array([-0.12, 0.4, 0.9])
    beta = np.array([1.0, 0.3, -2.0, 4.0, -3.0, 2.5])  # u0, x0, v0, steps
    model = _basis(t, t[0], changes, 40.0, 0.3) @ beta
    x0, v0 = _state_at_start(t[0], changes, beta[3:], 40.0, 0.3, beta[1], beta[2])
    levels = np.r_[beta[0], beta[0] + np.cumsum(beta[3:])]
    resp = response_with_states(t, switch_times=np.r_[t[0], changes], targets=levels, wn=40.0, xi=0.3, x0=x0, v0=v0)
    np.testing.assert_allclose(resp.x, model, atol=1e-12)


def test_a_change_moved_past_the_runs_end_is_no_gesture():
    # A speaker drawn from the prior (the one-video bench's prior4: lower lip xi 0.46, wn 26 rad/s
    # at the slow rate), its true curves over 1-4 s of its one-video passage: the fit's last
    # lower-lip change left the run (to about 9e5 s, where no frame constrains it) and was reported
    # as a "closing" gesture at that time, in PROFILE.gestures.csv too. Every gesture reported
    # must lie inside the data.
    from lipcal.gestures import fit_lips

    anim, _ = _prior_speaker(4)
    sel = (anim.t >= 1.0) & (anim.t <= 4.0)
    t = anim.t[sel]
    fits = fit_lips(t, anim.upper_lip[sel], anim.lower_lip[sel], contact_mm=0.5)
    for r in ("upper_lip", "lower_lip"):
        onsets = [g.onset for g in (*fits[r].gestures, *fits[r].rejected)]
        assert onsets and max(onsets) <= t[-1], (r, max(onsets))


def _prior_speaker(k):
    """The one-video passage (animation, rate blocks) of the one-video bench's k-th prior speaker."""
    from lipcal.infer import sample_prior_profile
    from tools.make_sample_videos import speaker_animation

    rng = np.random.default_rng(2026)
    return speaker_animation([sample_prior_profile(rng) for _ in range(k)][-1])


def test_settled_overshoot_before_a_closing_is_found():
    # The bench's prior4 at 117 syllables/min (lower lip xi 0.46, wn 25.8 rad/s): each syllable's
    # opening overshoots, settles onto a plateau, and the closing target change comes 0.18 s after
    # the turning point. Started from the turning points alone the fit settled at wn 14 with every
    # opening "undetermined". The curves are exact but for contact clipping (censored), so the
    # dynamics and steps come back to within round-off of the truth: 2% allows for the censored
    # frames' flat directions. (The upper lip takes the lower lip's change times.)
    from lipcal.gestures import fit_lips

    anim, blocks = _prior_speaker(4)
    regions = blocks["slow"][3][0].regions
    sel = (anim.t >= 1.0) & (anim.t <= 4.0)
    fits = fit_lips(anim.t[sel], anim.upper_lip[sel], anim.lower_lip[sel], contact_mm=0.5)
    for r in ("lower_lip",):
        # an opening in the last 0.1 s (three frames) is cut off by the window's end
        true_open = [g.step for g in anim.gestures if g.region == r and g.kind == "opening"
                     and 1.0 <= g.onset < 3.9 and g.step >= 0.5]
        found = [g for g in fits[r].gestures if g.kind == "opening" and g.onset < 3.9]
        assert len(found) == len(true_open), (r, len(found), len(true_open))
        assert np.median([g.wn for g in found]) == pytest.approx(regions[r].wn, rel=0.02), r
        assert np.mean([g.s for g in found]) == pytest.approx(np.mean(true_open), rel=0.02), r



def test_stiff_lip_at_a_fast_rate_keeps_its_dynamics():
    # The bench's prior2 at 286 syllables/min (lower lip wn 54 rad/s, xi 0.28; lips in contact
    # in 60% of the frames): the target changes a rise time (40 ms) before the lip turns, and
    # from the turning points the fit read a critically damped lip of wn 17 with steps 4.5
    # times too large. Three to four frames a gesture leave a trade-off between wn and the
    # change times (docs/design/gesture-fit.md#changes-found-at-the-dynamics), so the
    # tolerance is the bench's 15%.
    from lipcal.gestures import fit_lips

    anim, blocks = _prior_speaker(2)
    _, first, _, block = blocks["fast"]
    t0, regions = first / anim.fps, block[0].regions
    sel = (anim.t >= t0) & (anim.t < t0 + 5.1)  # the block's first repetition
    fits = fit_lips(anim.t[sel], anim.upper_lip[sel], anim.lower_lip[sel], contact_mm=0.5)
    found = [g for g in fits["lower_lip"].gestures if g.kind == "opening"]
    assert len(found) >= 10
    assert np.median([g.wn for g in found]) == pytest.approx(regions["lower_lip"].wn, rel=0.15)
