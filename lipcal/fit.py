"""The ``lipcal fit`` pipeline: video -> tracks -> rate -> gestures -> identification -> posterior -> profile.

Stages, each its own module:

1. :func:`lipcal.track.track_video`: the six lip points, head-compensated lip
   displacements in pixels;
2. :func:`lipcal.rate.measure_rate`: utterances and their rates (from the audio,
   or the transcript aligned to it);
3. pixels to millimetres (:func:`lipcal.gestures.pixel_scale`: given, or from the
   rest mouth width), then :func:`lipcal.gestures.fit_lips` (the lower lip, then
   the upper lip with the lower lip's change times), frames where the lips touch
   censored; gestures assigned to utterances;
4. utterances grouped by rate (a new group where the rate jumps by more than
   12%); the gestures' onsets are the target switch times of the trajectories
   (runs of frames inside the group's utterances, contact frames masked);
   per group and region :class:`lipcal.identify.LipDynamicsIdentifier`
   (pooled step-response least squares, switch times refined) gives ``xi``;
   the damping ratio does not change with rate (the model), so it is pooled
   over the groups and held while each group is fitted again for ``wn`` and
   the target steps (at 30 fps and fast rates the frames alone cannot separate
   ``xi`` from the step sizes, see :func:`lipcal.gestures.fit_gestures`, Notes).
   The opening steps are the gestures' ``s``, ``v = s / (T/4)``;
   :func:`lipcal.identify.compare_libraries` asks whether a cubic stiffness
   is needed;
5. :func:`lipcal.infer.infer` on the opening gestures' ``(s, v)`` per group and
   the identified ``xi``;
6. a :class:`lipcal.profile.Profile`, validated, with diagnostics and provenance.

:func:`fit_trajectories` starts at stage 4 with trajectories (the synthesizer's
curves, tracks from elsewhere), :func:`fit_from_gestures` with gestures already
measured (their ``s`` and ``v`` as given), :func:`fit_observations` with per-rate
summaries; :func:`fit_videos` runs everything.

The same inputs and seed give the same profile (except ``provenance.created``).

Examples
--------
>>> from lipcal.profile import default_profile
>>> from lipcal.infer import observations_from_profile
>>> res = fit_observations(observations_from_profile(default_profile(), [190.0], n=20), seed=0)
>>> res.profile.strategy.label, res.profile.region("lower_lip").force_block["model"]
('undetermined', 'constant')
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import viscoelastic as ve
from .errors import LipcalError, NotEnoughDataError, ParameterError, ProfileError
from .force import force_from_dict
from .profile import REGIONS, Estimate, Profile, default_profile, provenance
from .textfile import read_text

__all__ = ["MIN_GESTURES", "RATE_JUMP", "TRACKING_GAIN_SD", "RATE_OFFSET_SD", "XI_SPREAD_FLOOR", "SPEED_SD", "SCALE_SD_MOUTH_WIDTH", "EDGE_SD_SYLLABLES", "RateGroup", "FitResult", "group_utterances", "utterance_groups", "group_gestures", "available_cores",
           "fit_observations", "fit_from_gestures", "fit_trajectories", "fit_videos"]

MIN_GESTURES = 5
"""Fewest opening gestures per region in a rate group for it to enter the fit."""

RATE_JUMP = 1.12
"""A rate more than 12% above the previous utterance's starts a new rate group."""

TRACKING_GAIN_SD = 0.05
"""Sd of the tracker's amplitude gain (log), a systematic error of every displacement.

The optical flow follows the outer lip's texture, not the lip's midpoint: on the
synthetic samples the tracked displacement of the open upper lip is 0.95-1.02 times
the true one (the lower lip's 1.00-1.01; regression of the tracking error on the
true displacement), and the gesture steps, which are read relative to the closed
lips, inherit it. How the gain varies between faces, lighting and tracker versions
is not known better; 5% is the stated prior (:func:`lipcal.infer.infer`, gain_sd)."""

RATE_OFFSET_SD = 0.05
"""Sd (log) of the step estimate's systematic error at one rate, independent between rates.

At each rate lip contact hides a different share of each gesture, and the steps come
from the pooled identification or (fast rates) from the gesture-by-gesture fits: on
exact synthetic trajectories (no tracking error, ``python tools/bench_gestures.py``)
the gesture fits' mean step is off by -4% to +11% depending on rate and region, and
on the sample videos the two estimators differ by about 5-10% at neighbouring rates.
Stated prior of :func:`lipcal.infer.infer`'s ``offset_sd``."""

XI_SPREAD_FLOOR = 0.01
"""Least spread of the damping ratio identified at one rate beyond its standard error.

The tracker's errors differ from utterance to utterance: on the fast sample the
upper lip's xi, fitted utterance by utterance, spreads over 0.284-0.300, more than
the fits' standard errors; three rates are too few to estimate that spread
(:func:`lipcal.infer.infer`'s ``xi_spread_floor``)."""

SPEED_SD = 0.006
"""Sd (log) of the speeds' systematic error at one rate, so of ``v / s`` and ``wn`` there.

``v = s / (T/4)`` takes the period from the gesture fits' dynamics, and at 30 fps
(3-8 frames a period) those are off by about 1% at a rate in a way more gestures do
not shrink. Over five renderings of the sample videos (the bundled ones and four
other seeds of ``tools/make_sample_videos.py``, fitted with the true scale) the 30
per-rate ``wn`` (5 renderings, 3 rates, 2 lips) were off by 0.92% (sd of the log
error, mean +0.1%), their stated sd was 0.70% on average, and 6 of the 30 lay outside
their 95% intervals (8 of all 145 intervals, every one a ``wn``); 0.6% added in
quadrature makes the errors' root mean square one stated sd. Stated prior of
:func:`lipcal.infer.infer`'s ``speed_sd``, independent between rates and regions."""

SCALE_SD_MOUTH_WIDTH = 0.07
"""Relative sd of a pixel scale from an assumed mouth width (3-4 mm over 52 mm; :mod:`lipcal.gestures`)."""

EDGE_SD_SYLLABLES = 0.15
"""Sd (in mean syllable durations) of where an utterance's acoustic edge lies against its syllables.

The audio sees a syllable from its first sound: a stop initial's closure is
silent (a Mandarin initial takes a quarter to a third of a syllable), so the
acoustic start can be late by 0 to about 0.3 syllables (rms 0.17 if uniform), and a
final's fading end early by less. Every utterance of the same text shares the error,
so it does not average out over utterances."""

_LABELS = {1: ("single",), 2: ("slow", "fast"), 3: ("slow", "habitual", "fast")}


