"""A fit's results as data: the files ``lipcal fit`` keeps beside a profile, its tables, and reading them back.

Beside ``out/p.json`` (:func:`kept_files`; ``p.<video>.*`` per video where there are several):

========================  ===================================================================
``p.tracks.csv``          the tracked lips (:meth:`lipcal.tracking.track.Tracks.to_csv`)
``p.utterances.csv``      the utterances and their rate groups (:func:`lipcal.utterances.write_utterances`)
``p.gestures.csv``        every gesture of every video, accepted or not (:data:`GESTURE_COLUMNS`)
``p.TextGrid``            a Praat TextGrid: utterances, syllable nuclei, each lip's gestures
``p.posterior.npz``       the posterior samples and what a report needs besides the other files
========================  ===================================================================

:class:`FitRecord` holds all of it in memory: built from a
:class:`~lipcal.fit.FitResult` (:meth:`FitRecord.from_fit`) or read back from the files
(:meth:`FitRecord.read`), it is what :func:`lipcal.report.write_report` draws, so a report
drawn after the fit and one redrawn later from the files (``lipcal report``) cannot differ.
Its tables come as rows (:meth:`FitRecord.tables`) or, with pandas, as DataFrames
(:meth:`FitRecord.dataframes`).

Examples
--------
>>> import tempfile, pathlib
>>> from lipcal.fit import fit_observations
>>> from lipcal.infer import observations_from_profile
>>> from lipcal.profile import default_profile, save_profile
>>> res = fit_observations(observations_from_profile(default_profile(), [190.0], n=20))
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> save_profile(res.profile, d / "p.json")
>>> record = FitRecord.from_fit(res)
>>> [p.name for p in record.write(d / "p.json")]
['p.posterior.npz', 'p.gestures.csv']
>>> back = FitRecord.read(d / "p.json")
>>> back.posterior.strategy.label == res.posterior.strategy.label
True
>>> [r["region"] for r in back.tables()["rates"]["rows"]][:2]
['upper_lip', 'lower_lip']
"""

from __future__ import annotations

import csv
import io
import json
import math
import zipfile
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .atomic import atomic_output, atomic_write_bytes
from .errors import LipcalError, ParameterError
from .profile import REGIONS

__all__ = ["GESTURE_COLUMNS", "RECORD_FORMAT", "GestureRow", "VideoRecord", "StepFit", "FitRecord", "KeptFiles",
           "kept_names", "kept_files", "gesture_rows", "write_gestures_csv", "read_gestures_csv", "write_textgrid",
           "write_results", "read_results", "PARAMETERS"]

RECORD_FORMAT = "lipcal-fit-record/1"
"""The ``record_format`` of ``PROFILE.posterior.npz`` (a new number where its arrays change meaning)."""

GESTURE_COLUMNS = ("video", "region", "rate_group", "utterance", "rate_syl_min", "kind", "onset_s", "peak_s",
                   "offset_s", "s_mm", "v_mm_s", "wn_rad_s", "xi", "rmse_mm", "s_sd_mm", "n_frames", "dynamics",
                   "cut_off", "status")
"""Columns of ``PROFILE.gestures.csv``, one row per gesture (docs/inputs.md#gestures-csv)."""

#: What each reported quantity is, and its unit: ``{suffix: (meaning, unit)}``.
PARAMETERS = {
    "lambda": ("speed share (1: keeps its speed as the rate rises, 0: keeps its amplitude)", ""),
    "xi": ("damping ratio", ""),
    "wn": ("natural frequency at the reference rate", "rad/s"),
    "s_ref": ("displacement s at the reference rate", "mm"),
    "v_ref": ("mean speed v at the reference rate", "mm/s"),
    "force_per_mass_ref": ("force per mass F/m at the reference rate", "mm/s^2"),
    "gain": ("measurement gain of the displacements (1: as measured)", ""),
    "value": ("force per mass F/m (one rate: held constant)", "mm/s^2"),
    "slope": ("slope of F/m against rate", "mm/s^2 per syllable/min"),
    "intercept": ("F/m of the line at rate 0", "mm/s^2"),
    "b": ("relative slope of F/m", "per syllable/min"),
    "knee": ("rate at the knee of F/m", "syllables/min"),
    "at_knee": ("F/m at the knee", "mm/s^2"),
    "slope_low": ("slope of F/m below the knee", "mm/s^2 per syllable/min"),
    "slope_high": ("slope of F/m above the knee", "mm/s^2 per syllable/min"),
    "b_low": ("relative slope of F/m below the knee", "per syllable/min"),
    "b_high": ("relative slope of F/m above the knee", "per syllable/min"),
    "d_low": ("relative change of F/m from the reference rate to the slowest", ""),
    "d_high": ("relative change of F/m from the reference rate to the fastest", ""),
    "elasticity_v": ("rate elasticity of the speed, d log v / d log R", ""),
    "elasticity_s": ("rate elasticity of the displacement, d log s / d log R", ""),
}


