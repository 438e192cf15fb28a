"""CPU time of the gesture fits (``lipcal.gestures.fit_lips``) on the series ``lipcal fit`` gives them.

For each sample video of one rate (sample_videos/<slow|habitual|fast>/video.mp4, one stretch
each) the series is made as ``lipcal fit`` makes it (unsmoothed tracks, then
:func:`lipcal.fit.workers.series`: the assumed-mouth-width scale, contact below 0.5 mm),
then ``fit_lips`` is timed alone, in this process with BLAS on one thread: the CPU seconds
(the least of ``--repeat`` runs), their ratio to the video's duration, and per lip the
accepted gestures, the openings and their mean ``s`` and ``v``, all from one run.

    python tools/bench_gesture_speed.py                      # tracks each video first (~15 s of CPU)
    python tools/bench_gesture_speed.py --cache DIR          # keeps the series in DIR/<video>.npz

Run from the repository root (start Python with ``OPENBLAS_NUM_THREADS=1``, as ``lipcal fit``'s
workers are, for the numbers of docs/quality.md). Prints one table; nothing is asserted.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VIDEOS = ("slow", "habitual", "fast")
CONTACT_MM = 0.5  # lipcal fit's default (fit_videos(contact_mm=0.5))


def sample_series(label, cache=None):
    """``(t, upper_mm, lower_mm)`` of one sample video, as ``lipcal fit`` hands them to ``fit_lips``."""
    path = None if cache is None else Path(cache) / f"{label}.npz"
    if path is not None and path.exists():
        d = np.load(path)
        return d["t"], d["upper"], d["lower"]
    from lipcal.blas import one_blas_thread
    from lipcal.fit.workers import series
    from lipcal.tracking.track import track_video

    opts = {"backend": "opencv", "text": None, "mm_per_px": None, "mouth_width_mm": None, "contact_mm": CONTACT_MM}
    with one_blas_thread():
        tracks = track_video(str(ROOT / "sample_videos" / label / "video.mp4"), backend="opencv", smooth=False)
    _, xs, _ = series(tracks, opts)
    out = {"t": tracks.t, "upper": xs["upper_lip"], "lower": xs["lower_lip"]}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **out)
    return out["t"], out["upper"], out["lower"]


def main(argv=None):
    from lipcal.blas import one_blas_thread
    from lipcal.gestures import fit_lips

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", help="folder for the tracked series (made if missing)")
    parser.add_argument("--repeat", type=int, default=1, help="time each fit this many times, keep the least")
    args = parser.parse_args(argv)
    print(f"{'video':9} {'frames':>6} {'video s':>7} {'CPU s':>6} {'CPU/video':>9}  "
          f"{'region':9} {'accepted':>8} {'openings':>8} {'mean s':>7} {'mean v':>7} {'rmse':>6}")
    total_cpu = total_dur = 0.0
    for label in VIDEOS:
        if not (ROOT / "sample_videos" / label / "video.mp4").exists():
            continue
        t, up, lo = sample_series(label, args.cache)
        dur = t.size * float(np.median(np.diff(t)))  # frames times the frame interval
        best = None
        with one_blas_thread():
            for _ in range(max(args.repeat, 1)):
                c0 = time.process_time()
                fits = fit_lips(t, up, lo, contact_mm=CONTACT_MM)
                cpu = time.process_time() - c0
                best = cpu if best is None else min(best, cpu)
        total_cpu += best
        total_dur += dur
        for i, region in enumerate(("lower_lip", "upper_lip")):
            f = fits[region]
            op = [g for g in f.gestures if g.kind == "opening"]
            head = (f"{label:9} {t.size:6d} {dur:7.1f} {best:6.2f} {best / dur:9.2f}" if i == 0 else " " * 41)
            print(f"{head}  {region:9} {len(f.gestures):8d} {len(op):8d} {np.mean([g.s for g in op]):7.3f} "
                  f"{np.mean([g.v for g in op]):7.1f} {f.rmse:6.4f}")
    if total_dur:
        print(f"{'all':9} {'':6} {total_dur:7.1f} {total_cpu:6.2f} {total_cpu / total_dur:9.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