@dataclass(frozen=True)
class RateGroup:
    """Utterances read at one rate, and what their gestures measured.

    Attributes
    ----------
    label : str
        ``slow``, ``habitual``, ``fast`` (or ``rate1``...).
    utterances : tuple of (int, Utterance)
        ``(video index, utterance)``.
    rate : Estimate
        Syllables/min over the group (total syllables over total duration).
    start, end : float
        First start and last end (s, in each video's own time).
    syllables : int
    gestures : dict of str to tuple of Gesture
        Accepted opening gestures per region.
    """

    label: str
    utterances: tuple
    rate: Estimate
    start: float
    end: float
    syllables: int
    gestures: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FitResult:
    """Everything ``lipcal fit`` found; :attr:`profile` is the answer.

    Attributes
    ----------
    profile : Profile
    posterior : lipcal.infer.Posterior
    groups : tuple of RateGroup
    observations : tuple of lipcal.infer.Observation
    identification : dict
        ``identification[(group label, region)]`` = fitted
        :class:`~lipcal.identify.LipDynamicsIdentifier` (video or trajectories only).
    sindy : dict
        ``sindy[region]`` = discrete SINDy fit of the pooled trajectories (equation text).
    libraries : dict
        ``libraries[region]`` = :class:`~lipcal.identify.LibraryComparison`.
    trajectories : dict
        ``trajectories[(group label, region)]`` = list of Trajectory used.
    gesture_fits : tuple
        Per video: ``{region: GestureFit}`` of the final pass.
    tracks : tuple
        Per video: :class:`~lipcal.track.Tracks` (video only).
    rejected : dict
        Per region: counts of rejected gestures by reason.
    warnings : tuple of str
    timings : dict of str to float
        Wall time per stage (s). With several worker processes (``fit_videos``'s
        ``jobs``) ``track``, ``rate`` and ``gestures`` are summed over the
        workers, and ``videos`` is the elapsed time of those three stages together.
        With the torch backend ``track`` is the videos' shared tracking in this process.
    cpu_timings : dict of str to float
        CPU time per stage (s), summed over the processes that ran it.
    """

    profile: Profile
    posterior: object
    groups: tuple
    observations: tuple
    identification: dict = field(default_factory=dict)
    sindy: dict = field(default_factory=dict)
    libraries: dict = field(default_factory=dict)
    trajectories: dict = field(default_factory=dict)
    gesture_fits: tuple = ()
    tracks: tuple = ()
    rejected: dict = field(default_factory=dict)
    warnings: tuple = ()
    timings: dict = field(default_factory=dict)
    cpu_timings: dict = field(default_factory=dict)


# ------------------------------------------------------------- grouping
def _group_rate(utts, fps=30.0):
    syl = sum(u.syllables for _, u in utts)
    dur = sum(u.end - u.start for _, u in utts)
    rate = 60.0 * syl / dur
    rates = np.array([u.rate for _, u in utts])
    # spread between utterances, or (one utterance) a frame of timing error at each end
    timing = rate * math.sqrt(2.0) / (fps * dur)
    sd = max(float(rates.std(ddof=1) / math.sqrt(rates.size)) if rates.size > 1 else 0.0, timing)
    # where the acoustic edges lie against the syllables (EDGE_SD_SYLLABLES at each end of each
    # utterance, the same for every utterance): a systematic error added to the random ones
    edge = rate * math.sqrt(2.0) * EDGE_SD_SYLLABLES * len(utts) / syl
    return Estimate.normal(rate, math.hypot(sd, edge))


def group_utterances(utterances, *, jump=RATE_JUMP, fps=30.0):
    """Group utterances ``(video index, Utterance)`` by rate.

    Sorted by rate, a new group starts where an utterance's rate exceeds the
    previous one's by more than ``jump`` (a factor).

    Returns
    -------
    list of tuple of (int, Utterance)

    Examples
    --------
    >>> from lipcal.rate import Utterance
    >>> u = [Utterance(0, 5, 14, 168, "audio"), Utterance(6, 10, 14, 210, "audio"),
    ...      Utterance(11, 14, 14, 280, "audio"), Utterance(15, 18, 14, 290, "audio")]
    >>> [[x.rate for _, x in g] for g in group_utterances([(0, x) for x in u])]
    [[168], [210], [280, 290]]
    """
    items = sorted(utterances, key=lambda vu: vu[1].rate)
    if not items:
        raise NotEnoughDataError("no utterances: no speech was found to measure a rate", found=0, needed=1)
    groups = [[items[0]]]
    for vu in items[1:]:
        if vu[1].rate > jump * groups[-1][-1][1].rate:
            groups.append([vu])
        else:
            groups[-1].append(vu)
    return groups


def _labels(n):
    return _LABELS.get(n, tuple(f"rate{i + 1}" for i in range(n)))