# ---------------------------------------------------------------- gestures
@dataclass(frozen=True)
class GestureRow:
    """One gesture of one lip in one video, accepted or rejected (a row of ``PROFILE.gestures.csv``).

    Attributes
    ----------
    video : str
    region : str
    rate_group : str
        The rate group of its utterance (``""``: outside every utterance).
    utterance : int or None
        Index of its utterance in the video's utterances (``PROFILE.utterances.csv`` rows, from 0).
    rate_syl_min : float or None
        Its utterance's rate (syllables/min).
    kind : str
        ``opening`` or ``closing``.
    onset_s, peak_s, offset_s : float
        Target change, the response's extremum, the next change (s); ``peak_s`` None if rejected.
    s_mm, v_mm_s : float
        Displacement and mean speed, signed (``v_mm_s`` None if rejected).
    wn_rad_s, xi, rmse_mm, s_sd_mm : float or None
        Its dynamics, its frames' residual and the standard error of ``s`` (None if rejected).
    n_frames : int
    dynamics : str
        ``local`` (its own ``wn``, ``xi``), ``shared`` (its run's) or ``""`` (rejected).
    cut_off : bool or None
    status : str
        ``accepted`` or the reason it was rejected (:data:`lipcal.gestures.REJECTION_REASONS`).
    """

    video: str
    region: str
    rate_group: str
    utterance: int | None
    rate_syl_min: float | None
    kind: str
    onset_s: float
    peak_s: float | None
    offset_s: float
    s_mm: float
    v_mm_s: float | None
    wn_rad_s: float | None
    xi: float | None
    rmse_mm: float | None
    s_sd_mm: float | None
    n_frames: int
    dynamics: str
    cut_off: bool | None
    status: str

    @property
    def accepted(self):
        return self.status == "accepted"

    def to_dict(self):
        return {f.name: getattr(self, f.name) for f in fields(self)}


def gesture_rows(videos, gesture_fits, utterances):
    """Every gesture of every video as :class:`GestureRow` items, in video, region and time order.

    Parameters
    ----------
    videos : sequence of str
        Per video, its name.
    gesture_fits : sequence of dict
        Per video, ``{region: GestureFit}``.
    utterances : sequence of sequence of Utterance
        Per video, with their rate groups.
    """
    from .gestures import Gesture, assign_utterances

    out = []
    for name, fits, utts in zip(videos, gesture_fits, utterances):
        utts = list(utts)
        for r in REGIONS:
            if r not in fits:
                continue
            f = fits[r]
            # a rejected gesture goes to an utterance by the accepted ones' rule (assign_utterances)
            stand_ins = [Gesture(r, g.kind, g.onset, g.onset, g.offset, g.s, 0.0, 0.0, 0.0, 0.0, g.n_frames)
                         for g in f.rejected]
            found = [(g.onset, 0, g, g.utterance) for g in assign_utterances(f.gestures, utts)]
            found += [(g.onset, 1, g, h.utterance) for g, h in zip(f.rejected, assign_utterances(stand_ins, utts))]
            for _, rejected, g, k in sorted(found, key=lambda x: (x[0], x[1])):
                u = utts[k] if k >= 0 else None
                common = dict(video=name, region=r, rate_group=u.group if u else "",
                              utterance=k if u else None, rate_syl_min=float(u.rate) if u else None,
                              kind=g.kind, onset_s=float(g.onset), offset_s=float(g.offset), s_mm=float(g.s),
                              n_frames=int(g.n_frames))
                if rejected:
                    out.append(GestureRow(**common, peak_s=None, v_mm_s=None, wn_rad_s=None, xi=None, rmse_mm=None,
                                          s_sd_mm=None, dynamics="", cut_off=None, status=g.reason))
                else:
                    out.append(GestureRow(**common, peak_s=float(g.peak), v_mm_s=float(g.v), wn_rad_s=float(g.wn),
                                          xi=float(g.xi), rmse_mm=float(g.rmse), s_sd_mm=float(g.s_sd),
                                          dynamics=g.dynamics, cut_off=bool(g.cut_off), status="accepted"))
    return tuple(out)


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else ""
    return str(value)


