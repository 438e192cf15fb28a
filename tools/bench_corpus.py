"""Benchmark fit-corpus scaling (speakers/min with 1 and 2 workers) and the torch vs OpenCV tracking backend.

Usage::

    python tools/bench_corpus.py [--speakers 6] [--frames 60] [--video sample_videos/fast/video.mp4]

The corpus is the test suite's gesture-level synthetic corpus (tests/test_corpus.py: known speakers, three
rates each, fitted by lipcal.fit.fit_from_gestures; reports off so that the fit dominates). The backends track
the first ``--frames`` frames of each video (re-encoded at crf 18; ``--frames 0``: the whole videos) with
lipcal.track.track_video: the default OpenCV DIS backend and lipcal.flow_torch.TorchLipFlow (DIS in torch; GPU if
torch sees one), and report frames/s and how far the points of the two backends are apart (px, per point per frame,
on frames both call confident). All numbers come from this one run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def bench_corpus(n_speakers, tmp):
    import test_corpus as tc

    from lipcal.corpus import fit_corpus

    rng = np.random.default_rng(20090707)
    lines = ["speaker,video"]
    specs = list(tc.SPEAKERS.values())
    for i in range(n_speakers):
        prof = tc.speaker_profile(*specs[i % len(specs)])
        for rate in tc.RATES:
            name = f"s{i}_{int(rate)}.json"
            tc.gesture_file(prof, rate, tmp / name, rng)
            lines.append(f"s{i},{name}")
    (tmp / "manifest.csv").write_text("\n".join(lines) + "\n")
    from distributed import Client, LocalCluster

    out, warm = {}, {}
    for workers in (1, 2):
        d = tmp / f"out{workers}"
        t0 = time.perf_counter()
        res = fit_corpus(tmp / "manifest.csv", d, workers=workers, fit=tc.fit_gesture_files, report=False)
        secs = time.perf_counter() - t0
        assert res.n_failed == 0, [o.error for o in res.outcomes]
        out[workers] = 60.0 * n_speakers / secs
        # steady state: a running cluster whose workers have imported the fit already
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as client:
            client.run(lambda: __import__("lipcal.fit") and __import__("lipcal.infer"))
            t0 = time.perf_counter()
            fit_corpus(tmp / "manifest.csv", tmp / f"warm{workers}", scheduler=cl.scheduler_address,
                       fit=tc.fit_gesture_files, report=False)
            wsecs = time.perf_counter() - t0
        warm[workers] = 60.0 * n_speakers / wsecs
        print(f"fit-corpus, {workers} worker(s): {n_speakers} speakers in {secs:.1f} s = {out[workers]:.1f} "
              f"speakers/min with the cluster's start; {wsecs:.1f} s = {warm[workers]:.1f} speakers/min on a "
              "running cluster", flush=True)
    print(f"scaling 2 workers / 1 worker: {out[2] / out[1]:.2f}x (cold), {warm[2] / warm[1]:.2f}x (running cluster)")


def bench_backends(videos, frames, tmp, batch=32):
    """Both tracking backends on the same clips: frames/s and how far apart the tracks are (px)."""
    from lipcal.flow_torch import TorchLipFlow, default_device
    from lipcal.track import MIN_CONF, track_video
    from lipcal.video import iter_frames

    print(f"torch device: {default_device()}")
    for v in videos:
        if frames > 0:
            clip = tmp / (Path(v).parent.name + ".mp4")
            subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-i", str(v), "-frames:v", str(frames), "-an",
                            "-c:v", "libx264", "-crf", "18", str(clip)], check=True)
        else:
            clip = Path(v)
        t0 = time.perf_counter()
        a = track_video(clip)
        ta = time.perf_counter() - t0
        t0 = time.perf_counter()
        flow = TorchLipFlow([fr.image for fr in iter_frames(clip, gray=True)], batch=batch)
        b = track_video(clip, flow=flow)
        tb = time.perf_counter() - t0
        n = a.points.shape[0]
        ok = (a.conf >= MIN_CONF) & (b.conf >= MIN_CONF)       # confident in both
        d = np.linalg.norm(a.points - b.points, axis=2)[ok]
        disp = max(np.abs(a.upper_lip_px - b.upper_lip_px).max(), np.abs(a.lower_lip_px - b.lower_lip_px).max())
        print(f"{Path(v).parent.name}: {n} frames; OpenCV {n / ta:.1f} frames/s, torch {n / tb:.2f} frames/s "
              f"(torch/OpenCV speed {ta / tb:.3f}; {flow.pairs_computed_} pairs computed for {flow.pairs_used_} "
              f"used); points apart on the {ok.mean():.0%} confident point-frames: max {d.max():.3f} px, "
              f"p99 {np.quantile(d, 0.99):.3f} px, median {np.median(d):.4f} px, share within 0.1 px "
              f"{np.mean(d <= 0.1):.3f}; lip displacements apart max {disp:.3f} px", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speakers", type=int, default=6)
    ap.add_argument("--frames", type=int, default=60, help="frames per backend clip (0: whole videos)")
    ap.add_argument("--batch", type=int, default=32, help="most frame pairs per torch batch")
    ap.add_argument("--video", action="append", help="video(s) for the backends (default: the sample videos)")
    ap.add_argument("--skip-corpus", action="store_true")
    ap.add_argument("--skip-backends", action="store_true")
    args = ap.parse_args(argv)
    videos = args.video or [str(ROOT / "sample_videos" / k / "video.mp4") for k in ("slow", "habitual", "fast")]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not args.skip_corpus:
            bench_corpus(args.speakers, tmp)
        if not args.skip_backends:
            bench_backends(videos, args.frames, tmp, batch=args.batch)
    return 0


if __name__ == "__main__":
    sys.exit(main())
