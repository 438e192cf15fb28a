"""The ``lipcal fit`` pipeline: video -> tracks -> rate -> gestures -> identification -> posterior -> profile.

:func:`fit_videos` runs everything; :func:`fit_trajectories` starts at the
identification with trajectories (the synthesizer's curves, tracks from elsewhere),
:func:`fit_from_gestures` with gestures already measured (their ``s`` and ``v`` as
given), :func:`fit_observations` with per-rate summaries. The stages are described in
:mod:`lipcal.fit`.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import LipcalError, NotEnoughDataError, ParameterError
from ..model import viscoelastic as ve
from ..profile import REGIONS, Estimate, Profile
from ..textfile import read_text
from .assemble import build_profile, null_non_finite, posterior_diagnostics, range_warnings
from .budget import RATE_OFFSET_SD, SCALE_SD_MOUTH_WIDTH, SPEED_SD, TRACKING_GAIN_SD, XI_SPREAD_FLOOR
from .grouping import MIN_GESTURES, RateGroup, group_gestures, groups_with_gestures, rate_labels, utterance_groups
from .observations import (
    gesture_xi,
    gestures_from_identification,
    observation_from_gesture_fits,
    observation_from_steps,
    observations_for,
    pooled_xi,
    robust_openings,
)
from .stopwatch import stopwatch
from .workers import resolve_jobs, run_videos

__all__ = ["FitResult", "fit_observations", "fit_from_gestures", "fit_trajectories", "fit_videos"]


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
        Per video: :class:`~lipcal.tracking.track.Tracks` (video only).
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
    videos : tuple of str
        Per video (video only): its name, the path given (the tracks file's without a video).
    utterances : tuple
        Per video: its :class:`~lipcal.rate.Utterance` items, each with the rate group it went to.
    nuclei : tuple of ndarray
        Per video: the syllable nuclei of its audio (s; :func:`lipcal.rate.syllable_nuclei`),
        empty without audio; the report draws them over the trajectories.
    mm_per_px : tuple of float
        Per video: the scale its displacements were measured in.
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
    videos: tuple = ()
    utterances: tuple = ()
    nuclei: tuple = ()
    mm_per_px: tuple = ()

    def dataframes(self):
        """The fit's tables as pandas DataFrames (needs pandas: ``pip install 'lipcal[tables]'``).

        See :meth:`lipcal.results.FitRecord.dataframes`: ``gestures``, ``utterances``,
        ``nuclei``, ``rates`` and ``parameters``.
        """
        from ..results import FitRecord

        return FitRecord.from_fit(self).dataframes()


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
    from ..infer import infer

    obs = tuple(observations)
    if groups is None:
        rates = sorted({o.rate for o in obs})
        labels = rate_labels(len(rates))
        groups = tuple(RateGroup(label=lab, utterances=(), rate=Estimate.exact(r), start=0.0, end=1.0,
                                 syllables=1, gestures={}) for lab, r in zip(labels, rates))
    cb = None if progress is None else (lambda done, total: progress("posterior", done, total))
    wall, cpu = {}, {}
    with stopwatch(wall, cpu, "posterior"):
        post = infer(obs, seed=seed, progress=cb, **infer_options)
    diag = {"posterior": posterior_diagnostics(post),
            "observations": [{"region": o.region, "rate": o.rate, "s": o.s, "v": o.v, "s_se": o.s_se,
                              "v_se": o.v_se, "corr": o.corr, "n": o.n, "xi": o.xi, "xi_se": o.xi_se}
                             for o in obs]}
    warnings = range_warnings(groups)
    if post.single_rate:
        warnings.append(post.strategy.note)
    if extra_diagnostics:
        diag.update(extra_diagnostics)
        warnings = list(extra_diagnostics.get("warnings", [])) + warnings
    diag, missing = null_non_finite(diag)
    warnings += [f"{path} could not be computed: recorded as null" for path in missing]
    diag["warnings"] = warnings
    profile = build_profile(post, groups, scale=scale, diagnostics=diag, sources=list(sources), seed=seed,
                             rate_source=rate_source)
    return FitResult(profile=profile, posterior=post, groups=tuple(groups), observations=obs,
                     warnings=tuple(warnings), timings=wall, cpu_timings=cpu)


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
    groups, warnings = groups_with_gestures(gv, uv, fps=fps)
    xi_obs, ident = {}, {}
    for g in groups:
        for r in REGIONS:
            xi_obs[(g.label, r)] = gesture_xi(g.gestures[r])
    if trajectories:
        ident = _identify(groups, trajectories)
        for key, est in ident.items():
            xi_obs[key] = (float(np.clip(est.xi_, *ve.XI_BOUNDS)), float(max(est.xi_sd_, 1e-3)))
    obs = observations_for(groups, xi_obs)
    extra = {"warnings": warnings, "gestures": _gesture_diagnostics(groups)}
    res = fit_observations(obs, groups=groups, seed=seed, scale=scale, sources=sources, extra_diagnostics=extra,
                           rate_source=rate_source, progress=progress, **infer_options)
    return replace(res, identification=ident)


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
    from ..identify import LipDynamicsIdentifier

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
    from ..identify import LipDynamicsIdentifier

    fallback_gestures = fallback_gestures or {}

    wall, cpu = {}, {}
    with stopwatch(wall, cpu, "identify"):
        free = _identify(groups, trajectories)
        if progress is not None:
            progress("identify", 1, 2)
        xi_pooled = {r: pooled_xi(free, r) for r in REGIONS}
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
            gests[r] = (() if e is None
                        else gestures_from_identification(e, trajectories[(g.label, r)], r, min_amplitude_mm))
            if g.utterances:
                # a CV opening lies inside its utterance; an opening after the last syllable is
                # the return to rest, which the model's s is not
                spans = [(u.start, u.end) for _, u in g.utterances]
                gests[r] = tuple(x for x in gests[r] if any(a <= x.onset <= b for a, b in spans))
            if len(gests[r]) < MIN_GESTURES and (g.label, r) in fallback_gestures:
                gests[r] = robust_openings(fallback_gestures[(g.label, r)], min_amplitude_mm)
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
                xi, xi_se = gesture_xi(gs)
                obs.append(observation_from_gesture_fits(r, g, gs, xi, xi_se))
                continue
            e_free = free[(g.label, r)]
            xi_obs = ((float(np.clip(e_free.xi_, *ve.XI_BOUNDS)), float(max(e_free.xi_sd_, 1e-3)))
                      if np.isfinite(e_free.xi_sd_) else None)
            obs.append(observation_from_steps(r, g, g.gestures[r], final[(g.label, r)], xi_obs))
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
    return replace(res, identification=final, trajectories=dict(trajectories),
                    timings={**res.timings, **wall}, cpu_timings={**res.cpu_timings, **cpu})


def _runs(t, x, ok, switch_times, *, min_frames=8):
    """Trajectories: runs of finite frames, switches at the given times, ``ok`` as the mask."""
    from ..identify import Trajectory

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


def _outputs(name, given, n):
    given = [given] if isinstance(given, (str, Path)) else list(given)
    if len(given) != n:
        raise ParameterError(f"{name}: {len(given)} paths for {n} video(s); give one per video")
    return [Path(p) for p in given]


def _inputs(paths, tracks, utterances, tier):
    """The videos, given tracks and given utterance spans, one entry per video (None where not given), checked.

    Returns ``(paths, tracks, spans, sources)``, sources being the files to hash into the provenance.
    """
    from ..tracking.importers import read_tracks
    from ..tracking.track import Tracks
    from ..tracking.video import probe
    from ..utterances import read_utterances

    def listed(x):
        return [] if x is None else [x] if isinstance(x, (str, Path, Tracks)) else list(x)

    paths = [Path(p) for p in listed(paths)]
    tracks, utterances = listed(tracks), listed(utterances)
    n = max(len(paths), len(tracks), len(utterances))
    if n == 0:
        raise ParameterError("give at least one video (or its tracks and utterances files)")
    for name, given in (("videos", paths), ("tracks files", tracks), ("utterances files", utterances)):
        if given and len(given) != n:
            raise ParameterError(f"{len(given)} {name} for {n} video(s); give one of each per video, in one order")
    for p in paths:
        if not p.is_file():
            raise ParameterError(f"{p}: no such video file")
    if not paths:
        missing = [what for what, given in (("--tracks", tracks), ("--utterances", utterances)) if not given]
        if missing:
            raise ParameterError(f"without a video give both its tracks and its utterances ({' and '.join(missing)} "
                                 "missing): the video is needed to track the lips and to hear the speech")
        paths = [None] * n
    infos = [None if p is None else probe(p) for p in paths]
    out_tracks = []
    for i, tr in enumerate(tracks or [None] * n):
        if tr is not None and not isinstance(tr, Tracks):
            info = infos[i]
            tr = read_tracks(tr, fps=None if info is None else info.fps,
                             frame_size=None if info is None else (info.width, info.height))
        if tr is not None and infos[i] is not None and abs(tr.n_frames - infos[i].n_frames) > 1:
            raise ParameterError(f"{tracks[i]}: {tr.n_frames} frames of tracks for {infos[i].n_frames} frames of "
                                 f"{paths[i]}; give the tracks of this video")
        out_tracks.append(tr)
    spans = []
    for i, u in enumerate(utterances or [None] * n):
        if u is not None and isinstance(u, (str, Path)):
            duration = (infos[i].duration if infos[i] is not None
                        else float(out_tracks[i].t[-1]) + 1.0 / max(out_tracks[i].fps, 1.0))
            u = read_utterances(u, tier=tier, duration=duration)
        spans.append(None if u is None else tuple(u))
    sources = [p for p in paths if p is not None] + [Path(x) for x in (*tracks, *utterances)
                                                      if isinstance(x, (str, Path))]
    return paths, (out_tracks if tracks else None), (spans if utterances else None), sources


def fit_videos(paths=(), *, tracks=None, utterances=None, utterance_tier=None, keep_tracks=None,
               keep_utterances=None, keep_gestures=None, keep_textgrids=None, text=None, transcript=None,
               mm_per_px=None, mouth_width_mm=None, seed=0, progress=None, contact_mm=0.5, backend="opencv",
               jobs=None, **infer_options):
    """Run the whole ``lipcal fit`` pipeline on one or more videos.

    Parameters
    ----------
    paths : path or sequence of path
        One video with several rates separated by pauses, or one video per rate. May be
        empty where ``tracks`` and ``utterances`` are given for every video.
    tracks : sequence of path or Tracks, optional
        Per video, tracks made earlier (a CSV of :func:`lipcal.tracking.importers.read_tracks`:
        lipcal's, OpenFace 2.0's or MediaPipe's), instead of tracking the video; the video
        is then needed only for its audio, and not at all with ``utterances``.
    utterances : sequence of path or sequence of Span, optional
        Per video, the utterances (:func:`lipcal.utterances.read_utterances`: CSV, JSON or
        TextGrid) instead of finding them in the audio.
    utterance_tier : str, optional
        The TextGrid tier of the utterances.
    keep_tracks, keep_utterances : sequence of path, optional
        Per video, where to write its tracks CSV and its utterances CSV as soon as each is
        known, so that a fit that fails later keeps them (``lipcal fit`` writes them
        beside the profile).
    keep_gestures : path, optional
        Where to write the per-gesture CSV (:func:`lipcal.results.write_gestures_csv`) as
        soon as the gestures are fitted.
    keep_textgrids : sequence of path, optional
        Per video, where to write its Praat TextGrid (:func:`lipcal.results.write_textgrid`:
        utterances, syllable nuclei, gestures) as soon as the utterances are known, and
        again with the gestures.
    text : str, optional
        Transcript (every video reads it).
    transcript : path, optional
        File holding the transcript (UTF-8), instead of ``text``.
    mm_per_px : float, optional
        Known scale; else from the rest mouth width and ``mouth_width_mm``
        (default :data:`lipcal.scale.DEFAULT_MOUTH_WIDTH_MM`).
    seed : int
    progress : callable, optional
        ``progress(stage, done, total)`` with stage ``track``, ``rate``,
        ``gestures``, ``identify``, ``posterior``.
    contact_mm : float
        Aperture (mm) below which the lips touch: those frames are not fitted.
    backend : {"opencv", "torch"}
        The tracker's dense-flow backend (:func:`lipcal.tracking.track.track_video`). With
        ``"torch"`` the videos are tracked together in this process, their dense
        requests batched across videos (:func:`lipcal.tracking.batch.track_videos`: one
        torch model, on the GPU when there is one, instead of one per worker); the
        rest of the per-video stages go to the ``jobs`` workers as with ``"opencv"``.
        All the videos' gray frames are then held in memory at once.
    jobs : int, optional
        Worker processes for the per-video stages (each video's tracking and rate side
        by side, then its gesture fits stretch by stretch, one stretch per run of
        utterances of one rate group): default the available cores (:func:`available_cores`);
        0 runs them in this process, as does a call from a daemonic process (a
        Dask worker) or from a thread other than the main one. The workers load
        BLAS single-threaded, which makes the gesture fits reproducible: as a
        rule every ``jobs >= 1`` gives the same profile (not always: round-off
        differences between processes can move a fit to another local optimum;
        docs/limitations.md#reproducibility). In this process that holds only if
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
    from ..identify import LipDynamicsIdentifier, compare_libraries

    if getattr(mp.current_process(), "_inheriting", False):
        raise LipcalError("fit_videos was called while a worker process was starting: put the calling "
                          "script's code under if __name__ == '__main__':, or use jobs=0")
    if text is not None and transcript is not None:
        raise ParameterError("give the transcript as text or as a file, not both")
    if transcript is not None:
        text = read_text(transcript, what="transcript").strip()
    if mm_per_px is not None and mouth_width_mm is not None:
        raise ParameterError("give --mm-per-px or --mouth-width-mm, not both")
    if backend not in ("opencv", "torch"):
        raise ParameterError(f"backend must be 'opencv' or 'torch', got {backend!r}")
    jobs = resolve_jobs(jobs)
    paths, given_tracks, given_spans, sources = _inputs(paths, tracks, utterances, utterance_tier)
    timings = {k: 0.0 for k in ("track", "rate", "gestures", "identify", "posterior")}
    # the displacements' systematic gain error: the tracker's, and the scale's when assumed
    infer_options.setdefault("gain_sd", math.hypot(TRACKING_GAIN_SD,
                                                   0.0 if mm_per_px is not None else SCALE_SD_MOUTH_WIDTH))
    infer_options.setdefault("offset_sd", RATE_OFFSET_SD)
    infer_options.setdefault("xi_spread_floor", XI_SPREAD_FLOOR)
    infer_options.setdefault("speed_sd", SPEED_SD)
    opts = {"text": text, "backend": backend, "mm_per_px": mm_per_px, "mouth_width_mm": mouth_width_mm,
            "contact_mm": contact_mm}
    t_videos = time.perf_counter()
    on_tracks = on_utterances = None
    if keep_tracks is not None:
        keep_tracks = _outputs("keep_tracks", keep_tracks, len(paths))
        on_tracks = lambda i, tr: tr.to_csv(keep_tracks[i])  # noqa: E731
    if keep_utterances is not None:
        from ..utterances import write_utterances

        keep_utterances = _outputs("keep_utterances", keep_utterances, len(paths))
        on_utterances = lambda i, utts: write_utterances(keep_utterances[i], utts)  # noqa: E731
    names = _video_names(paths, tracks, len(paths))
    durations = [_duration(p, None if given_tracks is None else given_tracks[i]) for i, p in enumerate(paths)]
    on_rate = None
    if keep_textgrids is not None:
        from ..results import write_textgrid

        keep_textgrids = _outputs("keep_textgrids", keep_textgrids, len(paths))
        on_rate = lambda i, utts, nuclei: write_textgrid(  # noqa: E731
            keep_textgrids[i], utterances=utts, nuclei=nuclei, duration=durations[i])
    if keep_gestures is not None:
        keep_gestures = Path(keep_gestures)
    done = run_videos(paths, opts, jobs=jobs, progress=progress, tracks=given_tracks,
                      spans=given_spans, on_tracks=on_tracks, on_utterances=on_utterances, on_rate=on_rate)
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
    labels = {(vi, u): g.label for g in groups for vi, u in g.utterances}
    grouped = tuple(tuple(replace(u, group=labels[(vi, u)]) for u in utts) for vi, utts in enumerate(utterances))
    nuclei = tuple(d["nuclei"] for d in done)
    if keep_gestures is not None or keep_textgrids is not None:
        from ..results import gesture_rows, write_gestures_csv, write_textgrid

        if keep_gestures is not None:
            write_gestures_csv(keep_gestures, gesture_rows(names, fits, grouped))
        for i in range(len(paths) if keep_textgrids is not None else 0):
            write_textgrid(keep_textgrids[i], utterances=grouped[i], nuclei=nuclei[i], gesture_fits=fits[i],
                           duration=max(durations[i], float(tracks[i].t[-1]) + 1.0 / max(tracks[i].fps, 1.0)))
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
    with stopwatch(sindy_wall, sindy_cpu, "sindy"):
        libraries, sindy = {}, {}
        for r in REGIONS:
            pooled = [(lab, tr) for (lab, rr), trs in trajectories.items() if rr == r for tr in trs]
            trs = [tr for _, tr in pooled]
            try:     # each rate group its own linear dynamics (wn changes with rate), one shared x^3
                libraries[r] = compare_libraries(trs, groups=[lab for lab, _ in pooled])
            except LipcalError:
                pass   # too few gestures to compare: no entry
            try:
                sindy[r] = LipDynamicsIdentifier(method="discrete").fit(trs).equation_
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
        # seams: where a video's tracking was cut to be tracked side by side (s; in its pauses)
        "tracking": [{"frames": int(tr.n_frames), "confident": float(tr.valid.mean()), "fps": float(tr.fps),
                      "seams_s": [float(tr.t[np.searchsorted(tr.frame, f)]) for f in d.get("seams", ())]}
                     for tr, d in zip(tracks, done)],
        # per video and utterance: syllables the audio counted, removed as outside the lips' speech span
        "rate_witness": [d.get("witness") for d in done],
    }
    rate_source = rate_sources[0] if rate_sources[0] in ("audio", "transcript", "given") else "audio"
    res = fit_trajectories(trajectories, groups, seed=seed, scale=scale, sources=sources, extra_diagnostics=extra,
                           rate_source=rate_source, progress=progress, fallback_gestures=fallback,
                           **infer_options)
    timings["identify"] = res.timings["identify"] + sindy_wall["sindy"]
    timings["posterior"] = res.timings["posterior"]
    cpu["identify"] = res.cpu_timings["identify"] + sindy_cpu["sindy"]
    cpu["posterior"] = res.cpu_timings["posterior"]
    return replace(res, sindy=sindy, libraries=libraries, gesture_fits=tuple(fits), tracks=tuple(tracks),
                    rejected=rejected, timings=timings, cpu_timings=cpu, videos=tuple(names), utterances=grouped,
                    nuclei=nuclei, mm_per_px=tuple(float(sc.mm_per_px) for sc in scales))


def _video_names(paths, tracks, n):
    """Each video's name: its path as given, else its tracks file's."""
    given = [] if tracks is None else [tracks] if isinstance(tracks, (str, Path)) else list(tracks)
    out = []
    for i in range(n):
        if paths[i] is not None:
            out.append(str(paths[i]))
        elif i < len(given) and isinstance(given[i], (str, Path)):
            out.append(str(given[i]))
        else:
            out.append(f"video {i + 1}")
    return out


def _duration(path, tracks):
    """A video's duration (s): the container's, else its tracks' (0 when neither is known yet)."""
    from ..tracking.video import probe

    if path is not None:
        try:
            return float(probe(path).duration)
        except LipcalError:
            pass
    if tracks is not None and tracks.n_frames:
        return float(tracks.t[-1]) + 1.0 / max(float(tracks.fps), 1.0)
    return 0.0