def write_gestures_csv(path, rows):
    """Write :class:`GestureRow` items as ``PROFILE.gestures.csv`` (UTF-8, empty cells for none), atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(GESTURE_COLUMNS)
    for row in rows:
        w.writerow([_cell(getattr(row, c)) for c in GESTURE_COLUMNS])
    atomic_write_bytes(path, buf.getvalue().encode("utf-8"))


_INT = {"utterance", "n_frames"}
_FLOAT = {"rate_syl_min", "onset_s", "peak_s", "offset_s", "s_mm", "v_mm_s", "wn_rad_s", "xi", "rmse_mm", "s_sd_mm"}


def read_gestures_csv(path):
    """The :class:`GestureRow` items of a gestures CSV written by :func:`write_gestures_csv`.

    Raises
    ------
    ParameterError
        A missing file, or one that is not a lipcal gestures CSV (the message names the row).
    """
    from .textfile import read_text

    text = read_text(path, what="gestures file", hint="lipcal fit writes it beside the profile")
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or tuple(rows[0]) != GESTURE_COLUMNS:
        raise ParameterError(f"{path}: not a lipcal gestures CSV (its header is not {','.join(GESTURE_COLUMNS)})")
    out = []
    for i, raw in enumerate(rows[1:], start=2):
        if not raw:
            continue
        if len(raw) != len(GESTURE_COLUMNS):
            raise ParameterError(f"{path} row {i}: {len(raw)} cells for {len(GESTURE_COLUMNS)} columns")
        rec = dict(zip(GESTURE_COLUMNS, raw))
        try:
            for k in GESTURE_COLUMNS:
                v = rec[k]
                if k in _INT:
                    rec[k] = int(v) if v != "" else None
                elif k in _FLOAT:
                    rec[k] = float(v) if v != "" else None
                elif k == "cut_off":
                    rec[k] = {"true": True, "false": False, "": None}[v]
            if rec["n_frames"] is None or rec["onset_s"] is None or rec["offset_s"] is None or rec["s_mm"] is None:
                raise ValueError("a required cell is empty")
        except (ValueError, KeyError) as exc:
            raise ParameterError(f"{path} row {i}: not a gesture ({exc})") from None
        out.append(GestureRow(**rec))
    return tuple(out)


# ---------------------------------------------------------------- TextGrid
def _utterance_label(u):
    label = f"{u.group or 'ungrouped'}; {u.rate:.1f} syllables/min"
    return f"{label}; {u.text}" if u.text else label


def _gesture_label(g, reason=None):
    text = f"{g.kind} {g.s:+.2f} mm"
    return f"{text}; rejected: {reason}" if reason else text


def _intervals(items, t_max):
    """Non-overlapping ``(start, end, label)`` inside ``[0, t_max]``, in time order."""
    out = []
    for a, b, label in sorted(items):
        a, b = max(0.0, float(a)), min(float(t_max), float(b))
        if out and a < out[-1][1]:
            a = out[-1][1]
        if b - a > 1e-6:
            out.append((a, b, label))
    return out


def write_textgrid(path, *, utterances, nuclei=(), gesture_fits=None, duration=0.0):
    """Write a video's Praat TextGrid (long text format, praatio) atomically.

    Tiers: ``utterances`` (intervals labelled ``group; rate syllables/min[; text]``),
    ``nuclei`` (points at the audio's syllable nuclei, numbered within their utterance),
    and with ``gesture_fits`` ``upper_lip`` and ``lower_lip`` (each target change to the
    next, labelled ``opening +2.31 mm`` or ``... ; rejected: too small``).

    Parameters
    ----------
    path : str or Path
    utterances : sequence of Utterance
    nuclei : array_like
        Times (s).
    gesture_fits : dict, optional
        ``{region: GestureFit}``.
    duration : float
        The recording's duration (s); at least the last time written.
    """
    from praatio import textgrid

    nuclei = np.sort(np.asarray(nuclei, dtype=float).ravel())
    ends = [float(duration)] + [u.end for u in utterances] + ([float(nuclei[-1])] if nuclei.size else [])
    for f in (gesture_fits or {}).values():
        ends += [g.offset for g in (*f.gestures, *f.rejected)]
    t_max = max(ends) if ends else 1.0
    t_max = t_max if t_max > 0 else 1.0
    tg = textgrid.Textgrid()
    utts = _intervals([(u.start, u.end, _utterance_label(u)) for u in utterances], t_max)
    tg.addTier(textgrid.IntervalTier("utterances", utts, 0.0, t_max), reportingMode="error")
    points = []
    for t in nuclei:
        if not 0.0 <= t <= t_max or (points and t - points[-1][0] < 1e-4):
            continue
        k = next((i for i, u in enumerate(utterances) if u.start - 0.05 <= t <= u.end + 0.05), None)
        n = 0 if k is None else 1 + sum(1 for p, lab in points if lab.startswith(f"{k}."))
        points.append((float(t), "-" if k is None else f"{k}.{n}"))
    # the label is "utterance.syllable", both counted as in the CSVs (utterance from 0, syllable from 1)
    tg.addTier(textgrid.PointTier("nuclei", points, 0.0, t_max), reportingMode="error")
    for r in REGIONS:
        f = (gesture_fits or {}).get(r)
        if f is None:
            continue
        items = [(g.onset, g.offset, _gesture_label(g)) for g in f.gestures]
        items += [(g.onset, g.offset, _gesture_label(g, g.reason)) for g in f.rejected]
        tg.addTier(textgrid.IntervalTier(r, _intervals(items, t_max), 0.0, t_max), reportingMode="error")
    with atomic_output(path, suffix=".TextGrid") as tmp:
        tg.save(tmp, format="long_textgrid", includeBlankSpaces=True, reportingMode="error")


# ---------------------------------------------------------------- file names
@dataclass(frozen=True)
class KeptFiles:
    """The files kept beside a profile (:func:`kept_files`).

    Attributes
    ----------
    profile, posterior, gestures : Path
        The profile, ``PROFILE.posterior.npz`` and ``PROFILE.gestures.csv``.
    tracks, utterances, textgrids : tuple of Path
        Per video.
    names : tuple of str
        Per video, the part of the file names that tells the videos apart (``""`` for one video).
    """

    profile: Path
    posterior: Path
    gestures: Path
    tracks: tuple
    utterances: tuple
    textgrids: tuple
    names: tuple


def kept_names(videos=(), tracks=(), n=None):
    """The parts of the kept files' names that tell the videos apart: ``[""]`` for one video.

    From the videos' (else the tracks files') names, made unique with their folder or number.

    Examples
    --------
    >>> kept_names(["a/take.mp4", "b/take.mp4"]), kept_names(["one.mp4"]), kept_names(["x.mp4", "y.mp4"])
    (['a-take', 'b-take'], [''], ['x', 'y'])
    """
    videos, tracks = list(videos or ()), list(tracks or ())
    n = max(len(videos), len(tracks), n or 0)
    if n <= 1:
        return [""]
    files = [Path(v) for v in videos] if videos else [Path(t) for t in tracks]
    if len(files) != n:
        return [str(i + 1) for i in range(n)]
    names = [f.stem for f in files]
    if len(set(names)) < len(names):
        names = [f"{f.parent.name}-{f.stem}" for f in files]
    if len(set(names)) < len(names):
        names = [f"{i + 1}-{f.stem}" for i, f in enumerate(files)]
    return names


def kept_files(profile, names=("",)):
    """Where the files of a fit are kept beside ``profile`` (``p.json`` -> ``p.tracks.csv``, ...).

    Examples
    --------
    >>> k = kept_files("out/p.json", ["a", "b"])
    >>> str(k.posterior), str(k.gestures), [str(p) for p in k.textgrids]
    ('out/p.posterior.npz', 'out/p.gestures.csv', ['out/p.a.TextGrid', 'out/p.b.TextGrid'])
    """
    out = Path(profile)
    stem = out.with_suffix("") if out.suffix.lower() == ".json" else out
    names = tuple(names) or ("",)

    def each(suffix):
        return tuple(Path(f"{stem}.{name}.{suffix}") if name else Path(f"{stem}.{suffix}") for name in names)

    return KeptFiles(profile=out, posterior=Path(f"{stem}.posterior.npz"), gestures=Path(f"{stem}.gestures.csv"),
                     tracks=each("tracks.csv"), utterances=each("utterances.csv"), textgrids=each("TextGrid"),
                     names=names)


# ---------------------------------------------------------------- the record
@dataclass(frozen=True)
class VideoRecord:
    """One video of a fit, as the report draws it.

    Attributes
    ----------
    name : str
    t : ndarray
        Frame times (s).
    displacement : dict of str to ndarray
        Per region, the lip's displacement from rest (mm; NaN where the tracking is not confident).
    fitted : dict of str to ndarray
        Per region, the gesture fits' response (mm; NaN outside their runs).
    utterances : tuple of Utterance
        With their rate groups.
    nuclei : ndarray
        The audio's syllable nuclei (s).
    mm_per_px : float
    """

    name: str
    t: np.ndarray = field(repr=False)
    displacement: dict = field(repr=False)
    fitted: dict = field(repr=False)
    utterances: tuple = ()
    nuclei: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    mm_per_px: float = float("nan")


@dataclass(frozen=True)
class StepFit:
    """A rate group's fitted step response over one of its trajectories (the report's step-response figure).

    Attributes
    ----------
    group, region : str
    method : str
        ``pooled`` (the group's pooled step-response identification) or ``gestures`` (the
        gesture-by-gesture fits, where the pooled one could not resolve the openings).
    t, x : ndarray
        The trajectory's times (s) and displacement (mm).
    used : ndarray of bool
        Frames fitted (not lips touching).
    fit_t, fitted : ndarray
        The fitted response (mm) at times ``fit_t`` (s): the frames, or a finer grid.
    switches : ndarray
        The target changes (s).
    wn, wn_sd, xi, xi_sd : float
        The dynamics and their standard errors (``xi_sd`` 0: held at the value pooled over rates).
    equation : str
    """

    group: str
    region: str
    method: str
    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    used: np.ndarray = field(repr=False)
    fit_t: np.ndarray = field(repr=False)
    fitted: np.ndarray = field(repr=False)
    switches: np.ndarray = field(repr=False)
    wn: float = float("nan")
    wn_sd: float = float("nan")
    xi: float = float("nan")
    xi_sd: float = float("nan")
    equation: str = ""


_STEP_ARRAYS = ("t", "x", "used", "fit_t", "fitted", "switches")


def _video_record(name, tracks, mm_per_px, fits, utterances, nuclei, fitted=None):
    from .fit.workers import series

    _, xs, _ = series(tracks, {"mm_per_px": float(mm_per_px), "mouth_width_mm": None, "contact_mm": 0.5})
    if fitted is None:
        fitted = {r: fits[r].response(tracks.t) for r in REGIONS if fits and r in fits}
    return VideoRecord(name=name, t=np.asarray(tracks.t, dtype=float), displacement=xs, fitted=fitted,
                       utterances=tuple(utterances), nuclei=np.asarray(nuclei, dtype=float), mm_per_px=float(mm_per_px))


def _step_fits(res):
    """Per rate group and region, the trajectory drawn and its fitted response (:class:`StepFit`)."""
    out = []
    for g in res.groups:
        for r in REGIONS:
            ident = res.identification.get((g.label, r))
            trajs = res.trajectories.get((g.label, r), [])
            if ident is not None and trajs and len(trajs) == len(ident.switches_):
                pred = ident.predict(trajs)
                k = max(range(len(trajs)), key=lambda i: trajs[i].t.size)   # the longest trajectory
                tr = trajs[k]
                out.append(StepFit(group=g.label, region=r, method="pooled", t=np.asarray(tr.t, float),
                                   x=np.asarray(tr.x, float), fit_t=np.asarray(tr.t, float),
                                   fitted=np.asarray(pred[k], float),
                                   used=np.asarray(tr.used, bool), switches=np.asarray(ident.switches_[k], float),
                                   wn=float(ident.wn_), wn_sd=float(ident.wn_sd_), xi=float(ident.xi_),
                                   xi_sd=float(ident.xi_sd_), equation=str(ident.equation_)))
                continue
            fit = _gesture_step_fit(res, g, r)
            if fit is not None:
                out.append(fit)
    return tuple(out)


def _gesture_step_fit(res, group, region):
    """A group without a pooled identification: its longest utterance and the gesture fits' response over it."""
    from .fit.observations import gesture_xi

    if not res.gesture_fits or not res.tracks or not group.utterances:
        return None
    vi, u = max(group.utterances, key=lambda vu: vu[1].end - vu[1].start)
    if vi >= len(res.gesture_fits) or region not in res.gesture_fits[vi]:
        return None
    tracks, fit = res.tracks[vi], res.gesture_fits[vi][region]
    mm = res.mm_per_px[vi] if vi < len(res.mm_per_px) else res.profile.data["mm_per_px"]["value"]
    from .fit.workers import series

    _, xs, contact = series(tracks, {"mm_per_px": float(mm), "mouth_width_mm": None, "contact_mm": 0.5})
    sel = (tracks.t >= u.start - 0.3) & (tracks.t <= u.end + 0.3)
    t, x = tracks.t[sel], xs[region][sel]
    fine = np.arange(t[0], t[-1], 0.002) if t.size > 1 else t
    pred = fit.response(fine)
    gests = [h for h in group.gestures.get(region, ())]
    wn = float(np.median([h.wn for h in gests])) if gests else float("nan")
    wn_sd = float(np.std([h.wn for h in gests], ddof=1) / math.sqrt(len(gests))) if len(gests) > 1 else float("nan")
    xi, xi_se = gesture_xi(gests) if gests else (None, None)
    xi = float(np.median([h.xi for h in gests])) if xi is None and gests else (xi if xi is not None else float("nan"))
    switches = np.array([h.onset for h in (*fit.gestures, *fit.rejected) if t.size and t[0] <= h.onset <= t[-1]])
    eq = (f"gesture by gesture: {len(gests)} openings, median wn = {wn:.4g} rad/s, xi = {xi:.3g} "
          "(the pooled identification could not resolve this group's openings)")
    return StepFit(group=group.label, region=region, method="gestures", t=np.asarray(t, float),
                   x=np.asarray(x, float), fit_t=np.asarray(fine, float), fitted=np.asarray(pred, float),
                   used=np.isfinite(x) & ~contact[sel],
                   switches=np.sort(switches), wn=wn, wn_sd=wn_sd, xi=float(xi),
                   xi_sd=float("nan") if xi_se is None else float(xi_se), equation=eq)


