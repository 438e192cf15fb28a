"""The per-video stages of ``lipcal fit`` (tracking, rate, gesture fits), in this process or in workers.

Workers are spawned processes that load BLAS single-threaded
(:func:`lipcal.blas.single_threaded_blas_env`): the gesture fits' local optima then do
not depend on how many threads a process happens to get.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading

import numpy as np

from ..blas import one_blas_thread, single_threaded_blas_env
from ..errors import LipcalError, ParameterError
from ..profile import REGIONS
from .stopwatch import stopwatch

__all__ = ["available_cores", "resolve_jobs", "video_work", "run_videos", "track_together", "StageProgress"]


def available_cores():
    """CPU cores this process may run on (its affinity mask, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def resolve_jobs(jobs, n_videos):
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


def video_work(index, path, opts, report=None, tracked=None):
    """Stages 1-3 of one video: tracks, utterances, scale, gesture fits (a worker's task).

    BLAS is held to one thread so that the gesture fits' local optima do not depend
    on how many threads a process happens to get (the same numbers in a worker and
    in the calling process). ``report(stage, done, total)`` gets the progress.
    ``tracked``: ``(tracks, wall, cpu)`` of a video tracked already (the torch backend
    tracks all videos together, :func:`track_together`); then stage 1 is skipped.
    """
    from .. import gestures as G
    from ..rate import measure_rate
    from ..scale import pixel_scale, px_to_mm, rest_width_px
    from ..tracking.track import track_video

    wall, cpu = {}, {}
    track_cb = None if report is None else (lambda done, total: report("track", done, total))
    with one_blas_thread():
        # Unsmoothed tracks: the step-response fit is the model-based smoother, and the tracker's RTS
        # smoother (made for display and CSV output) blunts fast gestures (docs/design/interval-calibration.md).
        if tracked is not None:
            tr, wall["track"], cpu["track"] = tracked
        else:
            with stopwatch(wall, cpu, "track"):
                tr = track_video(path, progress=track_cb, backend=opts["backend"], smooth=False)
        with stopwatch(wall, cpu, "rate"):
            rep = measure_rate(path, text=opts["text"])
        if report is not None:
            report("rate", 1, 1)
        with stopwatch(wall, cpu, "gestures"):
            ap_px = tr.upper_lip_px + tr.lower_lip_px
            if opts["mm_per_px"] is not None:
                sc = pixel_scale(mm_per_px=opts["mm_per_px"])
            else:
                sc = pixel_scale(rest_width_px=rest_width_px(tr.width_px, ap_px),
                                   mouth_width_mm=opts["mouth_width_mm"])
            xs = {r: np.where(tr.valid, px_to_mm(getattr(tr, f"{r}_px"), sc), np.nan) for r in REGIONS}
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


def _worker_init(queue):
    """A worker process: progress goes to ``queue``; Ctrl-C is the parent's to handle."""
    global _QUEUE
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _QUEUE = queue


def _worker_task(index, path, opts, tracked=None):
    def report(stage, done, total):
        _QUEUE.put((index, stage, done, total))

    try:
        return video_work(index, path, opts, report, tracked)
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
    from ..tracking.video import probe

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


def run_videos(paths, opts, *, jobs, progress=None):
    """:func:`video_work` for every video, in this process or in ``jobs`` worker processes.

    With the torch backend the videos are first tracked together in this process
    (:func:`track_together`); the rest of each video's work goes on as with OpenCV's.
    """
    bar = StageProgress(progress, len(paths))
    tracked = track_together(paths, bar) if opts["backend"] == "torch" else [None] * len(paths)
    if jobs == 0:
        return [video_work(i, p, opts, (lambda s, d, t, i=i: bar(i, s, d, t)), tracked[i])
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
        with single_threaded_blas_env():  # the workers start (and load BLAS) during submit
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
                        "that calls fit_videos needs an if __name__ == '__main__': guard); run with jobs=0 "
                        "(lipcal fit --jobs 0) to see the error in this process") from None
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
