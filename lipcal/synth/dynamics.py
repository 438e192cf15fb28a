r"""Lip dynamics from the speaker profile: coarticulated targets -> per-frame curves.

Each region follows the damped second-order system of the paper (eqs. 4-5)

.. math:: \ddot x + 2\xi\omega_n \dot x + \omega_n^2 x = \omega_n^2 u(t)

driven by the piecewise-constant coarticulated targets ``u``
(:mod:`lipcal.synth.coarticulation`). Between target changes the input is
constant, so the state is propagated *exactly* (the closed-form free response
of the error ``x - u``, equivalent to the zero-order-hold matrix exponential)
from event to event and sampled at the frame times: nothing depends on the frame
rate but the sampling.

**Rate dependence.** At rate ``R`` the profile gives, per lip region, the
force per mass ``F(R)/m`` and, under the speaker's strategy, the gesture
displacement ``s(R)``, speed ``v(R)`` and natural frequency ``wn(R)``
(:meth:`lipcal.profile.Profile.kinematics`; eq. 12 for keep_velocity, eq. 11
for keep_amplitude). ``upper_lip`` and ``lower_lip`` use their own
``(xi, wn(R))``. The vertical targets ``scale * rel + mm``
(:class:`lipcal.synth.visemes.RegionTargets`) get the per-region ``scale`` for
which the **mean over the utterance's labial consonant-vowel opening gestures**
(b p m f to the vowel: the gestures in which the lips themselves close and open)
of the target step (final's target minus the initial's) equals ``s(R)``. Lingual
initials take the vowel's lip shape (coarticulation), so they make no lip gesture
of their own and do not enter the mean. The scale is capped at
:data:`MAX_SCALE_OVER_A` times the scale at which a step from rest to the open
vowel ``a`` is ``s(R)``, so an utterance whose labial gestures are all small
(e.g. ``bi``) is not blown up to reach ``s(R)``; an utterance without a labial
CV gesture (e.g. 中国科大, 啊) is scaled so that a step from rest to ``a`` would
be ``s(R)``. Passages that calibrate a speaker (bilabial-rich, such as the
sample videos' 八百标兵奔北坡) stay well under the cap, and for them the mean
labial opening step is exactly ``s(R)``. So with a keep_velocity speaker the same text has smaller
gestures at 286 than at 117 syllables/min, by eq. 12's ratio, and moves with a
higher ``wn``; with keep_amplitude the gestures keep their size and ``wn`` (and
so the speed) grows.

**Width and protrusion** (a lipcal choice, the paper models neither) move with
the lower lip's ``(xi, wn(R))`` and their targets are scaled by the lower lip's
amplitude ratio ``s(R) / s_ref``, so the horizontal gestures shrink with rate
exactly as the vertical ones do.

**Bilabial closure is always reached.** A bilabial's closing target leads
its acoustic onset by the lower lip's contraction time ``T/4`` at the rate
(:mod:`lipcal.synth.coarticulation`, rule 7), so the lips meet about when the
closure starts. The raw aperture (``upper_raw + lower_raw``) is then checked,
in continuous time, over the last two thirds of every bilabial closure (up to
the release); where it is above contact (a very fast rate, a long opening
before it), that closure's compression target is deepened and the run repeated
(the system is linear, so each step is a Newton step; with the default profile
no deepening is needed at 100-320 syllables/min). Nothing depends on ``fps``
but the sampling: the targets and gestures are the same at 30 and 1000 fps.
The visible curves stop at contact: where the raw lips would overlap, each is
moved back by half the overlap, so ``upper_lip + lower_lip >= 0``;
``upper_raw``/``lower_raw`` keep the unclamped state.

**Gestures.** Every target change of every region is a
:class:`~lipcal.synth.animation.GestureTruth` with the time the target changes
(for a led bilabial closure, before its syllable's acoustic onset), the targets
before and after, its kind (vertical: ``opening`` when the target rises;
width and protrusion: ``opening`` when it moves away from rest) and the
syllable whose segment it starts (-1 for rest).

Examples
--------
>>> anim = animate("八百标兵", rate=190)
>>> anim.n_frames, round(anim.regions["lower_lip"].s, 2)
(62, 6.0)
>>> bool(anim.aperture.min() >= 0)
True
"""

