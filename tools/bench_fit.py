"""Benchmarks of ``lipcal fit``.

``python tools/bench_fit.py``            wall and CPU time of the fit on the bundled 3-rate sample
                                          videos, as a ratio to their duration, split by stage,
                                          in process and with 1 and 2 worker processes (``--jobs 0 1 2``)
                                          in one run; also checks that they give the same profile.
``python tools/bench_fit.py --methods``  accuracy of the four identification methods of
                                          :mod:`lipcal.identify` at 30 and 60 fps (the numbers in
                                          its docstring).

Run from the repository root. Prints one table; nothing is asserted (speed goals are
read here, not in the tests).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _gestures(rng, fps, *, n=40, dur=0.3, xi=0.35, wn=40.0, noise=0.05):
    from lipcal.identify import Trajectory
    from lipcal.model.response import piecewise_response

    out = []
    for _ in range(n):
        t = np.arange(int(round(dur * fps))) / fps
        x0 = rng.uniform(-1.0, 1.0)
        v0 = rng.uniform(-20.0, 20.0)
        u = rng.uniform(2.0, 8.0)
        x = piecewise_response(t, xi=xi, wn=wn, switch_times=[0.0], targets=[u], x0=x0, v0=v0)
        out.append(Trajectory(t, x + rng.normal(0.0, noise, t.size)))
    return out


def bench_methods(reps=20, noise=0.05, seed=0):
    from lipcal.identify import METHODS, LipDynamicsIdentifier

    rng = np.random.default_rng(seed)
    xi, wn = 0.35, 40.0
    rows = {}
    for fps in (30.0, 60.0):
        errs = {m: ([], []) for m in METHODS}
        for _ in range(reps):
            trajs = _gestures(rng, fps, xi=xi, wn=wn, noise=noise)
            for m in METHODS:
                ident = LipDynamicsIdentifier(method=m).fit(trajs)
                errs[m][0].append(ident.wn_ / wn - 1.0)
                errs[m][1].append(abs(ident.xi_ - xi))
        for m in METHODS:
            e = np.asarray(errs[m][0])
            rows.setdefault(m, {})[fps] = (float(np.nanmedian(e)), float(np.nanmedian(errs[m][1])),
                                           float(np.sqrt(np.nanmean(e**2))))
    print(f"identification, xi = {xi}, wn = {wn} rad/s, 40 gestures x {reps} repetitions, noise {noise} mm")
    print("median relative error of wn (rms in brackets), median absolute error of xi")
    print(f"{'method':<20}{'wn 30fps':>18}{'xi 30fps':>10}{'wn 60fps':>18}{'xi 60fps':>10}")
    for m, r in rows.items():
        w30 = f"{r[30.0][0]:+.1%} ({r[30.0][2]:.1%})"
        w60 = f"{r[60.0][0]:+.1%} ({r[60.0][2]:.1%})"
        print(f"{m:<20}{w30:>18}{r[30.0][1]:>10.3f}{w60:>18}{r[60.0][1]:>10.3f}")
    return rows


def _children_cpu():
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def bench_videos(folder=ROOT / "sample_videos", jobs=(0, 1, 2)):
    """``fit_videos`` on the three sample videos once per entry of ``jobs``, in this one run.

    Prints wall and CPU time per stage as ratios to the videos' duration. With
    several workers the per-video stages' wall times are summed over the workers
    (``videos`` is their elapsed time together); CPU time is summed over the
    processes. On a shared machine the CPU times are the steadier figure.
    Also checks that every number of the profile is the same for every ``jobs``.
    """
    from lipcal.fit import available_cores, fit_videos
    from lipcal.tracking.video import probe

    labels = ("slow", "habitual", "fast")
    paths = [folder / lab / "video.mp4" for lab in labels]
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        print(f"sample videos missing: {', '.join(missing)}", file=sys.stderr)
        return None
    truth = json.loads((folder / "slow" / "truth.json").read_text())
    duration = sum(probe(p).duration for p in paths)
    print(f"lipcal fit on {len(paths)} sample videos, {duration:.1f} s of video, {available_cores()} cores "
          f"available, load average {os.getloadavg()[0]:.1f} at the start")
    rows, profiles = {}, {}
    for n in jobs:
        t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu()
        result = fit_videos(paths, mm_per_px=truth["mm_per_px"], seed=0, jobs=n)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0 + _children_cpu() - k0
        rows[n] = (wall, cpu, dict(result.timings), dict(result.cpu_timings))
        prof = result.profile.to_dict()
        prof["provenance"].pop("created", None)
        profiles[n] = json.dumps(prof, sort_keys=True)
    stages = ("track", "rate", "gestures", "videos", "identify", "posterior")
    head = "".join(f"{f'jobs={n} wall':>14}{f'jobs={n} cpu':>14}" for n in jobs)
    print(f"{'x real time':<12}{head}")
    for st in stages:
        line = f"{st:<12}"
        for n in jobs:
            wall_t, cpu_t = rows[n][2].get(st), rows[n][3].get(st)
            line += f"{wall_t / duration:>14.3f}" if wall_t is not None else f"{'':>14}"
            line += f"{cpu_t / duration:>14.3f}" if cpu_t is not None else f"{'':>14}"
        print(line)
    line = f"{'total':<12}"
    for n in jobs:
        line += f"{rows[n][0] / duration:>14.3f}{rows[n][1] / duration:>14.3f}"
    print(line)
    print("  (stage wall times of the per-video stages are summed over the workers; total = whole call,")
    print("   total cpu includes the worker processes and their start-up)")
    pooled = [n for n in jobs if n >= 1]
    same = len({profiles[n] for n in pooled}) <= 1
    print(f"profiles identical for jobs in {tuple(pooled)} (worker processes): {same}")
    if 0 in jobs and pooled:
        print(f"in-process (jobs=0) profile identical to theirs: {profiles[0] == profiles[pooled[0]]} "
              "(not guaranteed: BLAS loaded multi-threaded, see lipcal.fit.fit_videos)")
    return {n: rows[n][0] / duration for n in jobs}, same


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", action="store_true", help="compare the identification methods")
    parser.add_argument("--reps", type=int, default=20)
    parser.add_argument("--noise", type=float, default=0.05)
    parser.add_argument("--jobs", type=int, nargs="+", default=[0, 1, 2],
                        help="worker counts to time in this one run (default: 0 1 2; 0 = in process)")
    args = parser.parse_args(argv)
    if args.methods:
        bench_methods(reps=args.reps, noise=args.noise)
    else:
        bench_videos(jobs=args.jobs)


if __name__ == "__main__":
    main()
