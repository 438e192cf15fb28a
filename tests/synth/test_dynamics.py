"""Lip dynamics: exact second-order response, closure, shapes, and the model's rate dependence."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lipcal.errors import OutOfRangeError, ParameterError, TextError
from lipcal.model import viscoelastic as ve
from lipcal.profile import Profile, default_profile
from lipcal.synth import animate
from lipcal.synth import dynamics as dyn
from lipcal.synth import visemes as vz
from lipcal.synth.dynamics import second_order_response

PASSAGE = "八百标兵奔北坡，炮兵并排北边跑。"
RATES = (117.0, 190.0, 286.0)


def _profile(label, share):
    d = default_profile().to_dict()
    d["strategy"]["label"] = label
    d["strategy"]["speed_share"] = {"mean": share, "sd": 0.0, "ci95": [share, share]}
    return Profile.from_dict(d)


@pytest.fixture(scope="session")
def keep_velocity():
    return default_profile()


@pytest.fixture(scope="session")
def keep_amplitude():
    return _profile("keep_amplitude", 0.0)


def _cv_opening(anim, region):
    """The labial CV opening gestures of a region: target changes at the end of a b p m f initial."""
    ends = {s.initial_end for s in anim.syllables
            if s.initial_end > s.start and vz.initial_class(s.initial) in ("bilabial", "labiodental")}
    return [g for g in anim.gestures
            if g.region == region and g.kind == "opening" and any(abs(g.onset - e) < 1e-9 for e in ends)]


def _identify(anim, region):
    """Read wn, xi and each segment's target off the raw trajectory alone.

    Central differences give x' and x''; samples next to a target change are
    dropped; least squares of x'' = -a1 x' - a0 x + b_k (one b per constant-target
    stretch, whose boundaries are the gestures' onsets) gives wn = sqrt(a0),
    xi = a1 / (2 wn) and the targets u_k = b_k / a0 (the inverse dynamics).
    """
    x = anim.upper_raw if region == "upper_lip" else anim.lower_raw
    h = 1.0 / anim.fps
    onsets = np.array(sorted({g.onset for g in anim.gestures if g.region == region}))
    tc = anim.t[1:-1]
    xd = (x[2:] - x[:-2]) / (2 * h)
    xdd = (x[2:] - 2 * x[1:-1] + x[:-2]) / h**2
    seg = np.searchsorted(onsets, tc, side="right")
    keep = np.min(np.abs(tc[:, None] - onsets[None, :]), axis=1) > 1.5 * h
    a = np.zeros((int(keep.sum()), 2 + onsets.size + 1))
    a[:, 0], a[:, 1] = -xd[keep], -x[1:-1][keep]
    a[np.arange(a.shape[0]), 2 + seg[keep]] = 1.0
    coef, *_ = np.linalg.lstsq(a, xdd[keep], rcond=None)
    wn = float(np.sqrt(coef[1]))
    u = coef[2:] / coef[1]              # u[0] before the first onset, u[k] from onsets[k - 1] on
    index = {o: k + 1 for k, o in enumerate(onsets)}
    steps = np.array([u[index[g.onset]] - u[index[g.onset] - 1] for g in _cv_opening(anim, region)])
    return wn, float(coef[0] / (2 * wn)), steps


# ------------------------------------------------------------ exact response
def test_single_step_is_eq5_step_response():
    t = np.linspace(0, 0.5, 101)
    x = second_order_response(t, [0.1], [3.0], xi=0.35, wn=40.0)
    np.testing.assert_allclose(x, ve.step_response(t - 0.1, xi=0.35, wn=40.0, final=3.0), atol=1e-12)


def test_piecewise_input_is_the_superposition_of_steps(rng):
    # linearity: the response to steps of size d_k at o_k is the sum of shifted step responses
    onsets = np.sort(rng.uniform(0, 0.4, 6))
    targets = rng.normal(0, 3, 6)
    t = np.sort(rng.uniform(0, 0.6, 200))
    x = second_order_response(t, onsets, targets, xi=0.4, wn=30.0)
    steps = np.diff(np.concatenate([[0.0], targets]))
    ref = sum(ve.step_response(t - o, xi=0.4, wn=30.0, final=d) for o, d in zip(onsets, steps))
    np.testing.assert_allclose(x, ref, atol=1e-10)


def test_response_rejects_bad_parameters():
    with pytest.raises(ParameterError):
        second_order_response([0.0], [0.0], [1.0], xi=1.2, wn=10.0)
    with pytest.raises(ParameterError):
        second_order_response([0.0], [0.2, 0.1], [1.0, 2.0], xi=0.3, wn=10.0)


# --------------------------------------------------------------- the shapes
@pytest.mark.parametrize("rate", RATES)
def test_bilabials_close_the_lips(rate):
    # every frame in the last two thirds of a b/p/m closure shows touching lips: visible aperture
    # below 0.01 mm (the curves clamp at contact, so a closed frame reads exactly 0)
    for text in (PASSAGE, "大把妈爸怕", "阿妈拿瓶啤酒"):
        anim = animate(text, rate=rate, fps=30.0)
        checked = 0
        for s in anim.syllables:
            if vz.initial_class(s.initial) != "bilabial":
                continue
            dur = s.initial_end - s.start
            frames = np.flatnonzero((anim.t >= s.start + dur / 3) & (anim.t < s.initial_end))
            assert frames.size >= 1        # 2/3 of a 63 ms closure at 286 is longer than a frame
            assert np.all(anim.aperture[frames] < 0.01), (text, rate, s.text)
            checked += 1
        assert checked >= 3


def test_vowels_open_the_lips_between_closures():
    anim = animate("ba1 ba1 ba1", rate=190)
    for s in anim.syllables:
        mid = (anim.t >= s.initial_end) & (anim.t < s.end)
        assert anim.aperture[mid].max() > 5.0      # mm: a's step is s(190) = 6 mm for the lower lip


def _final_frame(anim, k):
    s = anim.syllables[k]
    return int(np.ceil(s.end * anim.fps)) - 1        # last frame of the final


@pytest.mark.parametrize("rate", RATES)
def test_rounded_finals_narrow_the_mouth(rate):
    anim = animate("da1 du1 da1 duo1 da1 lv4 da1 di1", rate=rate)
    width = {k: anim.width[_final_frame(anim, k)] for k in range(8)}
    for rounded in (1, 3, 5):           # u, o (uo), ü
        assert width[rounded] < -2.0    # mm narrower than rest (targets -8 to -10 mm x s ratio)
        assert width[rounded] < width[0] and width[rounded] < width[7]


@pytest.mark.parametrize("rate", RATES)
def test_open_finals_open_more_than_i(rate):
    anim = animate("ba1 bi1", rate=rate)
    peak = [anim.aperture[(anim.t >= s.initial_end) & (anim.t < s.end)].max() for s in anim.syllables]
    assert peak[0] > 2.0 * peak[1]


def test_visible_lips_clamped_and_raw_kept():
    anim = animate(PASSAGE, rate=190)
    assert np.all(anim.aperture >= 0.0)
    raw = anim.upper_raw + anim.lower_raw
    assert raw.min() < -0.5                            # compression at closures
    free = raw >= 0
    np.testing.assert_array_equal(anim.upper_lip[free], anim.upper_raw[free])
    np.testing.assert_array_equal(anim.lower_lip[free], anim.lower_raw[free])
    touching = ~free
    np.testing.assert_allclose((anim.upper_lip - anim.upper_raw)[touching],
                               (anim.lower_lip - anim.lower_raw)[touching])   # half the overlap each


# ------------------------------------------------------------ rate and model
@pytest.mark.parametrize("rate", RATES)
def test_mean_cv_step_is_s_and_regions_are_the_profile(rate, keep_velocity):
    anim = animate(PASSAGE, rate=rate, profile=keep_velocity)
    for region in ("upper_lip", "lower_lip"):
        k = keep_velocity.kinematics(region, rate)
        steps = [g.step for g in _cv_opening(anim, region)]
        assert len(steps) == 14
        assert np.mean(steps) == pytest.approx(k.s, rel=1e-12)
        r = anim.regions[region]
        assert (r.xi, r.wn, r.s, r.v, r.force_per_mass) == (k.xi, k.wn, k.s, k.v, k.force_per_mass)


@pytest.fixture(scope="session")
def fine(keep_velocity, keep_amplitude):
    """The passage at 117 and 286 for both strategies, sampled at 1000 fps for differentiation."""
    return {(name, r): animate(PASSAGE, rate=r, fps=1000.0, profile=p)
            for name, p in (("kv", keep_velocity), ("ka", keep_amplitude)) for r in (117.0, 286.0)}


def _eq12_s(profile, region, rate):
    reg = profile.region(region)
    return ve.displacement_from_speed(reg.v_ref.mean, force_per_mass=reg.force(rate), xi=reg.xi.mean,
                                      alpha=profile.alpha, nonlinear_unit_mm=profile.nonlinear_unit_mm)


def _eq11_v(profile, region, rate):
    reg = profile.region(region)
    return ve.speed_from_displacement(reg.s_ref.mean, force_per_mass=reg.force(rate), xi=reg.xi.mean,
                                      alpha=profile.alpha, nonlinear_unit_mm=profile.nonlinear_unit_mm)


@pytest.mark.parametrize("region", ["upper_lip", "lower_lip"])
def test_keep_velocity_amplitude_ratio_is_eq12s(region, fine, keep_velocity):
    # Eq. 12 at the same speed v_ref and the forces a(286), a(117) predicts the amplitude ratio.
    predicted = _eq12_s(keep_velocity, region, 286.0) / _eq12_s(keep_velocity, region, 117.0)
    assert predicted < 0.8            # the effect is large, so 5% tells it apart
    slow, fast = fine[("kv", 117.0)], fine[("kv", 286.0)]
    # From the gestures: exact by construction of the scaling (rounding only).
    g = np.mean([x.step for x in _cv_opening(fast, region)]) / np.mean([x.step for x in _cv_opening(slow, region)])
    assert g == pytest.approx(predicted, rel=1e-9)
    # From the trajectory alone (inverse dynamics): central differences at 1 ms err by about
    # (wn h)^2 / 12 < 2e-4 of x'' for wn <= 45 rad/s, so the 5% holds with a wide margin.
    wn_s, xi_s, steps_s = _identify(slow, region)
    wn_f, xi_f, steps_f = _identify(fast, region)
    assert steps_f.mean() / steps_s.mean() == pytest.approx(predicted, rel=0.05)
    assert wn_s == pytest.approx(slow.regions[region].wn, rel=0.01)
    assert wn_f == pytest.approx(fast.regions[region].wn, rel=0.01)
    assert xi_f == pytest.approx(keep_velocity.region(region).xi.mean, rel=0.01)
    # and the mean speed s / (T/4) stays v_ref (keep_velocity), within the same 5%
    v = [st.mean() * 2 * w * np.sqrt(1 - xi**2) / np.pi for st, w, xi in
         ((steps_s, wn_s, xi_s), (steps_f, wn_f, xi_f))]
    assert v[1] / v[0] == pytest.approx(1.0, rel=0.05)


@pytest.mark.parametrize("region", ["upper_lip", "lower_lip"])
def test_keep_amplitude_amplitudes_match_and_speeds_scale(region, fine, keep_amplitude):
    slow, fast = fine[("ka", 117.0)], fine[("ka", 286.0)]
    s_ref = keep_amplitude.region(region).s_ref.mean
    for anim in (slow, fast):
        assert np.mean([x.step for x in _cv_opening(anim, region)]) == pytest.approx(s_ref, rel=1e-9)
    wn_s, xi_s, steps_s = _identify(slow, region)
    wn_f, xi_f, steps_f = _identify(fast, region)
    # same tolerance argument as for keep_velocity: the inverse dynamics is good to ~1e-4
    assert steps_f.mean() / steps_s.mean() == pytest.approx(1.0, rel=0.05)
    predicted = _eq11_v(keep_amplitude, region, 286.0) / _eq11_v(keep_amplitude, region, 117.0)
    assert predicted > 1.2
    v = [st.mean() * 2 * w * np.sqrt(1 - xi**2) / np.pi for st, w, xi in
         ((steps_s, wn_s, xi_s), (steps_f, wn_f, xi_f))]
    assert v[1] / v[0] == pytest.approx(predicted, rel=0.05)


def test_mixed_strategy_lies_between():
    mixed = _profile("mixed", 0.5)
    ratio = {}
    for name, p in (("kv", default_profile()), ("mixed", mixed), ("ka", _profile("keep_amplitude", 0.0))):
        a = [np.mean([g.step for g in _cv_opening(animate("八百标兵", rate=r, profile=p), "lower_lip")])
             for r in (117.0, 286.0)]
        ratio[name] = a[1] / a[0]
    assert ratio["kv"] < ratio["mixed"] < ratio["ka"] == pytest.approx(1.0)


def test_width_and_protrusion_use_the_lower_lips_dynamics():
    anim = animate("wu3 a1", rate=190, fps=1000.0)
    gw = [g for g in anim.gestures if g.region == "width"]
    assert gw and all(g.syllable in (0, 1, -1) for g in gw)
    k = default_profile().kinematics("lower_lip", 190)
    onsets = [g.onset for g in gw]
    targets = [g.target for g in gw]
    ref = second_order_response(anim.t, onsets, targets, xi=k.xi, wn=k.wn)
    np.testing.assert_allclose(anim.width, ref, atol=1e-9)


def test_targets_do_not_depend_on_fps():
    a, b = animate(PASSAGE, rate=286, fps=30.0), animate(PASSAGE, rate=286, fps=240.0)
    assert a.gestures == b.gestures
    np.testing.assert_allclose(a.lower_raw, b.lower_raw[::8], atol=1e-12)


def test_gesture_records():
    anim = animate("八百", rate=190)
    assert {g.region for g in anim.gestures} >= {"upper_lip", "lower_lip", "width"}
    for g in anim.gestures:
        assert g.kind in ("opening", "closing") and g.step > 0
        if g.region in ("upper_lip", "lower_lip"):
            assert (g.kind == "opening") == (g.target > g.start_target)
    lower = [g for g in anim.gestures if g.region == "lower_lip"]
    assert [g.kind for g in lower] == ["closing", "opening", "closing", "opening", "closing"]
    # the second closure leads its syllable's acoustic onset by T/4 of the lower lip
    lead = ve.contraction_time(xi=anim.regions["lower_lip"].xi, wn=anim.regions["lower_lip"].wn)
    assert lower[2].onset == pytest.approx(anim.syllables[1].start - lead)
    assert lower[2].syllable == 1


def test_visemes_per_frame():
    anim = animate("八百", rate=190)
    names = [vz.viseme_name(int(v)) for v in anim.viseme]
    assert names[0] == "sil" and names[-1] == "sil"
    assert "bilabial" in names and "final:a" in names and "final:ai" in names
    f = int(np.ceil(anim.syllables[0].start * anim.fps))
    assert names[f] == "bilabial"


def test_determinism():
    a, b = animate(PASSAGE, rate=190), animate(PASSAGE, rate=190)
    for name in ("t", "upper_lip", "lower_lip", "width", "protrusion", "upper_raw", "lower_raw", "viseme"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    assert a.gestures == b.gestures and a.syllables == b.syllables


def test_defaults_and_errors():
    anim = animate("八百")
    assert anim.rate == default_profile().reference_rate and anim.fps == 30.0
    with pytest.raises(OutOfRangeError):
        animate("八百", rate=400)
    with pytest.raises(OutOfRangeError):
        animate("八百", rate=50)
    for kwargs in (dict(fps=0), dict(fps=float("nan")), dict(lead_in=-0.1), dict(rate="fast"),
                   dict(profile={"format": "x"})):
        with pytest.raises(ParameterError):
            animate("八百", **kwargs)
    with pytest.raises(TextError):
        animate("")


def test_utterance_without_cv_gesture_scales_to_the_open_vowel():
    # 啊: the step from rest to a is s(R); 嗯 (syllabic n) then opens far less than a
    s = default_profile().kinematics("lower_lip", 190).s
    a, n = animate("啊", rate=190), animate("嗯", rate=190)
    assert [g.step for g in a.gestures if g.region == "lower_lip"] == pytest.approx([s, s], rel=1e-12)
    assert n.lower_lip.max() < 0.3 * a.lower_lip.max()


_SYLLABLES = ["ba1", "pa4", "ma3", "fa1", "da2", "ta1", "na4", "la1", "ga1", "ka3", "ha1", "ji1", "qi2", "xi1",
              "zhi1", "chi1", "shi4", "ri4", "zi3", "ci2", "si4", "a1", "o2", "e4", "yi1", "wu3", "yu2", "er4",
              "bu4", "mei2", "biao1", "zhuang4", "xiong2", "lve4", "n2", "m2"]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from(_SYLLABLES + [",", "."]), min_size=1, max_size=10),
       st.floats(100.0, 320.0))
def test_any_utterance_in_range_is_finite_closed_and_scaled(pieces, rate):
    text = " ".join(pieces)
    try:
        anim = animate(text, rate=rate)
    except TextError:
        assert all(p in ",." for p in pieces)      # only punctuation
        return
    for arr in (anim.upper_lip, anim.lower_lip, anim.width, anim.protrusion, anim.upper_raw, anim.lower_raw):
        assert np.all(np.isfinite(arr))
    assert anim.aperture.min() >= 0.0
    steps = [g.step for g in _cv_opening(anim, "lower_lip")]
    if steps:
        # The mean labial opening is s(R), unless the scale hit its cap (small labial openings
        # only): then it is smaller, never larger.
        s = anim.regions["lower_lip"].s
        assert np.mean(steps) == pytest.approx(s, rel=1e-9) or np.mean(steps) < s
    # However small the utterance's labial openings, no target exceeds the cap's bound:
    # MAX_SCALE_OVER_A times an a-opening (plus overshoot, which is below 100%).
    a_open = anim.regions["lower_lip"].s * dyn.MAX_SCALE_OVER_A
    assert anim.lower_lip.max() < 2 * a_open
    for s in anim.syllables:
        if vz.initial_class(s.initial) == "bilabial":
            dur = s.initial_end - s.start
            frames = (anim.t >= s.start + dur / 3) & (anim.t < s.initial_end)
            assert np.all(anim.aperture[frames] < 0.01)


@pytest.mark.parametrize("text", ["ji", "song", "bi", "中国科大"])
def test_small_or_lingual_utterances_are_not_blown_up(text):
    # Regression: normalising the mean CV step of an utterance whose lip gestures are all small
    # (ji, song, bi) or lingual (中国科大, where the lips follow the vowels) to s(R) once gave
    # 50-136 mm lip displacements. The scale is capped at twice the a-opening's, so nothing opens
    # more than 2 s(R) plus the underdamped overshoot (< 100%): 4 s(R) bounds it with room.
    anim = animate(text, rate=190)
    for region in ("upper_lip", "lower_lip"):
        s = anim.regions[region].s
        assert getattr(anim, region).max() < 4 * s
    # 中国科大 has no labial CV gesture: scaled so that rest -> a is s(R); its da opens to about that.
    if text == "中国科大":
        s = anim.regions["lower_lip"].s
        assert anim.lower_lip.max() == pytest.approx(s, rel=0.35)