@contextlib.contextmanager
def _stopwatch(wall, cpu, stage):
    """Time the block: its wall and CPU seconds go to ``wall[stage]`` and ``cpu[stage]``."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        yield
    finally:
        wall[stage], cpu[stage] = time.perf_counter() - t0, time.process_time() - c0


# -------------------------------------------------------------- profile
def _force_block(post, region):
    est = post.estimates
    lo, hi = post.valid_range
    if post.single_rate:
        return {"model": "constant", "value": est[f"{region}.value"].to_dict(), "valid_range": [lo, hi],
                "note": (f"all gestures come from one rate ({post.rates[0]:.0f} syllables/min): the force per "
                         "mass there; its change with rate is not identifiable")}
    if region == "upper_lip":
        block = {"model": "piecewise_linear", "knee": est[f"{region}.knee"].to_dict(),
                 "at_knee": est[f"{region}.at_knee"].to_dict(), "slope_low": est[f"{region}.slope_low"].to_dict(),
                 "slope_high": est[f"{region}.slope_high"].to_dict(), "valid_range": [lo, hi]}
        try:
            force_from_dict(block)
        except ParameterError:
            # A slope divides by the knee's distance to an end of the range: where the knee nears
            # that end its samples are heavy-tailed, and the line of the means can dip below zero
            # while every sample is positive (the slow and habitual samples alone, notebook 01:
            # slope_low 144 +- 9600 mm/s^2 per syllable/min, negative at the slow rate; no profile
            # could be written). Instead: the mean knee and, at it and at the range's ends, the
            # posterior mean force; the line through them is positive wherever every sample is.
            # sd and ci95 stay the parameters' own.
            knee = est[f"{region}.knee"].mean
            a = post.predict(region, [lo, knee, hi])[3].mean(axis=0)
            means = {"at_knee": a[1], "slope_low": (a[1] - a[0]) / (knee - lo) if knee > lo else None,
                     "slope_high": (a[2] - a[1]) / (hi - knee) if hi > knee else None}
            for k, m in means.items():
                if m is not None:
                    block[k] = dict(block[k], mean=float(m))
            block["note"] = ("the means of the knee model's parameters make a force that is not positive over "
                             "the valid range (the knee is poorly determined and its slopes' samples are "
                             "heavy-tailed); at_knee and the slopes are the points of the posterior mean force "
                             "curve at the mean knee and the range's ends (sd and ci95 are the parameters' own)")
        return block
    return {"model": "linear", "slope": est[f"{region}.slope"].to_dict(),
            "intercept": est[f"{region}.intercept"].to_dict(), "valid_range": [lo, hi]}


def _build_profile(post, groups, *, scale, diagnostics, sources, seed, rate_source):
    base = default_profile().to_dict()
    est = post.estimates
    regions = {}
    for r in post.regions:
        regions[r] = {k: est[f"{r}.{k}"].to_dict() for k in ("xi", "wn", "s_ref", "v_ref")}
        regions[r]["force"] = _force_block(post, r)
    rates = []
    for i, g in enumerate(groups):
        rec = {"label": g.label, "source": "lipcal fit", "start": float(g.start), "end": float(g.end),
               "syllables": int(g.syllables), "rate": g.rate.to_dict(), "rate_source": rate_source}
        for r in post.regions:
            at = post.at_rates[r][i]
            rec[r] = {"s": at["s"].to_dict(), "v": at["v"].to_dict(), "wn": at["wn"].to_dict(),
                      "gestures": len(g.gestures.get(r, ()))}
        rates.append(rec)
    strategy = {"label": post.strategy.label, "evidence": post.strategy.evidence()}
    if not post.single_rate:
        strategy["speed_share"] = est["lambda"].to_dict()
    mm = {"value": None, "method": "none"}
    geometry = dict(base.get("geometry", {}))
    if scale is not None:
        mm = {"value": float(scale["mm_per_px"]), "method": scale["method"]}
        if scale.get("mouth_width_mm") is not None:
            mm["mouth_width_mm"] = float(scale["mouth_width_mm"])
        if scale.get("rest_width_mm") is not None:
            geometry["mouth_width_mm"] = float(scale["rest_width_mm"])
    data = {
        "format": "lipcal-profile",
        "version": 1,
        "name": "fitted speaker",
        "description": ("Fitted by lipcal fit: identification by step-response least squares, posterior by "
                        "emcee; every number is a posterior mean, sd and 95% interval."),
        "units": base["units"],
        "mm_per_px": mm,
        "model": {"alpha": post.alpha, "reference_rate": post.reference_rate, "eq12": "corrected"},
        "geometry": geometry,
        "regions": regions,
        "rates": rates,
        "strategy": strategy,
        "diagnostics": diagnostics,
        "provenance": provenance(seed=int(seed), sources=sources),
    }
    try:
        return Profile.from_dict(data)
    except ProfileError as exc:
        raise ProfileError(f"the fitted parameters do not make a valid profile ({exc}); the data may hold "
                           "too few gestures, or rates the model cannot describe") from None


def _posterior_diagnostics(post):
    return {
        "sampler": "emcee EnsembleSampler (independence Metropolis-Hastings + differential evolution)",
        "tau": {n: float(t) for n, t in zip(post.names, post.tau)},
        "acceptance_fraction": post.acceptance_fraction,
        "n_steps": post.n_steps, "n_walkers": post.n_walkers, "burn": post.burn, "thin": post.thin,
        "n_samples": int(post.samples.shape[0]),
        "converged": "chain >= 50 tau and tau stable to 5%",
        "seed": post.seed,
        "tau_xi": {r: post.estimates[f"{r}.tau_xi"].mean for r in post.regions},
        "gain_sd": post.gain_sd,
        "offset_sd": post.offset_sd,
        "speed_sd": post.speed_sd,
        "gain": {r: post.estimates[f"{r}.gain"].to_dict() for r in post.regions if f"{r}.gain" in post.estimates},
    }


def _range_warnings(groups):
    lo, hi = default_profile().valid_range
    out = []
    for g in groups:
        if not lo <= g.rate.mean <= hi:
            out.append(f"rate group {g.label} at {g.rate.mean:.0f} syllables/min lies outside the model's "
                       f"literature range {lo:.0f}-{hi:.0f}; the fit there is an extrapolation of the model")
    return out


# --------------------------------------------------------- observations
def fit_observations(observations, *, groups=None, seed=0, scale=None, sources=(), extra_diagnostics=None,
                     rate_source="given", progress=None, **infer_options):
    """Posterior and profile from :class:`lipcal.infer.Observation` items (stage 5-6).

    Parameters
    ----------
    observations : sequence of Observation
    groups : sequence of RateGroup, optional
        For the profile's ``rates`` records; default: one per observed rate.
    seed : int
    scale : dict, optional
        ``{"mm_per_px", "method", "mouth_width_mm", "rest_width_mm"}``.
    sources : sequence of path
        Files hashed into the provenance.
    extra_diagnostics : dict, optional
    rate_source : str
        ``audio``, ``transcript``, ``given`` or ``synthetic``.
    progress : callable, optional
        ``progress(stage, done, total)``.
    **infer_options
        Passed to :func:`lipcal.infer.infer`.

    Returns
    -------
    FitResult
    """
    from .infer import infer

    obs = tuple(observations)
    if groups is None:
        rates = sorted({o.rate for o in obs})
        labels = _labels(len(rates))
        groups = tuple(RateGroup(label=lab, utterances=(), rate=Estimate.exact(r), start=0.0, end=1.0,
                                 syllables=1, gestures={}) for lab, r in zip(labels, rates))
    cb = None if progress is None else (lambda done, total: progress("posterior", done, total))
    wall, cpu = {}, {}
    with _stopwatch(wall, cpu, "posterior"):
        post = infer(obs, seed=seed, progress=cb, **infer_options)
    diag = {"posterior": _posterior_diagnostics(post),
            "observations": [{"region": o.region, "rate": o.rate, "s": o.s, "v": o.v, "s_se": o.s_se,
                              "v_se": o.v_se, "corr": o.corr, "n": o.n, "xi": o.xi, "xi_se": o.xi_se}
                             for o in obs]}
    warnings = _range_warnings(groups)
    if post.single_rate:
        warnings.append(post.strategy.note)
    if extra_diagnostics:
        diag.update(extra_diagnostics)
        warnings = list(extra_diagnostics.get("warnings", [])) + warnings
    diag["warnings"] = warnings
    profile = _build_profile(post, groups, scale=scale, diagnostics=diag, sources=list(sources), seed=seed,
                             rate_source=rate_source)
    return FitResult(profile=profile, posterior=post, groups=tuple(groups), observations=obs,
                     warnings=tuple(warnings), timings=wall, cpu_timings=cpu)


# ------------------------------------------------------------- gestures
def _observations_for(groups, xi_obs):
    from .infer import Observation

    obs = []
    for g in groups:
        for r in REGIONS:
            gs = g.gestures[r]
            xi, xi_se = xi_obs.get((g.label, r), (None, None))
            obs.append(Observation.from_gestures(r, g.rate.mean, [x.s for x in gs], [x.v for x in gs],
                                                 xi=xi, xi_se=xi_se, label=g.label))
    return obs


def _gesture_xi(gs):
    """xi and its standard error from gestures' own fits (the "local" ones if there are enough).

    Gestures with "shared" dynamics carry their run's xi: one value per run, so the
    standard error is over the distinct values (runs), not over the gestures.
    """
    local = [g.xi for g in gs if g.dynamics == "local"]
    if len(local) >= 3:
        vals = np.asarray(local, dtype=float)
    else:
        vals = np.asarray([g.xi for g in gs], dtype=float)
        shared = [round(g.xi, 9) for g in gs if g.dynamics == "shared"]
        if shared and len(set(shared)) < len(shared):
            vals = np.asarray(sorted(set(round(g.xi, 9) for g in gs)), dtype=float)
    if vals.size < 2 or np.ptp(vals) == 0:
        return None, None
    return float(np.clip(vals.mean(), 0.02, 0.98)), float(max(vals.std(ddof=1) / math.sqrt(vals.size), 1e-3))


def _make_groups(gestures_by_video, utterances_by_video, *, fps=30.0, min_gestures=MIN_GESTURES):
    """RateGroups with their opening gestures; groups with too few gestures are dropped (with a warning)."""
    from .gestures import assign_utterances

    items = [(vi, u) for vi, utts in enumerate(utterances_by_video) for u in utts]
    raw = group_utterances(items, fps=fps)
    labels = _labels(len(raw))
    groups, warnings, counts = [], [], []
    for lab, members in zip(labels, raw):
        gests = {}
        for r in REGIONS:
            sel = []
            for vi in {v for v, _ in members}:
                utts = list(utterances_by_video[vi])
                wanted = {utts.index(u) for v, u in members if v == vi}
                assigned = assign_utterances(gestures_by_video[vi].get(r, ()), utts)
                sel += [g for g in assigned if g.utterance in wanted and g.kind == "opening" and g.s > 0
                        and g.v > 0]
            gests[r] = tuple(sel)
        n = min(len(v) for v in gests.values())
        counts.append(n)
        g = RateGroup(label=lab, utterances=tuple(members), rate=_group_rate(members, fps),
                      start=min(u.start for _, u in members), end=max(u.end for _, u in members),
                      syllables=sum(u.syllables for _, u in members), gestures=gests)
        if n < min_gestures:
            warnings.append(f"rate group {lab} ({g.rate.mean:.0f} syllables/min) has {n} opening gestures "
                            f"in a region; {min_gestures} are needed: left out")
            continue
        groups.append(g)
    if not groups:
        found = max(counts) if counts else 0
        raise NotEnoughDataError(
            f"too few gestures: the best rate group has {found} opening gestures per lip region, "
            f"{min_gestures} are needed; record longer speech (a few sentences per rate) or check the tracking",
            found=found, needed=min_gestures)
    if len(groups) < len(raw):
        groups = [RateGroup(label=lab, utterances=g.utterances, rate=g.rate, start=g.start, end=g.end,
                            syllables=g.syllables, gestures=g.gestures)
                  for lab, g in zip(_labels(len(groups)), groups)]
    return groups, warnings


def fit_from_gestures(gestures, utterances, *, trajectories=None, seed=0, fps=30.0, scale=None, sources=(),
                      rate_source="given", progress=None, **infer_options):
    """Fit from measured gestures and utterances (stages 4-6), no video needed.

    Parameters
    ----------
    gestures : sequence of Gesture, or a list of them per video
        From :func:`lipcal.gestures.fit_gestures` (both regions).
    utterances : sequence of Utterance, or a list of them per video
    trajectories : dict, optional
        ``{(group label, region): [Trajectory]}`` to identify ``xi`` from; without
        them ``xi`` comes from the gestures' own fits.
    seed : int
    fps : float
        Frame rate (timing error of a single utterance's rate).
    scale, sources, rate_source, progress, **infer_options
        As :func:`fit_observations`.

    Returns
    -------
    FitResult

    Raises
    ------
    NotEnoughDataError
        Fewer than :data:`MIN_GESTURES` opening gestures per region at every rate.
    """
    gv, uv = _per_video(gestures, utterances)
    groups, warnings = _make_groups(gv, uv, fps=fps)
    xi_obs, ident = {}, {}
    for g in groups:
        for r in REGIONS:
            xi_obs[(g.label, r)] = _gesture_xi(g.gestures[r])
    if trajectories:
        ident = _identify(groups, trajectories)
        for key, est in ident.items():
            xi_obs[key] = (float(np.clip(est.xi_, 0.02, 0.98)), float(max(est.xi_sd_, 1e-3)))
    obs = _observations_for(groups, xi_obs)
    extra = {"warnings": warnings, "gestures": _gesture_diagnostics(groups)}
    res = fit_observations(obs, groups=groups, seed=seed, scale=scale, sources=sources, extra_diagnostics=extra,
                           rate_source=rate_source, progress=progress, **infer_options)
    return _replace(res, identification=ident)


def _replace(res, **kw):
    from dataclasses import replace

    return replace(res, **kw)


def _per_video(gestures, utterances):
    gestures, utterances = list(gestures), list(utterances)
    nested = bool(utterances) and isinstance(utterances[0], (list, tuple))
    if not nested:
        gestures, utterances = [gestures], [utterances]
    gv = []
    for gs in gestures:
        if isinstance(gs, dict):
            gv.append({r: tuple(v) for r, v in gs.items()})
        else:
            gv.append({r: tuple(g for g in gs if g.region == r) for r in REGIONS})
    if len(gv) != len(utterances):
        raise ParameterError(f"{len(gv)} gesture lists for {len(utterances)} utterance lists; give one per video")
    return gv, [tuple(u) for u in utterances]


def _gesture_diagnostics(groups):
    return {g.label: {r: len(g.gestures[r]) for r in REGIONS} for g in groups}


def _identify(groups, trajectories):
    from .identify import LipDynamicsIdentifier

    out = {}
    for g in groups:
        for r in REGIONS:
            trajs = trajectories.get((g.label, r))
            if not trajs:
                continue
            try:
                out[(g.label, r)] = LipDynamicsIdentifier(refine_switches=True, max_shift=0.02).fit(trajs)
            except LipcalError:
                continue
    return out


# --------------------------------------------------------- trajectories
def _pooled_xi(free, region):
    """Precision-weighted damping ratio of a region over the rate groups' free fits."""
    est = [(e.xi_, e.xi_sd_) for (_, r), e in free.items()
           if r == region and np.isfinite(e.xi_sd_) and e.xi_sd_ > 0 and 0 < e.xi_ < 1]
    if not est:
        return None
    w = np.array([1.0 / sd**2 for _, sd in est])
    return float(np.clip(np.sum(w * np.array([x for x, _ in est])) / w.sum(), 0.03, 0.97))


def _gestures_from_ident(ident, trajs, region, min_amplitude_mm):
    """Opening gestures (lipcal.gestures.Gesture) from the identified target steps."""
    from .gestures import Gesture

    wd = ident.wn_ * math.sqrt(1.0 - ident.xi_**2)
    out = []
    for tr, sw, steps in zip(trajs, ident.switches_, ident.steps_):
        ends = list(sw[1:]) + [float(tr.t[-1])]
        before2 = [float(tr.t[0])] * 2 + list(sw[:-2])
        for k, (onset, end, step) in enumerate(zip(sw, ends, steps)):
            if step < min_amplitude_mm:
                continue
            n = int(np.sum((tr.t >= onset) & (tr.t < end) & tr.used))
            # the step is the new target minus the old one, and the old one (a closure, hidden
            # by lip contact) is only measured if the lips were seen moving towards it: frames
            # in the two windows before the switch; from a closed rest they never were
            seen_before = int(np.sum((tr.t >= before2[k]) & (tr.t < onset) & tr.used))
            if n < 3 or seen_before < 3:
                continue
            peak = min(onset + math.pi / wd, end)
            out.append(Gesture(region=region, kind="opening", onset=float(onset), peak=float(peak),
                               offset=float(end), s=float(step), v=float(step * 2.0 * wd / math.pi),
                               wn=float(ident.wn_), xi=float(ident.xi_), rmse=float(ident.rmse_), n_frames=n,
                               start_level=0.0, final=float(step), dynamics="shared",
                               cut_off=bool(end - onset < (math.pi - math.acos(ident.xi_)) / wd)))
    return tuple(out)


def _observation_from_steps(region, group, gestures, ident, xi_obs):
    from .infer import Observation

    s = np.array([g.s for g in gestures])
    n = s.size
    mean = float(s.mean())
    se_log_s = max(float(s.std(ddof=1) / math.sqrt(n)) / mean, 1e-3)
    wd_rel = ident.wn_sd_ / ident.wn_ if ident.wn_sd_ > 0 else 1e-3
    se_log_v = math.hypot(se_log_s, wd_rel)
    v = mean * 2.0 * ident.wn_ * math.sqrt(1.0 - ident.xi_**2) / math.pi
    xi, xi_se = xi_obs if xi_obs is not None else (None, None)
    return Observation(region=region, rate=group.rate.mean, s=mean, v=v, s_se=se_log_s * mean,
                       v_se=se_log_v * v, n=n, corr=se_log_s / se_log_v, xi=xi, xi_se=xi_se, label=group.label)


def _observation_from_gesture_fits(region, group, gestures, xi, xi_se):
    """Observation from gestures of :func:`lipcal.gestures.fit_lips`, their shared dynamics counted once.

    Gestures of one run share that run's ``(wn, xi)`` ("shared" dynamics), so their
    ``v / s = 2 wd / pi`` is one measurement, not one per gesture: treating them as
    independent makes ``wn`` look many times better known than it is. The steps
    ``s`` vary independently from gesture to gesture; the log speed/step ratio's
    standard error is taken over clusters (a run's shared gestures form one, a
    "local" gesture its own), cluster-robust with the factor ``G / (G - 1)``, and
    never below the per-gesture one.
    """
    from .infer import Observation

    s = np.array([g.s for g in gestures], dtype=float)
    v = np.array([g.v for g in gestures], dtype=float)
    base = Observation.from_gestures(region, group.rate.mean, s, v, xi=xi, xi_se=xi_se, label=group.label)
    q = np.log(v / s)
    keys = [("shared", round(g.wn, 9), round(g.xi, 9)) if g.dynamics == "shared" else ("local", i)
            for i, g in enumerate(gestures)]
    _, idx = np.unique(np.array([str(k) for k in keys]), return_inverse=True)
    n_c = int(idx.max()) + 1
    if n_c < 2:
        return base
    dev = np.bincount(idx, weights=q - q.mean(), minlength=n_c)
    se_q = max(math.sqrt(n_c / (n_c - 1.0) * float(np.sum(dev**2))) / q.size,
               float(q.std(ddof=1)) / math.sqrt(q.size), 1e-3)
    se_log_s = base.s_se / base.s
    se_log_v = math.hypot(se_log_s, se_q)
    return Observation(region=region, rate=group.rate.mean, s=base.s, v=base.v, s_se=base.s_se,
                       v_se=se_log_v * base.v, n=base.n, corr=se_log_s / se_log_v, xi=xi, xi_se=xi_se,
                       label=group.label)


def _robust_openings(gestures, min_amplitude_mm):
    """Opening gestures with a positive step, outliers (beyond 5 robust sd above the median) dropped."""
    gs = [g for g in gestures if g.kind == "opening" and g.s >= min_amplitude_mm and g.v > 0]
    if len(gs) < 4:
        return tuple(gs)
    s = np.array([g.s for g in gs])
    med = np.median(s)
    mad = 1.4826 * np.median(np.abs(s - med))
    return tuple(g for g in gs if mad == 0 or g.s <= med + 5.0 * mad)


def fit_trajectories(trajectories, groups, *, seed=0, min_amplitude_mm=0.5, hold_xi=True, scale=None,
                     sources=(), extra_diagnostics=None, rate_source="given", progress=None,
                     fallback_gestures=None, **infer_options):
    """Fit from lip trajectories grouped by rate (stages 4-6 on trajectories).

    For each rate group and region the trajectories are identified by pooled
    step-response least squares (switch times refined by up to 20 ms). The
    damping ratio, which the model holds constant over rates, is then pooled
    over the groups (precision-weighted) and held while each group is fitted
    again for ``wn`` and the target steps: at fast rates and 30 fps the frames
    cannot separate ``xi`` from the step sizes. The opening steps are the
    gestures' ``s`` (final target minus the one before), ``v = s / (T/4)`` with
    the group's ``wn``; each group's free ``xi`` (with its standard error) is the
    damping evidence for :func:`lipcal.infer.infer`.

    Parameters
    ----------
    trajectories : dict
        ``{(group label, region): [Trajectory]}``, switch times at the target
        changes (e.g. gesture onsets), contact frames masked.
    groups : sequence of RateGroup
        Their rates (``gestures`` may be empty; they are filled in).
    seed : int
    min_amplitude_mm : float
        Smallest opening step counted as a gesture (mm).
    hold_xi : bool
        Refit with the pooled ``xi`` held (default); else keep the free fits.
    scale, sources, extra_diagnostics, rate_source, progress, **infer_options
        As :func:`fit_observations`.
    fallback_gestures : dict, optional
        ``{(group label, region): [Gesture]}`` measured gesture by gesture
        (:func:`lipcal.gestures.fit_lips`), used for a group whose pooled
        identification is not possible: at fast rates with the lips touching for
        much of each syllable, the unmasked frames can be fewer than the pooled
        model's parameters (one target per switch), while the gesture fits, which
        censor contact frames instead of dropping them, still resolve every
        gesture. Their opening steps (outliers beyond 5 robust sd dropped) and
        speeds then make that group's observation.

    Returns
    -------
    FitResult

    Raises
    ------
    NotEnoughDataError
        Fewer than :data:`MIN_GESTURES` opening gestures per region at every rate.
    """
    from .identify import LipDynamicsIdentifier
    from .infer import Observation

    fallback_gestures = fallback_gestures or {}

    wall, cpu = {}, {}
    with _stopwatch(wall, cpu, "identify"):
        free = _identify(groups, trajectories)
        if progress is not None:
            progress("identify", 1, 2)
        xi_pooled = {r: _pooled_xi(free, r) for r in REGIONS}
        final = {}
        for g in groups:
            for r in REGIONS:
                key = (g.label, r)
                if key not in free:
                    continue
                if hold_xi and xi_pooled[r] is not None:
                    try:
                        final[key] = LipDynamicsIdentifier(refine_switches=True, max_shift=0.02,
                                                           xi=xi_pooled[r]).fit(trajectories[key])
                    except LipcalError:
                        final[key] = free[key]
                else:
                    final[key] = free[key]
        if progress is not None:
            progress("identify", 2, 2)
    kept, warnings, obs, counts = [], [], [], []
    from_gestures = set()
    for g in groups:
        gests = {}
        for r in REGIONS:
            e = final.get((g.label, r))
            gests[r] = () if e is None else _gestures_from_ident(e, trajectories[(g.label, r)], r, min_amplitude_mm)
            if g.utterances:
                # a CV opening lies inside its utterance; an opening after the last syllable is
                # the return to rest, which the model's s is not
                spans = [(u.start, u.end) for _, u in g.utterances]
                gests[r] = tuple(x for x in gests[r] if any(a <= x.onset <= b for a, b in spans))
            if len(gests[r]) < MIN_GESTURES and (g.label, r) in fallback_gestures:
                gests[r] = _robust_openings(fallback_gestures[(g.label, r)], min_amplitude_mm)
                from_gestures.add((g.label, r))
        n = min(len(v) for v in gests.values())
        counts.append(n)
        if n < MIN_GESTURES:
            warnings.append(f"rate group {g.label} ({g.rate.mean:.0f} syllables/min) has {n} opening gestures in "
                            f"a region; {MIN_GESTURES} are needed: left out")
            continue
        kept.append(RateGroup(label=g.label, utterances=g.utterances, rate=g.rate, start=g.start, end=g.end,
                              syllables=g.syllables, gestures=gests))
    if not kept:
        found = max(counts) if counts else 0
        raise NotEnoughDataError(
            f"too few gestures: the best rate group has {found} opening gestures per lip region, {MIN_GESTURES} "
            "are needed; record longer speech (a few sentences per rate) or check the tracking",
            found=found, needed=MIN_GESTURES)
    for g in kept:
        for r in REGIONS:
            if (g.label, r) in from_gestures:
                gs = g.gestures[r]
                xi, xi_se = _gesture_xi(gs)
                obs.append(_observation_from_gesture_fits(r, g, gs, xi, xi_se))
                continue
            e_free = free[(g.label, r)]
            xi_obs = ((float(np.clip(e_free.xi_, 0.02, 0.98)), float(max(e_free.xi_sd_, 1e-3)))
                      if np.isfinite(e_free.xi_sd_) else None)
            obs.append(_observation_from_steps(r, g, g.gestures[r], final[(g.label, r)], xi_obs))
    diag = {
        "warnings": warnings + list((extra_diagnostics or {}).get("warnings", [])),
        "identification": {
            f"{lab}.{r}": {"method": "step response least squares, switch times refined",
                           "xi_free": free[(lab, r)].xi_, "xi_free_sd": free[(lab, r)].xi_sd_,
                           "xi_held": xi_pooled[r] if hold_xi else None, "wn": e.wn_, "wn_sd": e.wn_sd_,
                           "rmse_mm": e.rmse_, "trajectories": e.n_trajectories_, "samples": e.n_samples_}
            for (lab, r), e in final.items()},
        "gestures": {"used": _gesture_diagnostics(kept),
                     "from_gesture_fits": sorted(f"{lab}.{r}" for lab, r in from_gestures)},
    }
    for k, v in (extra_diagnostics or {}).items():
        if k != "warnings":
            diag[k] = v
    res = fit_observations(obs, groups=kept, seed=seed, scale=scale, sources=sources, extra_diagnostics=diag,
                           rate_source=rate_source, progress=progress, **infer_options)
    return _replace(res, identification=final, trajectories=dict(trajectories),
                    timings={**res.timings, **wall}, cpu_timings={**res.cpu_timings, **cpu})


# ---------------------------------------------------------------- video
def _runs(t, x, ok, switch_times, *, min_frames=8):
    """Trajectories: runs of finite frames, switches at the given times, ``ok`` as the mask."""
    from .identify import Trajectory

    onsets = np.sort(np.asarray(switch_times, dtype=float))
    idx = np.flatnonzero(np.isfinite(x))
    out = []
    if idx.size == 0:
        return out
    for seg in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
        if seg.size < min_frames:
            continue
        tt, xx, mm = t[seg], x[seg], ok[seg]
        sw = tuple(float(o) for o in onsets if tt[0] < o < tt[-1])
        if mm.sum() < 3 + len(sw) + 2:
            continue
        out.append(Trajectory(tt, xx, switches=sw, mask=mm))
    return out


def utterance_groups(utterances_by_video, *, fps=30.0):
    """RateGroups (without gestures) from utterances per video, grouped by rate."""
    items = [(vi, u) for vi, utts in enumerate(utterances_by_video) for u in utts]
    raw = group_utterances(items, fps=fps)
    return [RateGroup(label=lab, utterances=tuple(m), rate=_group_rate(m, fps), start=min(u.start for _, u in m),
                      end=max(u.end for _, u in m), syllables=sum(u.syllables for _, u in m), gestures={})
            for lab, m in zip(_labels(len(raw)), raw)]


def group_gestures(groups, gesture_fits, utterances_by_video):
    """Each rate group's gestures, per region: those of its own utterances.

    Parameters
    ----------
    groups : sequence of RateGroup
        From :func:`utterance_groups` over ``utterances_by_video``.
    gesture_fits : sequence of dict
        Per video, ``{region: GestureFit}`` (:func:`lipcal.gestures.fit_lips`).
    utterances_by_video : sequence of sequence of Utterance

    Returns
    -------
    dict
        ``{(group label, region): tuple of Gesture}`` (with ``utterance`` set,
        :func:`lipcal.gestures.assign_utterances`): the ``fallback_gestures`` of
        :func:`fit_trajectories`.

    Examples
    --------
    >>> import numpy as np
    >>> from lipcal import viscoelastic as ve
    >>> from lipcal.gestures import fit_lips
    >>> from lipcal.rate import Utterance
    >>> t = np.arange(0, 2.0, 1 / 60)
    >>> def lip(s):
    ...     return s * (ve.step_response(t - 0.3, xi=0.35, wn=30.0) - ve.step_response(t - 1.1, xi=0.35, wn=30.0))
    >>> fits = fit_lips(t, lip(2.0), lip(6.0))
    >>> utts = (Utterance(0.25, 1.5, 3, 144.0, "given"),)
    >>> groups = utterance_groups([utts], fps=60.0)
    >>> got = group_gestures(groups, [fits], [utts])
    >>> [(g.kind, g.utterance, round(g.s, 2)) for g in got[(groups[0].label, "lower_lip")]]
    [('opening', 0, 6.0), ('closing', 0, -6.0)]
    """
    from .gestures import assign_utterances

    out = {}
    for g in groups:
        for r in REGIONS:
            sel = []
            for vi in sorted({v for v, _ in g.utterances}):
                utts = list(utterances_by_video[vi])
                wanted = {utts.index(u) for v, u in g.utterances if v == vi}
                sel += [x for x in assign_utterances(gesture_fits[vi][r].gestures, utts) if x.utterance in wanted]
            out[(g.label, r)] = tuple(sel)
    return out


# ------------------------------------------------------- per-video work
def available_cores():
    """CPU cores this process may run on (its affinity mask, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _jobs(jobs, n_videos):
    """Worker processes for the per-video stages; 0 means in this process.

    ``None`` (default): the available cores. In a daemonic process (a Dask or
    multiprocessing worker, which may not have children) or off the main thread
    (a threaded scheduler already runs fits side by side) the work stays in this
    process whatever is asked.
    """
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 0):
        raise ParameterError(f"jobs must be a whole number >= 0 (0: in this process), got {jobs!r}")
    if mp.current_process().daemon or threading.current_thread() is not threading.main_thread():
        return 0
    if jobs is None:
        jobs = available_cores()
    return int(min(jobs, n_videos))


def _video_work(index, path, opts, report=None, tracked=None):
    """Stages 1-3 of one video: tracks, utterances, scale, gesture fits (a worker's task).

    BLAS is held to one thread so that the gesture fits' local optima do not depend
    on how many threads a process happens to get (the same numbers in a worker and
    in the calling process). ``report(stage, done, total)`` gets the progress.
    ``tracked``: ``(tracks, wall, cpu)`` of a video tracked already (the torch backend
    tracks all videos together, :func:`_track_together`); then stage 1 is skipped.
    """
    from threadpoolctl import threadpool_limits

    from . import gestures as G
    from .rate import measure_rate
    from .track import track_video

    wall, cpu = {}, {}
    track_cb = None if report is None else (lambda done, total: report("track", done, total))
    with threadpool_limits(limits=1, user_api="blas"):
        # Unsmoothed tracks: the step-response fit is the model-based smoother. The tracker's RTS
        # smoother (made for display and CSV output) blunts fast gestures: on the sample videos it
        # pulled the fast rate's wn 0.6-1.4% low and the slow upper lip's s 3% low, which put 4 of
        # the 29 known parameters outside their 95% intervals; unsmoothed, none.
        if tracked is not None:
            tr, wall["track"], cpu["track"] = tracked
        else:
            with _stopwatch(wall, cpu, "track"):
                tr = track_video(path, progress=track_cb, backend=opts["backend"], smooth=False)
        with _stopwatch(wall, cpu, "rate"):
            rep = measure_rate(path, text=opts["text"])
        if report is not None:
            report("rate", 1, 1)
        with _stopwatch(wall, cpu, "gestures"):
            ap_px = tr.upper_lip_px + tr.lower_lip_px
            if opts["mm_per_px"] is not None:
                sc = G.pixel_scale(mm_per_px=opts["mm_per_px"])
            else:
                sc = G.pixel_scale(rest_width_px=G.rest_width_px(tr.width_px, ap_px),
                                   mouth_width_mm=opts["mouth_width_mm"])
            xs = {r: np.where(tr.valid, G.px_to_mm(getattr(tr, f"{r}_px"), sc), np.nan) for r in REGIONS}
            contact = (xs["upper_lip"] + xs["lower_lip"]) < opts["contact_mm"]
            # Both lips together: the lower lip first, the upper lip with its change times (alone, the
            # upper lip's small, clipped gestures trade wn off against the change times at 30 fps).
            fits = G.fit_lips(tr.t, xs["upper_lip"], xs["lower_lip"], contact_mm=opts["contact_mm"])
        if report is not None:
            report("gestures", 1, 1)
    return {"index": index, "tracks": tr, "utterances": tuple(rep.utterances),
            "rate_source": rep.utterances[0].source if rep.utterances else "audio", "scale": sc,
            "series": (tr.t, xs, contact), "fits": fits, "wall": wall, "cpu": cpu}


_QUEUE = None
_BLAS_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded_blas_env():
    """Children started inside load BLAS single-threaded.

    Measured (fast sample, ``fit_lips`` five times on the same input in one process):
    with OpenBLAS loaded for 2 threads the fits differ from call to call (change times
    by up to 0.2 ms, once the number of changes), even held to one thread by
    threadpoolctl; loaded with ``OPENBLAS_NUM_THREADS=1`` they are identical.
    """
    old = {k: os.environ.get(k) for k in _BLAS_ENV}
    os.environ.update({k: "1" for k in _BLAS_ENV})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _worker_init(queue):
    """A worker process: progress goes to ``queue``; Ctrl-C is the parent's to handle."""
    global _QUEUE
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _QUEUE = queue


def _worker_task(index, path, opts, tracked=None):
    def report(stage, done, total):
        _QUEUE.put((index, stage, done, total))

    try:
        return _video_work(index, path, opts, report, tracked)
    except LipcalError as exc:
        # some errors take keyword-only arguments that unpickling would not pass: sent as parts
        return {"index": index, "error": (type(exc), exc.args, dict(vars(exc)))}


def _raise_remote(err):
    cls, args, state = err
    exc = cls.__new__(cls)
    BaseException.__init__(exc, *args)
    exc.__dict__.update(state)
    raise exc


class _Progress:
    """Per-video progress of the stages ``track``, ``rate`` and ``gestures``, summed over videos."""

    def __init__(self, progress, n):
        self.progress, self.n = progress, n
        self.state = {}

    def __call__(self, index, stage, done, total):
        if self.progress is None:
            return
        if stage != "track":
            self.state[(stage, index)] = (1, 1)
            self.progress(stage, sum(1 for s, _ in self.state if s == stage), self.n)
            return
        self.state[(stage, index)] = (done, max(total, 1))
        frac = sum(min(d / t, 1.0) for (s, _), (d, t) in self.state.items() if s == stage) / self.n
        self.progress("track", int(round(1000 * frac)), 1000)


def _duration(path):
    from .video import probe

    try:
        return float(probe(path).duration)
    except LipcalError:  # the worker will say what is wrong with it
        return 0.0


def _track_together(paths, bar):
    """The torch backend: every video tracked in this process at once (:func:`lipcal.flow_torch.track_videos`).

    Their dense requests share :func:`lipcal.flow_torch.dense_flow` calls (one model of the GPU, batched
    over the videos) instead of one torch per worker process. The first video to fail stops the others and
    its error is raised. Returns ``(tracks, wall, cpu)`` per video: the wall and CPU time of the shared
    tracking split evenly, so that their sums are the stage's.
    """
    from threadpoolctl import threadpool_limits

    from .flow_torch import track_videos

    wall, cpu = {}, {}
    with threadpool_limits(limits=1, user_api="blas"), _stopwatch(wall, cpu, "track"):
        tracks = track_videos(paths, smooth=False, progress=lambda i, done, total: bar(i, "track", done, total))
    n = len(paths)
    return [(tr, wall["track"] / n, cpu["track"] / n) for tr in tracks]


def _run_videos(paths, opts, *, jobs, progress=None):
    """:func:`_video_work` for every video, in this process or in ``jobs`` worker processes.

    With the torch backend the videos are first tracked together in this process
    (:func:`_track_together`); the rest of each video's work goes on as with OpenCV's.
    """
    bar = _Progress(progress, len(paths))
    tracked = _track_together(paths, bar) if opts["backend"] == "torch" else [None] * len(paths)
    if jobs == 0:
        return [_video_work(i, p, opts, (lambda s, d, t, i=i: bar(i, s, d, t)), tracked[i])
                for i, p in enumerate(paths)]
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool
    from queue import Empty

    # spawn, not fork: a forked child inherits OpenCV's and BLAS's thread pools without their
    # threads (a hang) and any lock a thread held (a progress bar's on stderr). Spawn re-imports
    # the calling script, which needs the ``if __name__ == "__main__":`` guard.
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init, initargs=(queue,))
    results = [None] * len(paths)
    try:
        with _single_threaded_blas_env():  # the workers start (and load BLAS) during submit
            # longest first, so that no long video is left to start last on one worker
            order = sorted(range(len(paths)), key=lambda i: -_duration(paths[i]))
            pending = {pool.submit(_worker_task, i, str(paths[i]), opts, tracked[i]) for i in order}
        while pending:
            finished, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
            while True:
                try:
                    bar(*queue.get_nowait())
                except Empty:
                    break
            for fut in finished:
                try:
                    out = fut.result()
                except BrokenProcessPool:
                    raise LipcalError(
                        "a worker process died (out of memory, killed, or it could not start: a script "
                        "that calls fit_videos needs an if __name__ == '__main__': guard); run with jobs=1 "
                        "(lipcal fit --jobs 1) to see the error in this process") from None
                if "error" in out:
                    _raise_remote(out["error"])
                results[out["index"]] = out
    except BaseException:
        # Ctrl-C or an error: stop every worker now (nothing was written; no orphans left)
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        pool.shutdown(wait=True)
        queue.close()
        queue.join_thread()
    return results


def fit_videos(paths, *, text=None, transcript=None, mm_per_px=None, mouth_width_mm=None, seed=0,
               progress=None, contact_mm=0.5, backend="opencv", jobs=None, **infer_options):
    """Run the whole ``lipcal fit`` pipeline on one or more videos.

    Parameters
    ----------
    paths : sequence of path
        One video with several rates separated by pauses, or one video per rate.
    text : str, optional
        Transcript (every video reads it).
    transcript : path, optional
        File holding the transcript (UTF-8), instead of ``text``.
    mm_per_px : float, optional
        Known scale; else from the rest mouth width and ``mouth_width_mm``
        (default :data:`lipcal.gestures.DEFAULT_MOUTH_WIDTH_MM`).
    seed : int
    progress : callable, optional
        ``progress(stage, done, total)`` with stage ``track``, ``rate``,
        ``gestures``, ``identify``, ``posterior``.
    contact_mm : float
        Aperture (mm) below which the lips touch: those frames are not fitted.
    backend : {"opencv", "torch"}
        The tracker's dense-flow backend (:func:`lipcal.track.track_video`). With
        ``"torch"`` the videos are tracked together in this process, their dense
        requests batched across videos (:func:`lipcal.flow_torch.track_videos`: one
        torch model, on the GPU when there is one, instead of one per worker); the
        rest of the per-video stages go to the ``jobs`` workers as with ``"opencv"``.
        All the videos' gray frames are then held in memory at once.
    jobs : int, optional
        Worker processes for the per-video stages (tracking, rate, gesture fits),
        at most one per video: default the available cores (:func:`available_cores`);
        0 runs them in this process, as does a call from a daemonic process (a
        Dask worker) or from a thread other than the main one. The workers load
        BLAS single-threaded, which makes the gesture fits reproducible: as a
        rule every ``jobs >= 1`` gives the same profile (not always: round-off
        differences between processes can move a fit to another local optimum;
        see the README's limits). In this process that holds only if
        BLAS was loaded single-threaded (``OPENBLAS_NUM_THREADS=1``); otherwise
        the gesture fits' last digits, and through them the profile's, can change
        from call to call.
    **infer_options
        Passed to :func:`lipcal.infer.infer`. ``gain_sd`` defaults to the
        displacements' systematic error: :data:`TRACKING_GAIN_SD` combined with
        :data:`SCALE_SD_MOUTH_WIDTH` unless ``mm_per_px`` is given; ``offset_sd``
        to :data:`RATE_OFFSET_SD`, ``xi_spread_floor`` to :data:`XI_SPREAD_FLOOR`, ``speed_sd`` to
        :data:`SPEED_SD`.

    Returns
    -------
    FitResult

    Raises
    ------
    NotEnoughDataError, ConvergenceError, VideoError, NoFaceFoundError, ...
    """
    from .identify import LipDynamicsIdentifier, compare_libraries

    if getattr(mp.current_process(), "_inheriting", False):
        raise LipcalError("fit_videos was called while a worker process was starting: put the calling "
                          "script's code under if __name__ == '__main__':, or use jobs=1")
    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    if not paths:
        raise ParameterError("give at least one video")
    for p in paths:
        if not p.is_file():
            raise ParameterError(f"{p}: no such video file")
    if text is not None and transcript is not None:
        raise ParameterError("give the transcript as text or as a file, not both")
    if transcript is not None:
        text = read_text(transcript, what="transcript").strip()
    if mm_per_px is not None and mouth_width_mm is not None:
        raise ParameterError("give --mm-per-px or --mouth-width-mm, not both")
    timings = {k: 0.0 for k in ("track", "rate", "gestures", "identify", "posterior")}
    # the displacements' systematic gain error: the tracker's, and the scale's when assumed
    infer_options.setdefault("gain_sd", math.hypot(TRACKING_GAIN_SD,
                                                   0.0 if mm_per_px is not None else SCALE_SD_MOUTH_WIDTH))
    infer_options.setdefault("offset_sd", RATE_OFFSET_SD)
    infer_options.setdefault("xi_spread_floor", XI_SPREAD_FLOOR)
    infer_options.setdefault("speed_sd", SPEED_SD)

    if backend not in ("opencv", "torch"):
        raise ParameterError(f"backend must be 'opencv' or 'torch', got {backend!r}")
    opts = {"text": text, "backend": backend, "mm_per_px": mm_per_px, "mouth_width_mm": mouth_width_mm,
            "contact_mm": contact_mm}
    t_videos = time.perf_counter()
    done = _run_videos(paths, opts, jobs=_jobs(jobs, len(paths)), progress=progress)
    timings["videos"] = time.perf_counter() - t_videos
    cpu = {k: 0.0 for k in ("track", "rate", "gestures")}
    for d in done:
        for k in cpu:
            timings[k] += d["wall"][k]
            cpu[k] += d["cpu"][k]
    tracks = [d["tracks"] for d in done]
    utterances = [d["utterances"] for d in done]
    rate_sources = [d["rate_source"] for d in done]
    scales = [d["scale"] for d in done]
    fits = [d["fits"] for d in done]
    series = [d["series"] for d in done]

    fps = float(np.median([tr.fps for tr in tracks]))
    groups = utterance_groups(utterances, fps=fps)
    fallback = group_gestures(groups, fits, utterances)
    trajectories = {}
    for g in groups:
        for r in REGIONS:
            trajs = []
            for vi, u in g.utterances:
                t, xs, contact = series[vi]
                sel = (t >= u.start - 0.3) & (t <= u.end + 0.3)
                f = fits[vi][r]
                onsets = [h.onset for h in (*f.gestures, *f.rejected) if u.start - 0.3 <= h.onset <= u.end + 0.3]
                trajs += _runs(t, np.where(sel, xs[r], np.nan), ~contact, onsets)
            trajectories[(g.label, r)] = trajs

    sindy_wall, sindy_cpu = {}, {}
    with _stopwatch(sindy_wall, sindy_cpu, "sindy"):
        libraries, sindy = {}, {}
        for r in REGIONS:
            pooled = [tr for (_, rr), trs in trajectories.items() if rr == r for tr in trs]
            try:
                libraries[r] = compare_libraries(pooled, folds=min(5, max(2, len(pooled))))
                sindy[r] = LipDynamicsIdentifier(method="discrete").fit(pooled).equation_
            except LipcalError as exc:
                sindy[r] = f"not identified: {exc}"
    rejected = {}
    for f in fits:
        for r in REGIONS:
            for why, n in f[r].reasons().items():
                rejected.setdefault(r, {}).setdefault(why, 0)
                rejected[r][why] += n
    sc0 = scales[0]
    rest_mm = (sc0.rest_width_px * sc0.mm_per_px) if sc0.rest_width_px else None
    scale = {"mm_per_px": sc0.mm_per_px, "method": "given" if sc0.source == "given" else "mouth_width",
             "mouth_width_mm": sc0.mouth_width_mm, "rest_width_mm": rest_mm}
    extra = {
        "gesture_detection": {"switch_times": "onsets of lipcal.gestures.fit_lips (accepted and rejected)",
                              "rejected": rejected},
        "libraries": {r: {"chosen": c.chosen, "bic_linear": c.bic_linear, "bic_cubic": c.bic_cubic,
                          "heldout_linear_mm": c.heldout_linear, "heldout_cubic_mm": c.heldout_cubic,
                          "cubic_coefficient": c.cubic_coefficient} for r, c in libraries.items()},
        "sindy": sindy,
        "tracking": [{"frames": int(tr.n_frames), "confident": float(tr.valid.mean()), "fps": float(tr.fps)}
                     for tr in tracks],
    }
    rate_source = rate_sources[0] if rate_sources[0] in ("audio", "transcript", "given") else "audio"
    res = fit_trajectories(trajectories, groups, seed=seed, scale=scale, sources=paths, extra_diagnostics=extra,
                           rate_source=rate_source, progress=progress, fallback_gestures=fallback,
                           **infer_options)
    timings["identify"] = res.timings["identify"] + sindy_wall["sindy"]
    timings["posterior"] = res.timings["posterior"]
    cpu["identify"] = res.cpu_timings["identify"] + sindy_cpu["sindy"]
    cpu["posterior"] = res.cpu_timings["posterior"]
    return _replace(res, sindy=sindy, libraries=libraries, gesture_fits=tuple(fits), tracks=tuple(tracks),
                    rejected=rejected, timings=timings, cpu_timings=cpu)
