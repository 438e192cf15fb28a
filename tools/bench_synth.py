"""Benchmark of the synthesizer's renderer: frames per second at 640x480 and the ratio to real time.

Measures, on one core (OpenCV and x264 limited to one thread), the sample videos'
settings (head motion 3 px, noise sd 2.5) on the habitual-rate passage:

* ``render``: :func:`lipcal.synth.render.render_frames` alone (muscle solve,
  dense warp, cavity and teeth, head motion, noise);
* ``render+encode``: :func:`lipcal.synth.render_video` to H.264 (crf 23) at the
  x264 presets ``veryfast`` and ``medium``, without audio.

Goal: at least 10x real time at 30 fps (300 frames/s) for rendering on one core.
Both wall-clock and CPU-time rates are printed: on a shared machine the wall
clock includes waiting for the core, the CPU time (``time.process_time``, one
thread) is what one dedicated core would need.
Run from the repository root: ``python tools/bench_synth.py [--size 640x480] [--repeat 2]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from lipcal.synth import animate
from lipcal.synth.render import render_frames, render_video


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--repeat", type=int, default=2, help="timed runs; the best is reported")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    cv2.setNumThreads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    anim = animate("八百标兵奔北坡，炮兵并排北边跑。八百标兵奔北坡，炮兵并排北边跑。", rate=190)
    kw = dict(size=(w, h), head_motion_px=3.0, noise_sd=2.5, seed=0)
    for _ in render_frames(anim, **kw):          # warm-up: builds the face once per size
        break
    n = anim.n_frames

    def timed(fn):
        wall = cpu = np.inf
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall = min(wall, time.perf_counter() - t0)
            cpu = min(cpu, time.process_time() - c0)
        return n / wall, n / cpu

    def line(label, rates, extra=""):
        (fw, fc) = rates
        print(f"{label:24s} wall {fw:7.1f} frames/s = {fw / anim.fps:5.1f}x real time | "
              f"CPU {fc:7.1f} frames/s = {fc / anim.fps:5.1f}x real time{extra}")

    print(f"{w}x{h}, {n} frames ({anim.duration:.1f} s of video at {anim.fps:g} fps), one thread; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    line("render", timed(lambda: [None for _ in render_frames(anim, **kw)]))
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "bench.mp4"
        for preset in ("ultrafast", "veryfast", "medium"):
            rates = timed(lambda: render_video(anim, out, crf=23, preset=preset, threads=1, **kw))
            line(f"render+encode {preset}", rates, f" ({out.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
