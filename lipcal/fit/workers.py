"""The per-video stages of ``lipcal fit`` (tracking, rate, gesture fits), in this process or in workers.

Workers are spawned processes that load BLAS single-threaded
(:func:`lipcal.blas.single_threaded_blas_env`): the gesture fits' local optima then do
not depend on how many threads a process happens to get.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import threading
from dataclasses import replace

import numpy as np

from ..blas import one_blas_thread, single_threaded_blas_env
from ..errors import LipcalError, ParameterError
from ..profile import REGIONS
from .stopwatch import stopwatch

__all__ = ["available_cores", "resolve_jobs", "track_task", "piece_task", "tracking_seams", "rate_task", "nuclei_of",
           "fit_task", "series", "witness",
           "fit_spans", "merge_fits", "run_videos", "run_tasks", "track_together", "StageProgress"]


def available_cores():
    """CPU cores this process may run on (its affinity mask, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def resolve_jobs(jobs):
    """Worker processes for the per-video stages; 0 means in this process.

    ``None`` (default): the available cores (a video's tracking, rate and stretches
    of gesture fits are separate tasks, so even one video uses them). In a daemonic process (a Dask or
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
    return int(jobs)


def track_task(index, path, opts, report=None):
    """Stage 1 of one video: its unsmoothed tracks (a worker's task).

    Unsmoothed: the step-response fit is the model-based smoother, and the tracker's RTS
    smoother (made for display and the CSV) blunts fast gestures
    (docs/design/interval-calibration.md).
    """
    from ..tracking.track import track_video

    wall, cpu = {}, {}
    cb = None if report is None else (lambda done, total: report("track", done, total))
    with one_blas_thread(), stopwatch(wall, cpu, "track"):
        tr = track_video(path, progress=cb, backend=opts["backend"], smooth=False)
    return {"index": index, "kind": "track", "tracks": tr, "wall": wall, "cpu": cpu}


MIN_PIECE_S = 8.0
"""The shortest piece (s) of a video whose tracking is cut: a piece's start costs a landmark search."""

MAX_SEAM_GAP = 0.04
"""The most (mouth widths) two pieces may put a point apart at their seam
(:func:`lipcal.tracking.track.seam_gaps`; where the landmark anchoring starts to count a
disagreement as real, :attr:`lipcal.tracking.anchor.AnchorSettings.blend_from`); beyond it a
piece's start went wrong and the video is tracked again whole."""

SEAM_PAUSE_S = 1.0
"""The shortest pause (s) a video's tracking is cut in: its middle lies at least 0.5 s from speech,
outside every utterance's trajectories (which reach 0.3 s beyond it)."""


def tracking_seams(pauses, duration, fps, pieces):
    """The frames at which one video's tracking is cut into (at most) ``pieces`` pieces tracked side by side.

    Each seam is the middle of a pause of at least :data:`SEAM_PAUSE_S`, the one nearest to an
    even division of the video, with every piece at least :data:`MIN_PIECE_S` long; fewer seams
    where the pauses do not allow more. The gesture fits are cut at the seams too
    (:func:`fit_spans`), so that no fit spans two pieces.

    Parameters
    ----------
    pauses : sequence of (float, float)
        Start and end (s) of the video's pauses (:func:`lipcal.rate.pauses`, or the gaps between given
        utterances).
    duration, fps : float
    pieces : int

    Returns
    -------
    list of int
        Seam frames, increasing: a piece ends with its seam frame, the next starts there.

    Examples
    --------
    >>> tracking_seams([(8.7, 11.2), (15.8, 17.0), (21.5, 24.1), (27.3, 28.3)], 37.0, 30.0, 2)
    [492]
    >>> tracking_seams([(2.0, 2.5)], 37.0, 30.0, 2)     # no pause long enough
    []
    """
    mids = sorted(0.5 * (a + b) for a, b in pauses if b - a >= SEAM_PAUSE_S)
    chosen = []
    for k in range(1, int(pieces)):
        target = duration * k / pieces
        ok = [m for m in mids if m not in chosen
              and all(abs(m - c) >= MIN_PIECE_S for c in (0.0, duration, *chosen))]
        if ok:
            chosen.append(min(ok, key=lambda m: abs(m - target)))
    return sorted(int(round(m * fps)) for m in chosen)


def _pauses(path, spans):
    """A video's pauses: the gaps between the given utterances, else the audio's silences; none without either."""
    from ..errors import NoAudioError
    from ..rate import pauses
    from ..tracking.video import read_audio

    if spans is not None:
        ordered = sorted((float(s.start), float(s.end)) for s in spans)
        return [(a[1], b[0]) for a, b in zip(ordered, ordered[1:]) if b[0] > a[1]]
    try:
        samples, sr = read_audio(path)
    except NoAudioError:
        return []
    return pauses(samples, sr)


def piece_task(index, path, opts, first, stop, report=None):
    """Stage 1 of one video cut in pieces: the frames ``[first, stop)`` tracked (a worker's task).

    ``index`` is ``(video, piece)``. A piece after the first whose start finds no face gives
    None: the video is then tracked whole, as it is where the pieces disagree at a seam
    (:data:`MAX_SEAM_GAP`).
    """
    from ..errors import NoFaceFoundError
    from ..tracking.track import track_piece

    i, k = index
    wall, cpu = {}, {}
    cb = None if report is None else (lambda done, total: report("track", done, total))
    with one_blas_thread(), stopwatch(wall, cpu, "track"):
        try:
            piece = track_piece(path, first=first, stop=stop, progress=cb, backend=opts["backend"])
        except NoFaceFoundError:
            if k == 0:
                raise
            piece = None
    return {"index": i, "kind": "piece", "piece": k, "result": piece, "wall": wall, "cpu": cpu}


def nuclei_of(path):
    """The syllable nuclei (s) the audio of ``path`` holds (:func:`lipcal.rate.syllable_nuclei`); none without audio."""
    from ..errors import NoAudioError, NotEnoughDataError
    from ..rate import syllable_nuclei
    from ..tracking.video import read_audio

    if path is None:
        return np.zeros(0)
    try:
        samples, sr = read_audio(path)
        return np.asarray(syllable_nuclei(samples, sr), dtype=float)
    except (NoAudioError, NotEnoughDataError):
        return np.zeros(0)


def rate_task(index, path, opts, spans=None, report=None):
    """Stage 2 of one video: its utterances, from the audio or from given spans, and the audio's
    syllable nuclei (drawn in the report to check the rate by eye) (a worker's task)."""
    from ..errors import NoAudioError, NotEnoughDataError
    from ..rate import measure_rate

    wall, cpu = {}, {}
    with stopwatch(wall, cpu, "rate"):
        if spans is None:
            try:
                utts = tuple(measure_rate(path, text=opts["text"]).utterances)
            except NoAudioError:
                raise NoAudioError(f"{path}: has no audio track, so the speech rate cannot be measured; give the "
                                   "utterances (--utterances FILE with start,end,syllables) or the transcript "
                                   "(--text)") from None
            except NotEnoughDataError as exc:
                raise NotEnoughDataError(f"{path}: no speech found in the audio; give the utterances "
                                         "(--utterances FILE with start,end,syllables) or the transcript (--text)",
                                         found=exc.found, needed=exc.needed) from None
        else:
            from ..utterances import utterances_from_spans

            samples = sr = None
            if path is not None and any(s.syllables is None for s in spans):
                from ..tracking.video import read_audio

                samples, sr = read_audio(path)
            utts = utterances_from_spans(spans, samples=samples, sr=sr, path=path or "utterances file")
        nuclei = nuclei_of(path)
    if report is not None:
        report("rate", 1, 1)
    return {"index": index, "kind": "rate", "utterances": utts, "nuclei": nuclei, "wall": wall, "cpu": cpu}


def fit_task(index, span, t, upper_mm, lower_mm, contact_mm, alone, report=None):
    """Stage 3 on one stretch of one video: both lips' gesture fits (a worker's task).

    BLAS is held to one thread so that the fits' local optima do not depend on how many
    threads a process happens to get. Both lips together: the lower lip first, the upper
    lip with its change times (alone, the upper lip's small, clipped gestures trade
    ``wn`` off against the change times at 30 fps). A stretch without gestures gives
    none, unless it is the video's only one (``alone``): then the error is the video's.
    """
    from ..errors import NotEnoughDataError
    from ..gestures import fit_lips

    wall, cpu = {}, {}
    with one_blas_thread(), stopwatch(wall, cpu, "gestures"):
        try:
            fits = fit_lips(t, upper_mm, lower_mm, contact_mm=contact_mm)
        except NotEnoughDataError:
            if alone:
                raise
            fits = None
    if report is not None:
        report("gestures", 1, 1)
    return {"index": index, "kind": "fit", "span": span, "fits": fits, "t": (float(t[0]), float(t[-1])),
            "wall": wall, "cpu": cpu}


def series(tracks, opts):
    """The lip displacements (mm) a video's gestures are fitted to, its pixel scale and its contact frames."""
    from ..scale import pixel_scale, px_to_mm, rest_width_px

    if opts["mm_per_px"] is not None:
        sc = pixel_scale(mm_per_px=opts["mm_per_px"])
    else:
        sc = pixel_scale(rest_width_px=rest_width_px(tracks.width_px, tracks.upper_lip_px + tracks.lower_lip_px),
                         mouth_width_mm=opts["mouth_width_mm"])
    xs = {r: np.where(tracks.valid, px_to_mm(getattr(tracks, f"{r}_px"), sc), np.nan) for r in REGIONS}
    contact = (xs["upper_lip"] + xs["lower_lip"]) < opts["contact_mm"]
    return sc, xs, contact


def witness(utterances, tracks):
    """The audio's utterances checked against the lips: nuclei outside the lips' speech span removed.

    A voice in the background or a noise burst moves no lips (:func:`lipcal.witness.combine_with_lips`);
    utterances counted from a transcript or given pass unchanged. Returns the utterances and, per
    utterance, what the audio and the lips contributed (None where the lips could not witness).
    """
    from ..errors import NotEnoughDataError
    from ..witness import combine_with_lips, lip_opening

    if not utterances or not any(u.nuclei for u in utterances):
        return tuple(utterances), None
    try:
        combined = combine_with_lips(utterances, *lip_opening(tracks))
    except NotEnoughDataError:
        return tuple(utterances), None
    return tuple(combined.utterances), tuple(c.to_dict() for c in combined.contributions)


def fit_spans(t, utterances, labels, breaks=()):
    """Stretches of one video to fit apart: one per run of consecutive utterances of one rate group.

    The cut between two stretches lies in the middle of the pause between them, so that
    each holds whole gestures; a video with a single group is one stretch (all of it).
    ``breaks`` cut the stretches as well (the frames where the tracking was cut,
    :func:`tracking_seams`, which lie in pauses).

    Parameters
    ----------
    t : ndarray
        Frame times.
    utterances : sequence of Utterance
    labels : sequence of str
        The rate group of each utterance.
    breaks : sequence of int
        Frame positions (indices into ``t``) at which a stretch ends too.

    Returns
    -------
    list of (int, int)
        Frame index ranges ``[i0, i1)``.

    Examples
    --------
    >>> import numpy as np
    >>> from lipcal.rate import Utterance
    >>> t = np.arange(0, 10, 0.5)
    >>> u = [Utterance(0.5, 2.0, 5, 200, "audio"), Utterance(3.0, 4.0, 5, 300, "audio"),
    ...      Utterance(6.0, 8.0, 5, 150, "audio")]
    >>> fit_spans(t, u, ["a", "a", "b"])
    [(0, 10), (10, 20)]
    >>> fit_spans(t, u, ["a", "a", "b"], breaks=[5])
    [(0, 5), (5, 10), (10, 20)]
    """
    order = sorted(range(len(utterances)), key=lambda i: utterances[i].start)
    cuts = {0, len(t)} | {int(b) for b in breaks if 0 < int(b) < len(t)}
    for a, b in zip(order, order[1:]):
        if labels[a] != labels[b]:
            mid = 0.5 * (utterances[a].end + utterances[b].start)
            cuts.add(int(np.searchsorted(t, mid)))
    cuts = sorted(cuts)
    return [(i0, i1) for i0, i1 in zip(cuts, cuts[1:]) if i1 > i0]


def merge_fits(parts):
    """One video's ``{region: GestureFit}`` from the fits of its stretches (in time order)."""
    from ..gestures import GestureFit

    parts = [p for p in parts if p is not None]
    out = {}
    for r in REGIONS:
        fs = [p[r] for p in parts]
        n = sum(f.n_frames for f in fs)
        rmse = math.sqrt(sum(f.rmse ** 2 * f.n_frames for f in fs) / n) if n else float("nan")
        out[r] = GestureFit(region=r, gestures=tuple(g for f in fs for g in f.gestures),
                            rejected=tuple(g for f in fs for g in f.rejected),
                            wn=np.concatenate([f.wn for f in fs]), xi=np.concatenate([f.xi for f in fs]),
                            wn_sd=np.concatenate([f.wn_sd for f in fs]), xi_sd=np.concatenate([f.xi_sd for f in fs]),
                            runs=tuple(run for f in fs for run in f.runs),
                            changes=np.concatenate([f.changes for f in fs]), rmse=rmse, n_frames=n,
                            states=tuple(st for f in fs for st in f.states))
    return out


_QUEUE = None


def _worker_init(queue):
    """A worker process: progress goes to ``queue``; Ctrl-C is the parent's to handle."""
    global _QUEUE
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _QUEUE = queue


def _worker_task(fn, index, *args):
    def report(stage, done, total):
        _QUEUE.put((index, stage, done, total))

    try:
        return fn(index, *args, report=report)
    except LipcalError as exc:
        # some errors take keyword-only arguments that unpickling would not pass: sent as parts
        return {"index": index, "error": (type(exc), exc.args, dict(vars(exc)))}


def _raise_remote(err):
    cls, args, state = err
    exc = cls.__new__(cls)
    BaseException.__init__(exc, *args)
    exc.__dict__.update(state)
    raise exc


class StageProgress:
    """Progress of the stages ``track`` and ``rate`` (per video) and ``gestures`` (per stretch), summed."""

    def __init__(self, progress, n):
        self.progress, self.n = progress, n
        self.n_fits = n
        self.n_fits_given = 0
        self.state = {}
        self.weights = {}     # a piece's share of its video's tracking, by (video, piece)

    def expect_pieces(self, index, shares):
        """Video ``index`` is tracked in pieces (reported as ``(index, k)``), each its share of the video."""
        self.weights.update({(index, k): float(w) for k, w in enumerate(shares)})

    def expect_fits(self, n):
        """The gesture stage counts ``n`` stretches (:func:`fit_spans`) instead of one per video."""
        self.n_fits_given = int(n)
        self.n_fits = max(1, int(n))

    def __call__(self, index, stage, done, total):
        if self.progress is None:
            return
        if stage == "gestures":
            self.state[("gestures", len([k for k in self.state if k[0] == "gestures"]))] = (1, 1)
            self.progress(stage, sum(1 for s, _ in self.state if s == stage), self.n_fits)
            return
        if stage != "track":
            self.state[(stage, index)] = (1, 1)
            self.progress(stage, sum(1 for s, _ in self.state if s == stage), self.n)
            return
        self.state[(stage, index)] = (done, max(total, 1))
        frac = sum(self.weights.get(i, 1.0) * min(d / t, 1.0)
                   for (s, i), (d, t) in self.state.items() if s == stage) / self.n
        self.progress("track", int(round(1000 * frac)), 1000)


def _duration(path):
    from ..tracking.video import probe

    if path is None:
        return 0.0
    try:
        return float(probe(path).duration)
    except LipcalError:  # the worker will say what is wrong with it
        return 0.0


def track_together(paths, bar):
    """The torch backend: every video tracked in this process at once (:func:`lipcal.tracking.batch.track_videos`).

    Their dense requests share :func:`lipcal.tracking.flow_torch.dense_flow` calls (one model of the GPU, batched
    over the videos) instead of one torch per worker process. The first video to fail stops the others and
    its error is raised. Returns ``(tracks, wall, cpu)`` per video: the wall and CPU time of the shared
    tracking split evenly, so that their sums are the stage's.
    """
    from ..tracking.batch import track_videos

    wall, cpu = {}, {}
    with one_blas_thread(), stopwatch(wall, cpu, "track"):
        tracks = track_videos(paths, smooth=False, progress=lambda i, done, total: bar(i, "track", done, total))
    n = len(paths)
    return [(tr, wall["track"] / n, cpu["track"] / n) for tr in tracks]


def _check_lengths(name, given, n):
    if given is not None and len(given) != n:
        raise ParameterError(f"{len(given)} {name} for {n} video(s); give one per video, in the same order")


def run_videos(paths, opts, *, jobs, progress=None, tracks=None, spans=None, on_tracks=None, on_utterances=None,
               on_rate=None):
    """Stages 1-3 of every video, in this process (``jobs=0``) or in ``jobs`` worker processes.

    Each video is tracked and its rate measured side by side (two tasks); where there are
    more workers than videos to track, a video is tracked in pieces side by side, cut in
    its pauses (:func:`tracking_seams`, :func:`lipcal.tracking.track.join_pieces`). Once every
    video's utterances are known they are grouped by rate, and each video's gestures are
    fitted stretch by stretch (:func:`fit_spans`), the stretches side by side.

    Parameters
    ----------
    paths : sequence of Path or None
        The videos (None where only tracks and utterances are given).
    opts : dict
        ``text``, ``backend``, ``mm_per_px``, ``mouth_width_mm``, ``contact_mm``.
    jobs : int
    progress : callable, optional
        ``progress(stage, done, total)``.
    tracks : sequence of Tracks or None, optional
        Tracks already made, per video (None: track it).
    spans : sequence of tuple of Span or None, optional
        Given utterances per video (None: from the audio).
    on_tracks, on_utterances : callable, optional
        Called in this process as ``on_tracks(index, tracks)`` and
        ``on_utterances(index, utterances)`` as soon as each is known (to keep them).
    on_rate : callable, optional
        Called beside ``on_utterances`` as ``on_rate(index, utterances, nuclei)``.

    Returns
    -------
    list of dict
        Per video: ``tracks``, ``utterances``, ``nuclei`` (the audio's syllable nuclei, s),
        ``rate_source``, ``scale``, ``series`` (t, displacements, contact), ``fits``, ``seams``
        (the frames where its tracking was cut), ``wall`` and ``cpu`` per stage.
    """
    from .grouping import labelled_groups

    n = len(paths)
    _check_lengths("tracks files", tracks, n)
    _check_lengths("utterances files", spans, n)
    tracks = list(tracks) if tracks is not None else [None] * n
    spans = list(spans) if spans is not None else [None] * n
    bar = StageProgress(progress, n)
    out = [{"index": i, "wall": {"track": 0.0, "rate": 0.0, "gestures": 0.0},
            "cpu": {"track": 0.0, "rate": 0.0, "gestures": 0.0}} for i in range(n)]
    if opts["backend"] == "torch":
        todo = [i for i in range(n) if tracks[i] is None]
        for i, (tr, w, c) in zip(todo, track_together([paths[i] for i in todo], bar) if todo else []):
            tracks[i] = tr
            out[i]["wall"]["track"], out[i]["cpu"]["track"] = w, c
    for i, tr in enumerate(tracks):
        if tr is not None:
            out[i]["tracks"] = tr
            if on_tracks is not None:
                on_tracks(i, tr)
            bar(i, "track", 1, 1)

    def absorb(res):
        i = res["index"]
        for k in ("wall", "cpu"):
            for stage, v in res[k].items():
                out[i][k][stage] += v
        if res["kind"] == "piece":
            o = out[i]
            if res["result"] is None:          # a later piece found no face at its start
                o["retrack"] = True
            if o.get("retrack"):
                return
            o["pieces"][res["piece"]] = res["result"]
            if any(p is None for p in o["pieces"]):
                return
            from ..tracking.track import join_pieces, seam_gaps

            gaps = seam_gaps(o["pieces"])
            if not np.all(gaps <= MAX_SEAM_GAP):     # NaN too: a later piece found the lips late
                o["retrack"] = True
                return
            res = {"kind": "track", "tracks": join_pieces(o.pop("pieces"), path=str(paths[i]), smooth=False)}
        if res["kind"] == "track":
            out[i]["tracks"] = res["tracks"]
            if on_tracks is not None:
                on_tracks(i, res["tracks"])
        elif res["kind"] == "rate":
            out[i]["utterances"] = res["utterances"]
            out[i]["nuclei"] = res["nuclei"]
            if on_utterances is not None:
                on_utterances(i, res["utterances"])
            if on_rate is not None:
                on_rate(i, res["utterances"], res["nuclei"])
        else:
            out[i].setdefault("parts", []).append((res["t"][0], res["fits"]))

    to_track = [i for i in range(n) if "tracks" not in out[i]]
    n_pieces = jobs // len(to_track) if to_track and opts["backend"] == "opencv" else 1

    def first_stages():
        """Each video's tracking (the longest piece first) with its rate task after it, longest video first."""
        for i in sorted(range(n), key=lambda i: -_duration(paths[i])):
            if "tracks" in out[i]:
                tracking = []
            elif n_pieces < 2:
                tracking = [(track_task, i, str(paths[i]), opts)]
            else:
                tracking = _track_tasks(i)
            yield from tracking[:1]
            yield (rate_task, i, None if paths[i] is None else str(paths[i]), opts, spans[i])
            yield from tracking[1:]

    def _track_tasks(i):
        """Video i's pieces (:func:`tracking_seams`), the longest first; the whole video where it has no seam."""
        from ..tracking.video import probe

        info = probe(paths[i])
        seams = tracking_seams(_pauses(paths[i], spans[i]), info.duration, info.fps, n_pieces)
        out[i]["seams"] = seams
        if not seams:
            return [(track_task, i, str(paths[i]), opts)]
        total = max(info.n_frames, 1)
        edges = [0, *seams, total - 1]
        ranges = [(a, b + 1) for a, b in zip(edges, edges[1:])]   # each ends with the next one's first frame
        bar.expect_pieces(i, [(b - a) / total for a, b in ranges])
        out[i]["pieces"] = [None] * len(ranges)
        # the last piece reads to the video's end, whatever its frame count says
        tasks = [(piece_task, (i, k), str(paths[i]), opts, a, b if k < len(ranges) - 1 else None)
                 for k, (a, b) in enumerate(ranges)]
        order = sorted(range(len(ranges)), key=lambda k: ranges[k][0] - ranges[k][1])   # longest first
        return [tasks[k] for k in order]

    labels = {}
    fitting = set()   # videos whose stretches are out

    retracked = set()

    def fit_stages():
        """The fit tasks that can start now: those of each video with its tracks, once every rate is known.

        The audio's utterances are first checked against the lips (:func:`witness`), so grouping waits for
        every video's tracks. A video whose later piece found no face is tracked again, whole.
        """
        again = [i for i, o in enumerate(out) if o.get("retrack") and i not in retracked]
        for i in again:
            retracked.add(i)
            out[i]["seams"] = []
            out[i].pop("pieces", None)
            bar.weights = {key: w for key, w in bar.weights.items() if key[0] != i}
            bar.state = {key: v for key, v in bar.state.items()
                         if not (isinstance(key[1], tuple) and key[1][0] == i)}
        if again:
            return [(track_task, i, str(paths[i]), opts) for i in again]
        if any(o.get("retrack") and "tracks" not in o for o in out):
            return []
        if not all("utterances" in o and "tracks" in o for o in out):
            return []
        if not labels:
            for o in out:
                o["utterances"], o["witness"] = witness(o["utterances"], o["tracks"])
            for lab, members in labelled_groups([o["utterances"] for o in out]):
                for vi, u in members:
                    labels[(vi, u)] = lab
            for i, o in enumerate(out):     # kept again with the rate group each utterance went to
                grouped = tuple(replace(u, group=labels[(i, u)]) for u in o["utterances"])
                if on_utterances is not None:
                    on_utterances(i, grouped)
                if on_rate is not None:
                    on_rate(i, grouped, o["nuclei"])
        work = []
        for i, o in enumerate(out):
            if i in fitting or "tracks" not in o:
                continue
            fitting.add(i)
            o["scale"], xs, contact = series(o["tracks"], opts)
            t = o["tracks"].t
            o["series"] = (t, xs, contact)
            breaks = [int(np.searchsorted(o["tracks"].frame, f)) for f in o.get("seams", ())]
            stretches = fit_spans(t, o["utterances"], [labels[(i, u)] for u in o["utterances"]], breaks)
            bar.expect_fits(bar.n_fits_given + len(stretches))
            for a, b in stretches:
                work.append((b - a, (fit_task, i, (a, b), t[a:b], xs["upper_lip"][a:b], xs["lower_lip"][a:b],
                                     opts["contact_mm"], len(stretches) == 1)))
        return [w for _, w in sorted(work, key=lambda w: -w[0])]   # longest first

    run_tasks(list(first_stages()), absorb, jobs=jobs, bar=bar, more=fit_stages)
    for o in out:
        o["fits"] = merge_fits([f for _, f in sorted(o.pop("parts"), key=lambda p: p[0])])
        if not any(o["fits"][r].gestures for r in REGIONS):
            from ..errors import NotEnoughDataError

            raise NotEnoughDataError(f"{paths[o['index']] or 'the tracks'}: no lip gestures were found in any "
                                     "utterance; check the tracking (lipcal track --overlay)", found=0, needed=1)
        o["rate_source"] = o["utterances"][0].source if o["utterances"] else "audio"
    return out


def run_tasks(tasks, absorb, *, jobs, bar, more=None):
    """Run ``(fn, index, *args)`` tasks in this process or in ``jobs`` worker processes; ``absorb`` each result.

    ``more()``, called after each result is absorbed, gives the tasks that have become ready
    (run by the same workers); the run ends when every task is done and ``more`` gives none.
    """
    more = more if more is not None else list
    if jobs == 0:
        todo = list(tasks)
        while todo:
            fn, i, *args = todo.pop(0)
            absorb(fn(i, *args, report=lambda s, d, t, i=i: bar(i, s, d, t)))
            todo += more()
        return
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool
    from queue import Empty

    # spawn, not fork: a forked child inherits OpenCV's and BLAS's thread pools without their
    # threads (a hang) and any lock a thread held (a progress bar's on stderr). Spawn re-imports
    # the calling script, which needs the ``if __name__ == "__main__":`` guard.
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    pool = ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx, initializer=_worker_init,
                               initargs=(queue,))
    try:
        with single_threaded_blas_env():  # the workers start (and load BLAS) during submit
            pending = {pool.submit(_worker_task, *task) for task in tasks}
        while pending:
            finished, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
            while True:
                try:
                    bar(*queue.get_nowait())
                except Empty:
                    break
            for fut in finished:
                try:
                    res = fut.result()
                except BrokenProcessPool:
                    raise LipcalError(
                        "a worker process died (out of memory, killed, or it could not start: a script "
                        "that calls fit_videos needs an if __name__ == '__main__': guard); run with jobs=0 "
                        "(lipcal fit --jobs 0) to see the error in this process") from None
                if "error" in res:
                    _raise_remote(res["error"])
                absorb(res)
                with single_threaded_blas_env():
                    pending |= {pool.submit(_worker_task, *task) for task in more()}
    except BaseException:
        # Ctrl-C or an error: stop every worker now (no orphans left)
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        pool.shutdown(wait=True)
        queue.close()
        queue.join_thread()
