"""Tracking accuracy over several renderings of the sample videos (not one lucky or unlucky one).

The tracker's error on one video depends on details no user controls: on the slow
sample, another seed of the renderer's sensor noise and head motion moved the left
corner's RMS error from 0.9 to 4.9 px before the corners' helpers were laid along the
corner line. This benchmark renders the sample speaker (``tools/make_sample_videos.py``,
the same profile, text, rates and settings) with other seeds, tracks each video with
:func:`lipcal.tracking.track.track_video` from the true frame-0 points, and prints the RMS error
(px) of each point against the rendering's ``points.csv``, per video and pooled over all.

Usage::

    python tools/bench_track_renderings.py                 # the bundled samples + 2 more renderings
    python tools/bench_track_renderings.py --renderings 4 --json acc.json

About a minute per rendering (rendering and tracking three videos).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_track import NAMES, load_truth, rms  # noqa: E402  (tools/ is on the path)


def render_set(k, out):
    """Rendering ``k`` (0: the bundled samples) of the three sample videos; returns their folders."""
    import make_sample_videos as M

    if k == 0:
        return {label: ROOT / "sample_videos" / label for label in M.RATES}
    profile = M.sample_profile()
    folders = {}
    for label, (rate, repeats) in M.RATES.items():
        folders[label], _ = M.make_one(label, rate, repeats, out, profile=profile, size=M.RENDER["size"],
                                       seed=M.SEED + 1000 * k)
    return folders


def rms_per_point(folder):
    from lipcal.tracking.track import track_video

    truth = load_truth(folder)
    return rms(track_video(folder / "video.mp4", init=truth[0]).points, truth)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--renderings", type=int, default=3, help="renderings, the bundled samples included (default 3)")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args(argv)
    if args.renderings < 1:
        ap.error("--renderings must be at least 1")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.renderings):
            for label, folder in render_set(k, Path(tmp) / f"r{k}").items():
                r = rms_per_point(folder)
                results.setdefault(label, []).append(r)
                print(f"rendering {k} {label:9s} RMS px: " + " ".join(f"{x:5.2f}" for x in r), flush=True)
    print(f"\nRMS px per point ({', '.join(NAMES)}), pooled over {args.renderings} renderings:")
    pooled = {}
    for label, rs in results.items():
        rs = np.array(rs)
        pooled[label] = np.sqrt(np.mean(rs ** 2, axis=0))
        print(f"{label:9s} " + " ".join(f"{x:5.2f}" for x in pooled[label])
              + "   (worst rendering: " + " ".join(f"{x:5.2f}" for x in rs.max(axis=0)) + ")")
    allp = np.sqrt(np.mean(np.array(list(pooled.values())) ** 2, axis=0))
    print(f"{'all':9s} " + " ".join(f"{x:5.2f}" for x in allp) + f"   largest {allp.max():.2f} px (goal 0.5)")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "points": NAMES, "renderings": args.renderings,
            "per_rendering": {k: np.round(np.array(v), 3).tolist() for k, v in results.items()},
            "pooled": {k: np.round(v, 3).tolist() for k, v in pooled.items()}, "all": np.round(allp, 3).tolist()},
            indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
