"""Benchmark the lip tracker against plain LK, DIS and RLOF on videos with ground truth.

In one run, on the same videos: plain pyramidal Lucas-Kanade on the six points,
DIS dense flow (OpenCV, presets FAST and MEDIUM) sampled at the six points, RLOF
(``cv2.optflow``, dense on the mouth's crop, sampled at the six points: the sparse
RLOF of the OpenCV 5.1 wheel does not move its points), and lipcal's tracker
(:class:`lipcal.tracking.flow.LipFlow` inside :func:`lipcal.tracking.track.track_video`; also its
earlier design, DIS dense flow in every frame, for the speed-up); each
starts from the true points of frame 0 and is scored by the RMS error (px) of
each point against ``points.csv`` and by frames per second. Decoding alone
(PyAV, gray) is timed on the same file: no tracker can beat it, and lipcal's
speed is reported as a ratio to it and to real time.

Baselines track frames decoded beforehand (their fps is tracking only); lipcal
is timed end to end (decoding included) and on predecoded frames. A separate,
instrumented run splits the tracker's CPU time per frame into its dense step, its
LK calls and the rest, next to the budget the issue's speed goal leaves it (the
smaller of the decoding time per frame, for half the decoding speed, and a tenth
of a frame's duration less the decoding, for 10x real time).

Usage::

    python tools/bench_track.py                      # sample_videos/* and a synthetic 640x480 clip
    python tools/bench_track.py --frames 150 --json bench.json
    python tools/bench_track.py --all-cores          # let OpenCV and FFmpeg use every core

By default the process is pinned to one core and OpenCV to one thread (the
issue's goal is stated for one core).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

NAMES = ("left_corner", "right_corner", "upper_outer", "upper_inner", "lower_inner", "lower_outer")


def load_truth(folder):
    d = np.genfromtxt(folder / "points.csv", delimiter=",", names=True)
    return np.stack([np.stack([d[n + "_x"], d[n + "_y"]], 1) for n in NAMES], 1)


def decode(path, limit):
    from lipcal.tracking.video import iter_frames

    t0 = time.perf_counter()
    frames = [f.image for f in iter_frames(path, gray=True, stop=limit)]
    return frames, time.perf_counter() - t0


def decode_only(path, limit, gray=True):
    """Frames per second of decoding alone: (wall clock, CPU time of this process)."""
    from lipcal.tracking.video import iter_frames

    t0, c0 = time.perf_counter(), time.process_time()
    n = sum(1 for _ in iter_frames(path, gray=gray, stop=limit))
    return n / (time.perf_counter() - t0), n / max(time.process_time() - c0, 1e-9)


def rms(est, truth):
    n = min(len(est), len(truth))
    return np.sqrt(np.mean(np.sum((est[:n] - truth[:n]) ** 2, axis=2), axis=0))


def run_lk(frames, p0, win):
    import cv2

    p = p0.astype(np.float32).reshape(-1, 1, 2)
    out = [p0.copy()]
    t0 = time.perf_counter()
    for a, b in zip(frames[:-1], frames[1:]):
        p, st, _ = cv2.calcOpticalFlowPyrLK(a, b, p, None, winSize=(win, win), maxLevel=3)
        out.append(p.reshape(-1, 2).astype(np.float64))
    return np.stack(out), time.perf_counter() - t0


def _crop(p, shape, margin):
    h, w = shape
    x0, y0 = int(max(0, p[:, 0].min() - margin)), int(max(0, p[:, 1].min() - margin))
    x1, y1 = int(min(w, p[:, 0].max() + margin)), int(min(h, p[:, 1].max() + margin))
    return x0, y0, x1, y1


def run_dis(frames, p0, preset, margin):
    import cv2

    dis = cv2.DISOpticalFlow_create(preset)
    p = p0.copy()
    out = [p.copy()]
    t0 = time.perf_counter()
    for a, b in zip(frames[:-1], frames[1:]):
        x0, y0, x1, y1 = _crop(p, a.shape, margin)
        fl = dis.calc(np.ascontiguousarray(a[y0:y1, x0:x1]), np.ascontiguousarray(b[y0:y1, x0:x1]), None)
        q = (p - [x0, y0]).astype(np.float32)
        v = cv2.remap(fl, q[:, 0].reshape(-1, 1), q[:, 1].reshape(-1, 1), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).reshape(-1, 2)
        p = p + v
        out.append(p.copy())
    return np.stack(out), time.perf_counter() - t0


def run_rlof(frames, p0, margin):
    """RLOF (cv2.optflow) dense on the mouth's crop, sampled at the points.

    The sparse ``calcOpticalFlowSparseRLOF`` of the OpenCV 5.1 wheel returns its input
    points unchanged (or asserts when given an initial flow), so the dense variant is used.
    """
    import cv2

    p = p0.copy()
    out = [p.copy()]
    t0 = time.perf_counter()
    for a, b in zip(frames[:-1], frames[1:]):
        x0, y0, x1, y1 = _crop(p, a.shape, margin)
        ca = cv2.cvtColor(np.ascontiguousarray(a[y0:y1, x0:x1]), cv2.COLOR_GRAY2BGR)
        cb = cv2.cvtColor(np.ascontiguousarray(b[y0:y1, x0:x1]), cv2.COLOR_GRAY2BGR)
        fl = cv2.optflow.calcOpticalFlowDenseRLOF(ca, cb, None)
        q = (p - [x0, y0]).astype(np.float32)
        v = cv2.remap(fl, q[:, 0].reshape(-1, 1), q[:, 1].reshape(-1, 1), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).reshape(-1, 2)
        p = p + v
        out.append(p.copy())
    return np.stack(out), time.perf_counter() - t0


def make_flow(every_frame=False):
    """lipcal's tracker; ``every_frame``: the earlier design, DIS in every frame (``dense_fallback = False``)."""
    from lipcal.tracking.flow import LipFlow

    lf = LipFlow(dense_fallback=not every_frame)
    return lf