from __future__ import annotations

import numpy as np

from ..checks import positive_number
from ..errors import ParameterError
from ..model.response import response_with_states
from ..model.viscoelastic import contraction_time
from . import visemes as vz
from .animation import Animation, GestureTruth, RegionTruth
from .coarticulation import coarticulate
from .text import syllabify
from .timing import n_frames, timeline

__all__ = ["animate", "second_order_response", "CLOSURE_MARGIN_MM", "REGIONS"]

REGIONS = ("upper_lip", "lower_lip", "width", "protrusion")

CLOSURE_MARGIN_MM = 0.05
"""When a closure must be deepened, the Newton step aims this far (mm) past
contact, so that clamping shows contact."""

_MAX_CLOSURE_ITER = 25


def second_order_response(t, onsets, targets, *, xi, wn, x0=0.0, v0=0.0):
    """Exact response of ``x'' + 2 xi wn x' + wn^2 x = wn^2 u`` to piecewise-constant ``u``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (s), non-decreasing.
    onsets : array_like, shape (k,)
        Times at which the target changes (s), increasing; ``targets[j]`` holds
        from ``onsets[j]`` on. Before ``onsets[0]`` the target is ``x0``.
    targets : array_like, shape (k,)
        Target values.
    xi : float
        Damping ratio in (0, 1).
    wn : float
        Natural frequency (rad/s), > 0.
    x0, v0 : float
        State at ``min(t[0], onsets[0])``.

    Returns
    -------
    ndarray, shape (n,)

    Examples
    --------
    >>> from lipcal.model.viscoelastic import step_response
    >>> x = second_order_response([0.05, 0.1], [0.0], [2.0], xi=0.35, wn=40.0)
    >>> bool(np.allclose(x, step_response([0.05, 0.1], xi=0.35, wn=40.0, final=2.0)))
    True
    """
    t = np.asarray(t, dtype=float)
    onsets = np.asarray(onsets, dtype=float)
    targets = np.asarray(targets, dtype=float)
    if onsets.shape != targets.shape or onsets.ndim != 1:
        raise ParameterError("onsets and targets must be 1-D arrays of the same length")
    if not (0 < xi < 1) or not wn > 0:
        raise ParameterError(f"need 0 < xi < 1 and wn > 0, got xi={xi}, wn={wn}")
    if np.any(np.diff(onsets) < 0) or np.any(np.diff(t) < 0):
        raise ParameterError("onsets and sample times must be non-decreasing")
    return _response(t, onsets, targets, float(xi), float(wn), float(x0), float(v0))


def _response(t, onsets, targets, xi, wn, x0, v0):
    """:func:`second_order_response` without its checks: the target is ``x0`` until ``onsets[0]``."""
    start = min(t[0] if t.size else 0.0, onsets[0] if onsets.size else 0.0)
    return response_with_states(t, switch_times=np.r_[start, onsets], targets=np.r_[x0, targets], wn=wn, xi=xi,
                                x0=x0, v0=v0).x


MAX_SCALE_OVER_A = 2.0
"""Cap of the vertical scale, in units of the scale at which rest -> ``a`` is ``s(R)``."""


def _vertical_scale(segs, lip, s_target, extra):
    """Scale of the relative targets so that the mean CV opening step is ``s_target``.

    ``extra[j]`` is added to the absolute part of segment ``j`` (deepened closures).
    """
    rel = np.array([getattr(sg.targets, f"{lip}_rel") for sg in segs])
    mm = np.array([getattr(sg.targets, f"{lip}_mm") for sg in segs]) + extra
    labial = {vz.viseme_id(c) for c in ("bilabial", "labiodental")}
    cv = [j for j in range(1, len(segs))
          if segs[j].part == "final" and segs[j - 1].part == "initial"
          and segs[j - 1].syllable == segs[j].syllable and segs[j - 1].viseme in labial]
    idx = np.array(cv, dtype=int)
    d_rel = rel[idx] - rel[idx - 1] if cv else np.zeros(0)
    d_mm = mm[idx] - mm[idx - 1] if cv else np.zeros(0)
    # Opening gestures are those whose step is positive at the chosen scale; find a fixed point.
    opening = (d_rel > 0) | ((d_rel == 0) & (d_mm > 0))
    scale = None
    for _ in range(20):
        if not np.any(opening):
            break
        a, b = d_rel[opening].mean(), d_mm[opening].mean()
        if a <= 0:
            break
        new_scale = (s_target - b) / a
        if new_scale <= 0:
            break
        new_opening = new_scale * d_rel + d_mm > 0
        scale = new_scale
        if np.array_equal(new_opening, opening):
            break
        opening = new_opening
    scale_a = s_target / getattr(vz.targets(vz.final_features("a")), f"{lip}_rel")
    if scale is None:
        # No labial CV opening gesture: a step from rest to the open vowel a would be s_target.
        scale = scale_a
    scale = min(scale, MAX_SCALE_OVER_A * scale_a)
    return scale, rel * scale + mm


