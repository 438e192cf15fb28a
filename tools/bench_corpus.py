"""Benchmark fit-corpus scaling (speakers/min with 1 and 2 workers) and the torch vs OpenCV tracking backend.

Usage::

    python tools/bench_corpus.py [--speakers 6] [--frames 60] [--video sample_videos/fast/video.mp4]
                                 [--skip-corpus] [--skip-backends] [--skip-videos]

The corpus is the test suite's gesture-level synthetic corpus (tests/test_corpus.py: known speakers, three
rates each, fitted by lipcal.fit.fit_from_gestures; reports off so that the fit dominates). The backends track
the first ``--frames`` frames of each video (re-encoded at crf 18; ``--frames 0``: the whole videos) with
lipcal.tracking.track.track_video: the default OpenCV DIS backend and lipcal.tracking.flow_torch.TorchLipFlow (DIS in
torch; GPU if
torch sees one), and report frames/s and how far the points of the two backends are apart (px, per point per frame,
on frames both call confident). The torch backend then tracks the same clips one at a time
(lipcal.tracking.flow_torch.TorchLipFlow, each dense request its own dense_flow call) and all together
(lipcal.tracking.batch.track_videos: the requests of one crop size merged into shared calls), and reports pairs/s
and frames/s each way, dense_flow calls and pairs, the share of requests merged across videos, how many
distinct crop sizes the requests had, and whether the tracks are the same both ways. All numbers come from
this one run.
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
    from lipcal.tracking.flow_torch import TorchLipFlow, default_device
    from lipcal.tracking.track import MIN_CONF, track_video
    from lipcal.tracking.video import iter_frames

    print(f"torch device: {default_device()}")
    for v, clip in zip(videos, _clips(videos, frames, tmp)):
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


def _clips(videos, frames, tmp):
    """The first ``frames`` frames of each video, re-encoded at crf 18 (``frames`` 0: the videos themselves)."""
    out = []
    for v in videos:
        if frames > 0:
            clip = tmp / (Path(v).parent.name + ".mp4")
            if not clip.exists():
                subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-i", str(v), "-frames:v", str(frames), "-an",
                                "-c:v", "libx264", "-crf", "18", str(clip)], check=True)
            out.append(clip)
        else:
            out.append(Path(v))
    return out


def bench_videos(videos, frames, tmp, batch=32):
    """The torch backend on K clips, one at a time vs together (track_videos): pairs/s, calls, merges."""
    import time as _time

    from lipcal.tracking.batch import track_videos
    from lipcal.tracking.flow_torch import DenseBatcher, TorchLipFlow, default_device, dense_flow
    from lipcal.tracking.track import track_video
    from lipcal.tracking.video import iter_frames

    clips = _clips(videos, frames, tmp)
    dev = default_device()
    shapes = []
    warm = np.zeros((1, 64, 64), np.uint8)
    dense_flow(warm, warm, device=dev)   # torch's first call (its set-up) is in neither timing

    class Counting(DenseBatcher):  # records (video, crop size) of every request
        video = None

        def compute(self, prev, nxt, **kw):
            shapes.append((self.video, prev.shape[1:]))
            return super().compute(prev, nxt, **kw)

    # one at a time: a batcher without members computes each request at once, alone (it only counts)
    alone, n_frames = [], 0
    one = Counting(device=dev)
    t0, c0 = _time.perf_counter(), _time.process_time()
    for i, clip in enumerate(clips):
        one.video = i
        flow = TorchLipFlow([fr.image for fr in iter_frames(clip, gray=True)], batch=batch, batcher=one)
        alone.append(track_video(clip, flow=flow))
        n_frames += alone[-1].n_frames
    wall_one, cpu_one = _time.perf_counter() - t0, _time.process_time() - c0
    alone_shapes = {(k, s) for k, s in shapes}
    per_video = [len({s for k, s in alone_shapes if k == i}) for i in range(len(clips))]
    all_shapes = {s for _, s in alone_shapes}
    shared = sum(1 for s in all_shapes if len({k for k, t in alone_shapes if t == s}) > 1)
    shapes.clear()
    together = Counting(device=dev)
    t0, c0 = _time.perf_counter(), _time.process_time()
    tracks = track_videos(clips, batch=batch, batcher=together)
    wall_tog, cpu_tog = _time.perf_counter() - t0, _time.process_time() - c0
    same = all(np.array_equal(a.points, b.points) and np.array_equal(a.conf, b.conf) for a, b in zip(alone, tracks))
    apart = max(float(np.abs(a.points - b.points).max()) for a, b in zip(alone, tracks))
    print(f"torch backend on {len(clips)} clips of {frames or 'all'} frames ({n_frames} frames in all, device "
          f"{dev}, batch {batch}):")
    for name, b, wall, cpu in (("one at a time", one, wall_one, cpu_one), ("together", together, wall_tog, cpu_tog)):
        print(f"  {name}: {wall:.1f} s wall ({cpu:.1f} s CPU), {b.pairs_ / wall:.2f} pairs/s, {n_frames / wall:.2f} "
              f"frames/s; {b.requests_} requests in {b.calls_} dense_flow calls ({b.rounds_} rounds), "
              f"{b.pairs_} pairs ({b.pairs_ / max(b.calls_, 1):.2f} per call), {b.seconds_:.1f} s in dense_flow "
              f"({b.pairs_ / max(b.seconds_, 1e-9):.2f} pairs/s there); requests merged across videos "
              f"{b.merged_}/{b.requests_} = {b.merged_ / max(b.requests_, 1):.1%}", flush=True)
    print(f"  crop sizes: {per_video} distinct per clip, {len(all_shapes)} in all, {shared} of them in more than one "
          f"clip; together / one at a time: {(together.pairs_ / wall_tog) / (one.pairs_ / wall_one):.2f}x the pairs/s "
          f"({(together.pairs_ / together.seconds_) / (one.pairs_ / one.seconds_):.2f}x in dense_flow; the same "
          f"pairs: {together.pairs_ == one.pairs_}), tracks {'equal' if same else 'DIFFERENT'} "
          f"(max {apart:.3g} px apart)", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speakers", type=int, default=6)
    ap.add_argument("--frames", type=int, default=60, help="frames per backend clip (0: whole videos)")
    ap.add_argument("--batch", type=int, default=32, help="most frame pairs per torch batch")
    ap.add_argument("--video", action="append", help="video(s) for the backends (default: the sample videos)")
    ap.add_argument("--skip-corpus", action="store_true")
    ap.add_argument("--skip-backends", action="store_true")
    ap.add_argument("--skip-videos", action="store_true",
                    help="skip the torch backend's clips one at a time vs together")
    args = ap.parse_args(argv)
    videos = args.video or [str(ROOT / "sample_videos" / k / "video.mp4") for k in ("slow", "habitual", "fast")]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not args.skip_corpus:
            bench_corpus(args.speakers, tmp)
        if not args.skip_backends:
            bench_backends(videos, args.frames, tmp, batch=args.batch)
        if not args.skip_videos:
            bench_videos(videos, args.frames, tmp, batch=args.batch)
    return 0


if __name__ == "__main__":
    sys.exit(main())