def run_lipflow(frames, p0, every_frame=False):
    """Returns the points, the wall and CPU seconds, and the share of frames the dense step ran in."""
    t0, c0 = time.perf_counter(), time.process_time()
    lf = make_flow(every_frame).start(frames[0], p0)
    out = [p0.copy()] + [lf.update(f).points for f in frames[1:]]
    return np.stack(out), time.perf_counter() - t0, time.process_time() - c0, lf.n_dense_ / max(1, len(frames) - 1)


def run_lipflow_costs(frames, p0):
    """CPU milliseconds per frame of lipcal's tracker, split into its parts (a separate, instrumented run).

    Returns ``{"dense": ms, "lk": ms, "rest": ms, "total": ms, "dense_calls": n, "lk_calls": n}``
    per frame: the dense step (DIS on the mouth's crop and sampling it at the helpers), the
    LK calls (each a forward and a backward pass on one crop), and everything else (the
    profile matches, the edge search, the head's similarity, Python). The timers add a
    little to each call; the total is of this run.
    """
    lf = make_flow()
    cost = {"_dense_displacements": [0.0, 0], "_track": [0.0, 0]}
    for name, acc in cost.items():
        def timed(*a, _orig=getattr(lf, name), _acc=acc, **k):
            c = time.process_time()
            try:
                return _orig(*a, **k)
            finally:
                _acc[0] += time.process_time() - c
                _acc[1] += 1
        setattr(lf, name, timed)
    c0 = time.process_time()
    lf.start(frames[0], p0)
    for f in frames[1:]:
        lf.update(f)
    n = max(1, len(frames) - 1)
    total = 1e3 * (time.process_time() - c0) / n
    dense, lk = (1e3 * cost[k][0] / n for k in ("_dense_displacements", "_track"))
    return {"dense": dense, "lk": lk, "rest": total - dense - lk, "total": total,
            "dense_calls": cost["_dense_displacements"][1] / n, "lk_calls": cost["_track"][1] / n}