CLOSURE_CHECK_FROM = 1.0 / 3.0
"""The lips must touch from this fraction of a bilabial's closure to its release."""


def _closure_checks(segs):
    """(segment index, check times) of each bilabial initial: 7 times spanning the
    last two thirds of its acoustic closure, up to the release."""
    out = []
    for j, sg in enumerate(segs):
        if sg.part == "initial" and sg.viseme == vz.viseme_id("bilabial"):
            a = sg.start + CLOSURE_CHECK_FROM * (sg.end - sg.start)
            out.append((j, np.linspace(a, sg.end, 7)))
    return out


def animate(text, *, profile=None, rate=None, fps=30.0, lead_in=0.4, lead_out=0.4):
    """Synthesize the lip curves of a Mandarin text at a speech rate.

    Parameters
    ----------
    text : str
        Chinese characters or pinyin (:func:`lipcal.synth.text.syllabify`).
    profile : lipcal.profile.Profile, optional
        Speaker profile; the bundled default when omitted.
    rate : float, optional
        Syllables per minute; the profile's reference rate when omitted.
    fps : float
        Frames per second of the curves.
    lead_in, lead_out : float
        Rest before and after the speech (s).

    Returns
    -------
    lipcal.synth.animation.Animation

    Raises
    ------
    TextError
        Text that cannot be read.
    OutOfRangeError
        A rate outside the profile's valid range.
    ParameterError
        A non-positive fps, a negative lead-in or lead-out.

    Examples
    --------
    >>> a117 = animate("八百标兵", rate=117)
    >>> a286 = animate("八百标兵", rate=286)
    >>> a286.duration < a117.duration
    True
    >>> a286.regions["lower_lip"].s < a117.regions["lower_lip"].s   # keep_velocity
    True
    """
    from ..profile import Profile, default_profile

    if profile is None:
        profile = default_profile()
    elif not isinstance(profile, Profile):
        raise ParameterError(f"profile must be a lipcal.profile.Profile (load_profile(path)), "
                             f"got {type(profile).__name__}")
    rate = profile.reference_rate if rate is None else positive_number("rate (syllables/min)", rate)
    fps = positive_number("fps", fps)
    if fps > 10000:
        raise ParameterError(f"fps must be at most 10000, got {fps:g}")
    lead_in = positive_number("lead_in (s)", lead_in, allow_zero=True)
    lead_out = positive_number("lead_out (s)", lead_out, allow_zero=True)
    units = syllabify(text)
    kin = {name: profile.kinematics(name, rate) for name in ("upper_lip", "lower_lip")}
    tl = timeline(units, rate=rate, lead_in=lead_in, lead_out=lead_out)
    lead = contraction_time(xi=kin["lower_lip"].xi, wn=kin["lower_lip"].wn)
    segs = coarticulate(tl, closure_lead=lead)
    return _animate(text, profile, rate, fps, tl, segs, kin)