def _utterance_index(t, utterances, margin=0.05):
    for i, u in enumerate(utterances):
        if u.start - margin <= t <= u.end + margin:
            return i
    return None


def _missing(path, what):
    return ParameterError(f"{path}: no such file ({what}); lipcal report draws from the files lipcal fit keeps "
                          "beside the profile: fit again with lipcal fit -o to make them")


def _damaged(path, why):
    return ParameterError(f"{path}: damaged or not written by lipcal fit ({why}); fit again with lipcal fit -o "
                          "to make it")


@dataclass(frozen=True)
class FitRecord:
    """What a fit keeps: the profile, the posterior, every video's lips, utterances and nuclei, the gestures.

    The one source of a report (:func:`lipcal.report.write_report`) and of the tables.

    Attributes
    ----------
    profile : lipcal.profile.Profile
    posterior : lipcal.infer.Posterior
    videos : tuple of VideoRecord
    gestures : tuple of GestureRow
    step_fits : tuple of StepFit
    rejected : dict
        Rejected gestures per region and reason: ``{region: {reason: n}}``.
    sindy : dict
        Per region, the discrete SINDy equation of the pooled trajectories.
    libraries : dict
        Per region, the linear/cubic stiffness comparison (the profile's ``diagnostics.libraries``).
    """

    profile: object
    posterior: object
    videos: tuple = ()
    gestures: tuple = ()
    step_fits: tuple = ()
    rejected: dict = field(default_factory=dict)
    sindy: dict = field(default_factory=dict)
    libraries: dict = field(default_factory=dict)

    # -- construction
    @classmethod
    def from_fit(cls, result):
        """The record of a :class:`~lipcal.fit.FitResult` (what ``lipcal fit`` keeps of it)."""
        videos = []
        names = list(result.videos) or [f"video {i + 1}" for i in range(len(result.tracks))]
        for i, tracks in enumerate(result.tracks):
            fits = result.gesture_fits[i] if i < len(result.gesture_fits) else {}
            utts = result.utterances[i] if i < len(result.utterances) else ()
            nuclei = result.nuclei[i] if i < len(result.nuclei) else np.zeros(0)
            mm = (result.mm_per_px[i] if i < len(result.mm_per_px)
                  else result.profile.data["mm_per_px"]["value"] or 1.0)
            videos.append(_video_record(names[i], tracks, mm, fits, utts, nuclei))
        rows = gesture_rows(names, result.gesture_fits, result.utterances) if result.utterances else ()
        diag = result.profile.data.get("diagnostics", {})
        libraries = diag.get("libraries") or {
            r: {"chosen": c.chosen, "bic_linear": c.bic_linear, "bic_cubic": c.bic_cubic,
                "heldout_linear_mm": c.heldout_linear, "heldout_cubic_mm": c.heldout_cubic,
                "cubic_coefficient": c.cubic_coefficient} for r, c in result.libraries.items()}
        return cls(profile=result.profile, posterior=result.posterior, videos=tuple(videos), gestures=rows,
                   step_fits=_step_fits(result), rejected=_rejected(rows, result.rejected),
                   sindy=dict(diag.get("sindy") or result.sindy), libraries=dict(libraries))

    @classmethod
    def read(cls, profile):
        """The record kept beside ``profile`` by ``lipcal fit`` (no refitting).

        Raises
        ------
        ParameterError
            A kept file is missing or damaged: the message names it.
        ProfileError
            The profile itself is missing or invalid.
        """
        from .infer import Posterior
        from .profile import load_profile
        from .tracking.track import Tracks
        from .utterances import read_utterances, utterances_from_spans

        prof = load_profile(profile)
        kept = kept_files(profile)
        arrays = _read_npz(kept.posterior)
        try:
            meta = json.loads(str(arrays["record.meta"]))
            if meta.get("format") != RECORD_FORMAT:
                raise ValueError(f"format {meta.get('format')!r}, not {RECORD_FORMAT!r}")
            names, kept_as = list(meta["videos"]), list(meta["kept_names"])
            scales = [float(x) for x in meta["mm_per_px"]]
            steps = list(meta["step_fits"])
            post_arrays = {k[len("posterior."):]: v for k, v in arrays.items() if k.startswith("posterior.")}
        except (KeyError, ValueError, TypeError) as exc:
            raise _damaged(kept.posterior, f"{type(exc).__name__}: {exc}") from None
        try:
            post = Posterior.from_arrays(post_arrays)
        except LipcalError as exc:
            raise _damaged(kept.posterior, str(exc)) from None
        kept = kept_files(profile, kept_as) if names else kept
        videos = []
        for i, name in enumerate(names):
            for path, what in ((kept.tracks[i], "the tracked lips"), (kept.utterances[i], "the utterances")):
                if not path.is_file():
                    raise _missing(path, what)
            tracks = Tracks.from_csv(kept.tracks[i])
            utts = utterances_from_spans(read_utterances(kept.utterances[i]), path=kept.utterances[i])
            try:
                fitted = {r: np.asarray(arrays[f"video.{i}.fitted.{r}"], dtype=float) for r in REGIONS}
                nuclei = np.asarray(arrays[f"video.{i}.nuclei"], dtype=float)
            except KeyError as exc:
                raise _damaged(kept.posterior, f"no {exc} for video {i + 1}") from None
            if any(v.shape != tracks.t.shape for v in fitted.values()):
                raise ParameterError(f"{kept.tracks[i]}: {tracks.n_frames} frames, but {kept.posterior} has the "
                                     "fitted curves of another number: these files are not from one fit; fit again")
            videos.append(_video_record(name, tracks, scales[i], None, utts, nuclei, fitted=fitted))
        if not kept.gestures.is_file():
            raise _missing(kept.gestures, "the per-gesture table")
        rows = read_gestures_csv(kept.gestures)
        step_fits = []
        try:
            for k, m in enumerate(steps):
                a = {n: np.asarray(arrays[f"step.{k}.{n}"]) for n in _STEP_ARRAYS}
                step_fits.append(StepFit(group=m["group"], region=m["region"], method=m["method"],
                                         t=a["t"].astype(float), x=a["x"].astype(float),
                                         fit_t=a["fit_t"].astype(float), fitted=a["fitted"].astype(float),
                                         used=a["used"].astype(bool),
                                         switches=a["switches"].astype(float), wn=_num(m["wn"]),
                                         wn_sd=_num(m["wn_sd"]), xi=_num(m["xi"]), xi_sd=_num(m["xi_sd"]),
                                         equation=m["equation"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise _damaged(kept.posterior, f"step fit: {type(exc).__name__}: {exc}") from None
        diag = prof.data.get("diagnostics", {})
        return cls(profile=prof, posterior=post, videos=tuple(videos), gestures=rows, step_fits=tuple(step_fits),
                   rejected=_rejected(rows, diag.get("gesture_detection", {}).get("rejected", {})),
                   sindy=dict(diag.get("sindy") or {}), libraries=dict(diag.get("libraries") or {}))

    # -- files
    def write(self, profile, *, names=None):
        """Write the posterior file and the gestures CSV beside ``profile`` (and each video's tracks,
        utterances and TextGrid where ``names`` are given: ``lipcal fit`` writes those as it goes).

        Returns
        -------
        list of Path
            The files written.
        """
        kept = kept_files(profile, names if names is not None else kept_names(n=len(self.videos)))
        written = [kept.posterior, kept.gestures]
        atomic_write_bytes(kept.posterior, self._npz_bytes(kept.names))
        write_gestures_csv(kept.gestures, self.gestures)
        return written

    def _npz_bytes(self, names):
        arrays = {f"posterior.{k}": v for k, v in self.posterior.to_arrays().items()}
        for i, v in enumerate(self.videos):
            for r in REGIONS:
                arrays[f"video.{i}.fitted.{r}"] = np.asarray(v.fitted.get(r, np.full(v.t.shape, np.nan)), float)
            arrays[f"video.{i}.nuclei"] = np.asarray(v.nuclei, dtype=float)
        steps = []
        for k, s in enumerate(self.step_fits):
            for n in _STEP_ARRAYS:
                arrays[f"step.{k}.{n}"] = np.asarray(getattr(s, n))
            steps.append({"group": s.group, "region": s.region, "method": s.method, "wn": _js(s.wn),
                          "wn_sd": _js(s.wn_sd), "xi": _js(s.xi), "xi_sd": _js(s.xi_sd), "equation": s.equation})
        meta = {"format": RECORD_FORMAT, "videos": [v.name for v in self.videos], "kept_names": list(names),
                "mm_per_px": [float(v.mm_per_px) for v in self.videos], "step_fits": steps}
        arrays["record.meta"] = np.array(json.dumps(meta, ensure_ascii=False))
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        return buf.getvalue()

    # -- tables
    def tables(self):
        """The record's tables: ``{name: {"columns": [...], "units": {...}, "rows": [dict, ...]}}``.

        ``gestures`` (:data:`GESTURE_COLUMNS`), ``utterances``, ``nuclei``, ``rates`` (per
        rate group and region: the rate, and ``s``, ``v``, ``wn``, ``F/m`` there, each as
        posterior median and 95% interval) and ``parameters`` (every sampled and derived
        quantity in natural units, median and 95% interval, with its mean and sd).
        """
        return {"gestures": _table(GESTURE_COLUMNS, [g.to_dict() for g in self.gestures]),
                "utterances": self._utterance_table(), "nuclei": self._nuclei_table(),
                "rates": self._rate_table(), "parameters": self._parameter_table()}

    def dataframes(self):
        """:meth:`tables` as pandas DataFrames: ``{name: DataFrame}``.

        Raises
        ------
        ParameterError
            pandas is not installed (``pip install 'lipcal[tables]'``).
        """
        try:
            import pandas as pd
        except ImportError:
            raise ParameterError("tables as DataFrames need pandas, which is not installed: pip install "
                                 "'lipcal[tables]' (or pandas); the same tables are in the CSV files "
                                 "lipcal fit keeps beside the profile") from None
        return {name: pd.DataFrame(t["rows"], columns=t["columns"]) for name, t in self.tables().items()}

    def _utterance_table(self):
        cols = ("video", "utterance", "start_s", "end_s", "syllables", "rate_syl_min", "rate_group", "source", "text")
        rows = [{"video": v.name, "utterance": i, "start_s": u.start, "end_s": u.end, "syllables": u.syllables,
                 "rate_syl_min": u.rate, "rate_group": u.group, "source": u.source, "text": u.text}
                for v in self.videos for i, u in enumerate(v.utterances)]
        return _table(cols, rows)

    def _nuclei_table(self):
        cols = ("video", "time_s", "utterance")
        rows = [{"video": v.name, "time_s": float(t), "utterance": _utterance_index(t, v.utterances)}
                for v in self.videos for t in v.nuclei]
        return _table(cols, rows)

    def _rate_table(self):
        post, prof = self.posterior, self.profile
        cols = ["rate_group", "region", "rate_syl_min", "rate_lo", "rate_hi", "gestures"]
        quantities = (("s", "s_mm"), ("v", "v_mm_s"), ("wn", "wn_rad_s"), ("force_per_mass", "force_per_mass_mm_s2"))
        for _, name in quantities:
            cols += [name, f"{name}_lo", f"{name}_hi"]
        rows = []
        records = prof.data.get("rates", [])
        rates = np.array([rec["rate"]["mean"] for rec in records], dtype=float)
        if not rates.size:
            return _table(cols, rows)
        predicted = {r: post.predict(r, rates) for r in post.regions}
        for i, rec in enumerate(records):
            for r in post.regions:
                lo, hi = rec["rate"]["ci95"]
                row = {"rate_group": rec["label"], "region": r, "rate_syl_min": rec["rate"]["mean"], "rate_lo": lo,
                       "rate_hi": hi, "gestures": rec.get(r, {}).get("gestures")}
                for k, (_, name) in enumerate(quantities):
                    q = np.nanquantile(predicted[r][k][:, i], [0.5, 0.025, 0.975])
                    row[name], row[f"{name}_lo"], row[f"{name}_hi"] = (float(x) for x in q)
                rows.append(row)
        return _table(cols, rows)

    def _parameter_table(self):
        cols = ("parameter", "region", "quantity", "meaning", "unit", "median", "lo", "hi", "mean", "sd")
        rows = []
        ref = self.posterior.reference_rate
        for name, x in self.posterior.quantities().items():
            region, _, what = name.rpartition(".")
            meaning, unit = PARAMETERS.get(what, (what, ""))
            if "reference rate" in meaning:
                meaning = meaning.replace("reference rate", f"reference rate ({ref:.0f} syllables/min)")
            x = np.asarray(x, dtype=float)
            x = x[np.isfinite(x)]
            med, lo, hi = (float(v) for v in np.quantile(x, [0.5, 0.025, 0.975])) if x.size else (math.nan,) * 3
            if name == "lambda" and name in self.posterior.estimates:   # bounded: its highest-density interval
                lo, hi = self.posterior.estimates[name].lo, self.posterior.estimates[name].hi
            rows.append({"parameter": name, "region": region, "quantity": what, "meaning": meaning, "unit": unit,
                         "median": med, "lo": lo, "hi": hi, "mean": float(x.mean()) if x.size else math.nan,
                         "sd": float(x.std(ddof=1)) if x.size > 1 else math.nan})
        return _table(cols, rows)


def _rejected(rows, fallback):
    """Counts of the rejected gestures per region and reason, from the rows (else as recorded)."""
    if not rows:
        return {r: dict(v) for r, v in (fallback or {}).items()}
    out = {}
    for g in rows:
        if not g.accepted:
            out.setdefault(g.region, {}).setdefault(g.status, 0)
            out[g.region][g.status] += 1
    return out


def _table(columns, rows):
    return {"columns": list(columns), "rows": list(rows)}


def _js(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _num(x):
    return float("nan") if x is None else float(x)


def _read_npz(path):
    path = Path(path)
    if not path.is_file():
        raise _missing(path, "the posterior samples")
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise _damaged(path, f"{type(exc).__name__}: {exc}") from None


def write_results(result, profile):
    """Write everything ``lipcal fit`` keeps beside ``profile`` from a :class:`~lipcal.fit.FitResult`.

    Each video's tracks, utterances and TextGrid, the gestures CSV and the posterior
    file (the profile itself: :func:`lipcal.profile.save_profile`). Returns the paths written.
    """
    from .utterances import write_utterances

    record = FitRecord.from_fit(result)
    kept = kept_files(profile, kept_names(result.videos, n=len(result.tracks)))
    written = []
    for i, tracks in enumerate(result.tracks):
        tracks.to_csv(kept.tracks[i])
        written.append(kept.tracks[i])
        if i < len(result.utterances):
            write_utterances(kept.utterances[i], result.utterances[i])
            fits = result.gesture_fits[i] if i < len(result.gesture_fits) else None
            write_textgrid(kept.textgrids[i], utterances=result.utterances[i],
                           nuclei=result.nuclei[i] if i < len(result.nuclei) else (), gesture_fits=fits,
                           duration=float(tracks.t[-1]) + 1.0 / max(float(tracks.fps), 1.0))
            written += [kept.utterances[i], kept.textgrids[i]]
    return written + record.write(profile, names=kept.names)


def read_results(profile):
    """:meth:`FitRecord.read`: the record kept beside ``profile``."""
    return FitRecord.read(profile)