def run_track_video(path, p0, limit, every_frame=False):
    from lipcal.tracking.track import track_video
    from lipcal.tracking.video import iter_frames, write_video

    src = path
    if limit is not None:
        tmp = Path(tempfile.mkdtemp()) / "cut.mp4"
        write_video(tmp, (f.image for f in iter_frames(path, stop=limit)), fps=30.0, crf=10)
        src = tmp
    t0, c0 = time.perf_counter(), time.process_time()
    tr = track_video(src, init=p0, flow=make_flow(every_frame))
    return tr, time.perf_counter() - t0, time.process_time() - c0, src


def synthetic_video(n, folder):
    from synthface import make_clip

    from lipcal.tracking.video import write_video

    face, frames, truth, _ = make_clip(n, size=(640, 480), noise=2.5, seed=11)
    path = folder / "synthetic_640x480.mp4"
    write_video(path, frames, fps=30.0, crf=23)
    return path, truth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=None, help="use only the first N frames of each video")
    ap.add_argument("--synthetic-frames", type=int, default=150, help="length of the synthetic clip (0: none)")
    ap.add_argument("--videos", nargs="*", help="folders with video.mp4 + points.csv (default: sample_videos/*)")
    ap.add_argument("--rlof-frames", type=int, default=60, help="RLOF is slow: score it on this many frames")
    ap.add_argument("--all-cores", action="store_true", help="do not pin to one core")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args(argv)

    import cv2

    if not args.all_cores:
        cv2.setNumThreads(1)
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cases = []
    folders = [Path(v) for v in args.videos] if args.videos else sorted(
        p for p in (ROOT / "sample_videos").glob("*") if (p / "points.csv").is_file())
    for f in folders:
        cases.append((f.name, f / "video.mp4", load_truth(f)))
    tmpdir = Path(tempfile.mkdtemp())
    if args.synthetic_frames:
        path, truth = synthetic_video(args.synthetic_frames, tmpdir)
        cases.append(("synthetic", path, truth))

    results = []
    for name, path, truth in cases:
        limit = args.frames
        fps_dec, cpu_fps_dec = decode_only(path, limit)
        fps_dec_bgr, _ = decode_only(path, limit, gray=False)
        frames, _ = decode(path, limit)
        n = len(frames)
        truth = truth[:n]
        p0 = truth[0]
        width = float(np.linalg.norm(p0[1] - p0[0]))
        win = max(9, int(round(width / 5)) | 1)
        rows = {}
        est, dt = run_lk(frames, p0, win)
        rows["plain LK"] = (rms(est, truth), (n - 1) / dt)
        for label, preset in (("DIS fast", cv2.DISOPTICAL_FLOW_PRESET_FAST),
                              ("DIS medium", cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)):
            est, dt = run_dis(frames, p0, preset, margin=0.4 * width)
            rows[label] = (rms(est, truth), (n - 1) / dt)
        m = min(n, args.rlof_frames)
        est, dt = run_rlof(frames[:m], p0, margin=0.4 * width)
        rows[f"RLOF dense (first {m} frames)"] = (rms(est, truth[:m]), (m - 1) / dt)
        cpu = {}
        dense_share = {}
        for every, tag in ((True, ", DIS every frame"), (False, "")):
            est, dt, cdt, share = run_lipflow(frames, p0, every_frame=every)
            rows[f"lipcal flow{tag} (predecoded, raw)"] = (rms(est, truth), (n - 1) / dt)
            cpu[f"flow{tag}"] = (n - 1) / max(cdt, 1e-9)
            dense_share[f"flow{tag}"] = share
            tr, dt, cpu_dt, _ = run_track_video(path, p0, limit, every_frame=every)
            rows[f"lipcal track_video{tag} (decode+track+smooth)"] = (rms(tr.points, truth), tr.n_frames / dt)
            cpu[f"track_video{tag}"] = tr.n_frames / max(cpu_dt, 1e-9)
        cpu_fps_track = cpu["track_video"]
        parts = run_lipflow_costs(frames, p0)
        fps_video = 30.0
        res = {"video": name, "frames": n, "size": list(frames[0].shape[::-1]), "decode_fps_gray": fps_dec,
               "decode_fps_bgr": fps_dec_bgr,
               "methods": {k: {"rms_px": [round(float(x), 3) for x in v[0]], "rms_px_all": round(float(
                   np.sqrt(np.mean(v[0] ** 2))), 3), "fps": round(float(v[1]), 1)} for k, v in rows.items()}}
        lip_fps = rows["lipcal track_video (decode+track+smooth)"][1]
        res["lipcal_speed_over_decode"] = round(lip_fps / fps_dec, 3)
        # CPU time of this process (robust to other jobs on a shared machine), same run.
        res["decode_cpu_fps_gray"] = round(cpu_fps_dec, 1)
        res["lipcal_cpu_fps"] = round(cpu_fps_track, 1)
        res["lipcal_cpu_speed_over_decode"] = round(cpu_fps_track / cpu_fps_dec, 3)
        res["lipcal_realtime_factor"] = round(lip_fps / fps_video, 2)
        res["cpu_fps"] = {k: round(v, 1) for k, v in cpu.items()}
        res["dense_step_share"] = {k: round(v, 3) for k, v in dense_share.items()}
        # The goal (half the decoding speed and 10x real time) as a budget for the tracker's
        # own work per frame (CPU ms), next to what each part of it costs.
        dec_ms = 1e3 / cpu_fps_dec
        budget = min(dec_ms, 1e3 / (10 * fps_video) - dec_ms)
        res["per_frame_cpu_ms"] = {"decode": round(dec_ms, 3), **{k: round(v, 3) for k, v in parts.items()},
                                   "goal_budget_tracker": round(budget, 3)}
        results.append(res)
        print(f"\n== {name}: {n} frames {frames[0].shape[1]}x{frames[0].shape[0]}, "
              f"decode alone {fps_dec:.0f} fps gray ({fps_dec_bgr:.0f} fps BGR)")
        print(f"{'method':42s} {'fps':>8s}  RMS px: " + " ".join(f"{s[:11]:>11s}" for s in NAMES) + "    all")
        for k, v in rows.items():
            print(f"{k:42s} {v[1]:8.1f}          " + " ".join(f"{x:11.3f}" for x in v[0])
                  + f" {np.sqrt(np.mean(v[0] ** 2)):6.3f}")
        print(f"lipcal end to end: {res['lipcal_speed_over_decode']:.2f} x decoding speed, "
              f"{res['lipcal_realtime_factor']:.1f} x real time (30 fps); CPU time: {cpu_fps_track:.1f} fps, "
              f"{res['lipcal_cpu_speed_over_decode']:.3f} x decoding ({cpu_fps_dec:.0f} fps), "
              f"{cpu_fps_track / fps_video:.1f} x real time")
        print("CPU fps: " + ", ".join(f"{k} {v:.1f}" for k, v in cpu.items())
              + f"; decoding alone {cpu_fps_dec:.0f}; new/old design: flow "
              f"{cpu['flow'] / cpu['flow, DIS every frame']:.2f}x, track_video "
              f"{cpu['track_video'] / cpu['track_video, DIS every frame']:.2f}x; dense step in "
              f"{dense_share['flow']:.0%} of the frames (DIS every frame: {dense_share['flow, DIS every frame']:.0%})")
        call = parts["dense"] / parts["dense_calls"] if parts["dense_calls"] else float("nan")
        print(f"per frame, CPU ms: decoding {dec_ms:.2f}; tracker {parts['total']:.2f} = dense step "
              f"{parts['dense']:.2f} ({parts['dense_calls']:.0%} of frames, {call:.2f} a call) + LK "
              f"{parts['lk']:.2f} ({parts['lk_calls']:.1f} calls, each forward and backward) + rest "
              f"{parts['rest']:.2f}; the goal leaves the tracker {budget:.2f} ms "
              f"({parts['total'] / budget:.1f}x over)" if budget > 0 else
              f"per frame, CPU ms: decoding {dec_ms:.2f} alone is over the 10x real-time budget "
              f"({1e3 / (10 * fps_video):.2f} ms); tracker {parts['total']:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