def _animate(text, profile, rate, fps, tl, segs, kin):
    n = n_frames(tl.duration, fps)
    t = np.arange(n) / fps
    onsets = np.array([sg.target_onset for sg in segs])
    dyn = {
        "upper_lip": (kin["upper_lip"].xi, kin["upper_lip"].wn),
        "lower_lip": (kin["lower_lip"].xi, kin["lower_lip"].wn),
    }
    dyn["width"] = dyn["protrusion"] = dyn["lower_lip"]
    h_ratio = kin["lower_lip"].s / profile.region("lower_lip").s_ref.mean

    checks = _closure_checks(segs)
    check_t = np.sort(np.concatenate([c for _, c in checks])) if checks else np.zeros(0)
    extra = np.zeros(len(segs))  # deepened compression (mm, per lip) of each segment
    for _ in range(_MAX_CLOSURE_ITER):
        _, up_t = _vertical_scale(segs, "upper", kin["upper_lip"].s, -extra)
        _, lo_t = _vertical_scale(segs, "lower", kin["lower_lip"].s, -extra)
        ap = (_response(check_t, onsets, up_t, *dyn["upper_lip"], 0.0, 0.0)
              + _response(check_t, onsets, lo_t, *dyn["lower_lip"], 0.0, 0.0))
        unclosed = []
        for j, times in checks:
            vals = ap[np.searchsorted(check_t, times)]
            k = int(np.argmax(vals))
            if vals[k] > 0.0:
                unclosed.append((j, times[k], vals[k]))
        if not unclosed:
            break
        for j, tk, apk in unclosed:
            # The aperture at tk falls by h_u + h_l per mm of extra compression (per lip), h the
            # unit-step responses since the closure's target onset: a Newton step past the margin.
            tau = np.array([tk - onsets[j]])
            h = (_response(tau, np.zeros(1), np.ones(1), *dyn["upper_lip"], 0.0, 0.0)[0]
                 + _response(tau, np.zeros(1), np.ones(1), *dyn["lower_lip"], 0.0, 0.0)[0])
            extra[j] += (apk + CLOSURE_MARGIN_MM) / max(h, 0.2)
    else:  # pragma: no cover - the Newton steps converge in a few iterations
        raise ParameterError("could not reach bilabial closure; lower the rate")
    up = _response(t, onsets, up_t, *dyn["upper_lip"], 0.0, 0.0)
    lo = _response(t, onsets, lo_t, *dyn["lower_lip"], 0.0, 0.0)

    targets = {"upper_lip": up_t, "lower_lip": lo_t,
               "width": np.array([sg.targets.width_mm for sg in segs]) * h_ratio,
               "protrusion": np.array([sg.targets.protrusion_mm for sg in segs]) * h_ratio}
    width = _response(t, onsets, targets["width"], *dyn["width"], 0.0, 0.0)
    prot = _response(t, onsets, targets["protrusion"], *dyn["protrusion"], 0.0, 0.0)

    overlap = np.minimum(up + lo, 0.0)
    up_vis = up - 0.5 * overlap
    lo_vis = np.where(overlap < 0, -up_vis, lo)  # exactly upper + lower = 0 at contact

    gestures = []
    for j in range(1, len(segs)):
        for name in REGIONS:
            a, b = float(targets[name][j - 1]), float(targets[name][j])
            if abs(b - a) <= 1e-12:
                continue
            if name in ("upper_lip", "lower_lip"):
                kind = "opening" if b > a else "closing"
            else:
                kind = "opening" if abs(b) > abs(a) else "closing"
            gestures.append(GestureTruth(region=name, onset=float(onsets[j]), start_target=a,
                                         target=b, kind=kind, syllable=int(segs[j].syllable)))
    starts = np.array([sg.start for sg in segs])  # acoustic segments: the viseme shown
    seg_index = np.searchsorted(starts, t, side="right") - 1
    viseme = np.array([segs[k].viseme for k in seg_index], dtype=np.int64)
    regions = {name: RegionTruth(xi=float(k.xi), wn=float(k.wn), s=float(k.s), v=float(k.v),
                                 force_per_mass=float(k.force_per_mass)) for name, k in kin.items()}
    for arr in (up_vis, lo_vis, width, prot, up, lo):
        if not np.all(np.isfinite(arr)):  # pragma: no cover - closed-form propagation is finite
            raise ParameterError("the dynamics produced a non-finite value; check the profile")
    return Animation(fps=fps, t=t, upper_lip=up_vis, lower_lip=lo_vis, width=width, protrusion=prot,
                     upper_raw=up, lower_raw=lo, viseme=viseme, rate=float(rate), text=text,
                     syllables=tl.syllables, gestures=tuple(gestures), regions=regions)


