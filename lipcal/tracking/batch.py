"""Several videos tracked together with the torch backend, their dense requests computed in shared batches.

Each video is tracked by :func:`lipcal.tracking.track.track_video` in its own thread
with a :class:`~lipcal.tracking.flow_torch.TorchLipFlow`; their dense requests go to
one :class:`~lipcal.tracking.flow_torch.DenseBatcher` (one torch model, on the GPU
when there is one).
"""

from __future__ import annotations

import threading

from ..errors import ParameterError
from .flow_torch import BatchCancelled, DenseBatcher, TorchLipFlow, check_batch_options, require_torch
from .track import track_video
from .video import iter_frames

__all__ = ["track_videos"]


def track_videos(paths, *, batch=32, device=None, init=None, errors="raise", progress=None, batcher=None,
                 **options):
    """Track several videos together with the torch dense backend, their dense requests computed in shared batches.

    Each video is tracked by :func:`lipcal.tracking.track.track_video` in its own thread, with a :class:`TorchLipFlow`
    whose dense requests go to one :class:`DenseBatcher`: once every tracker is waiting on it or done, the
    requests of one crop size are computed in one :func:`dense_flow` call. Each tracker keeps its own speculation
    (the next frame pairs on its current crop, the
    batch doubling while the crop stays put), so every video's tracks are the ones :func:`track_video` gives it
    alone (a pair's field does not depend on what else is in its batch: tested equal). The trackers go in lock
    step: the dense requests wait for the slowest tracker to make its own; between two rounds of dense requests
    the trackers run side by side (each finds its lips with its own thread's face cascade: see
    :class:`DenseBatcher`).

    Parameters
    ----------
    paths : sequence of str or Path
        The videos (at least one).
    batch : int
        Most frame pairs per video in one request (:class:`TorchLipFlow`'s ``batch``).
    device : str, optional
        ``cuda`` or ``cpu`` (default: the GPU when there is one).
    init : sequence, optional
        One entry per video: its frame-0 points (as ``init`` of :func:`~lipcal.tracking.track.track_video`) or
        None to find the lips. Default: found in every video.
    errors : {"raise", "return"}
        ``"raise"`` (default): the first video to fail stops the others (at their next frame) and its exception is
        raised once every thread has ended. ``"return"``: the others are tracked to the end and a failed video's
        exception takes its place in the list.
    progress : callable, optional
        ``progress(index, done, total)`` after each frame of video ``index``; the calls come from the trackers'
        threads, one at a time.
    batcher : DenseBatcher, optional
        The batcher to use (to read its counters afterwards); default a new one on ``device``.
    **options
        Of :func:`lipcal.tracking.track.track_video`, for every video (``flow``, ``backend`` and ``progress`` excepted).

    Returns
    -------
    list of lipcal.tracking.track.Tracks
        In the order of ``paths`` (with ``errors="return"``: an exception where a video failed).

    Raises
    ------
    ParameterError
        No videos, a bad ``batch``, ``init`` or ``errors``.
    LipcalError
        With ``errors="raise"``: the first video's failure (e.g. :class:`~lipcal.errors.VideoError`).

    Examples
    --------
    >>> from lipcal.tracking.batch import track_videos
    >>> from lipcal.tracking.flow_torch import DenseBatcher
    >>> b = DenseBatcher(device="cpu")
    >>> tracks = track_videos(["slow.mp4", "fast.mp4"], batcher=b)      # doctest: +SKIP
    >>> b.calls_ <= b.requests_, b.merged_ / b.requests_                # doctest: +SKIP
    (True, 0.04)
    """
    require_torch()

    if isinstance(paths, (str, bytes)) or not hasattr(paths, "__len__"):
        raise ParameterError(f"paths must be a list of videos, got {paths!r} (one video: track_video)")
    paths = list(paths)
    if not paths:
        raise ParameterError("track_videos needs at least one video, got an empty list")
    check_batch_options(batch, batcher, device)
    if errors not in ("raise", "return"):
        raise ParameterError(f"errors must be 'raise' or 'return', got {errors!r}")
    if init is None:
        init = [None] * len(paths)
    elif not isinstance(init, (list, tuple)) or len(init) != len(paths):
        raise ParameterError(f"init must be a list with one entry per video ({len(paths)}), or None")
    bad = {"flow", "backend"} & set(options)
    if bad:
        raise ParameterError(f"track_videos builds its own flows; do not pass {' or '.join(sorted(bad))}=")
    if batcher is None:
        batcher = DenseBatcher(device=device)

    n = len(paths)
    results = [None] * n
    first = []          # (with errors="raise") the failure that stopped the others
    stop = threading.Event()
    lock = threading.Lock()

    def check():
        if stop.is_set():
            raise BatchCancelled()

    def work(i):
        try:
            frames = [fr.image for fr in iter_frames(paths[i], gray=True)]
            check()

            def cb(done, total):
                check()
                if progress is not None:
                    with lock:
                        progress(i, done, total)

            flow = TorchLipFlow(frames, batch=batch, batcher=batcher)
            results[i] = track_video(paths[i], init=init[i], flow=flow, progress=cb, **options)
        except BatchCancelled:
            results[i] = None
        except BaseException as exc:  # noqa: BLE001 -- handed to the caller below
            results[i] = exc
            if errors == "raise":
                with lock:
                    if not first:
                        first.append(exc)
                stop.set()
                batcher.cancel()
        finally:
            batcher.leave()

    batcher.open(n)
    threads = [threading.Thread(target=work, args=(i,), name=f"track_videos-{i}", daemon=True) for i in range(n)]
    started = 0
    try:
        for th in threads:
            th.start()
            started += 1
        for th in threads:
            while th.is_alive():
                th.join(0.1)
    except BaseException:   # Ctrl-C: stop every tracker at its next frame, then let it go up
        stop.set()
        batcher.cancel()
        for _ in range(n - started):   # threads that never started never leave
            batcher.leave()
        for th in threads[:started]:
            th.join()
        raise
    if first:
        raise first[0]
    return results
