"""s, v, wn and xi from lipcal.gestures against the sample videos' truth.

For each sample video (sample_videos/<slow|habitual|fast>/), the visible lip
displacements of points.csv (what a perfect tracker would see, mm) are fitted
with :func:`lipcal.gestures.fit_lips`, once as they are and once with 0.1 mm of
Gaussian tracking noise added (contact threshold 0.3 mm); the opening gestures
inside the utterances are averaged and compared with truth.json's ``measured``
(mean opening step and step / (T/4)) and ``regions`` (wn, xi).

With ``--speakers N`` it fits instead the true lip curves of the one-video speaker
(``tools/make_sample_videos.py``'s ``speaker_animation``: the passage at 117, 190 and 286
syllables/min) for the bundled sample speaker and ``N`` speakers drawn from the prior
(seed 2026, as ``tools/bench_one_video.py`` draws them), rate block by rate block with the
pipeline's contact threshold (0.5 mm), optionally with Gaussian noise (``--noise`` mm). Per
block and lip it prints the median ``wn`` of the opening gestures and their mean step
against the truth, and the count of openings found; a case misses when ``wn`` is more than
15% off, the mean step more than 10%, or no opening is found.

    python tools/bench_gestures.py                 # ~2-3 minutes on one core
    python tools/bench_gestures.py --speakers 12   # ~6 minutes on one core
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def speakers(n, noise, seed=2026):
    """The one-video speakers' true curves, fitted rate block by rate block; prints a line a block."""
    from lipcal.gestures import fit_lips
    from lipcal.infer import sample_prior_profile
    from lipcal.profile import load_profile

    sys.path.insert(0, str(ROOT))
    from tools.make_sample_videos import speaker_animation

    rng = np.random.default_rng(seed)
    profiles = [("bundled", load_profile(ROOT / "sample_videos" / "profile.json"))]
    profiles += [(f"prior{k + 1}", sample_prior_profile(rng)) for k in range(n)]
    noise_rng = np.random.default_rng(0)
    misses, cases, cpu_total = 0, 0, 0.0
    for name, profile in profiles:
        anim, blocks = speaker_animation(profile)
        for label, (_, first, count, block) in blocks.items():
            t0, t1 = first / anim.fps, (first + count) / anim.fps
            inside = (anim.t >= t0) & (anim.t < t1)
            up, lo = (getattr(anim, r)[inside] + noise * noise_rng.standard_normal(inside.sum())
                      for r in ("upper_lip", "lower_lip"))
            c0 = time.process_time()
            fits = fit_lips(anim.t[inside], up, lo, contact_mm=0.5)
            cpu = time.process_time() - c0
            cpu_total += cpu
            line = [f"{name:8} {label:8} {cpu:5.1f}s"]
            for region in ("upper_lip", "lower_lip"):
                truth = block[0].regions[region]
                steps = [g.step for g in anim.gestures
                         if g.region == region and g.kind == "opening" and t0 <= g.onset < t1 and g.step >= 0.5]
                found = [g for g in fits[region].gestures if g.kind == "opening"]
                wn = float(np.median([g.wn for g in found])) if found else float("nan")
                s = float(np.mean([g.s for g in found])) if found else float("nan")
                wn_err, s_err = wn / truth.wn - 1.0, s / float(np.mean(steps)) - 1.0
                miss = not (abs(wn_err) <= 0.15 and abs(s_err) <= 0.10)
                misses += miss
                cases += 1
                line.append(f"{region}: wn {wn:5.1f}/{truth.wn:5.1f} s {100 * s_err:+6.1f}% "
                            f"n {len(found)}/{len(steps)}{' MISS' if miss else ''}")
            print(" | ".join(line), flush=True)
    print(f"cases missing (wn off by > 15%, mean step by > 10%, or none found): {misses} of {cases}; "
          f"gesture-fit CPU {cpu_total:.0f} s")
    return 0


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speakers", type=int, default=None,
                    help="fit the one-video speaker's true curves for the bundled and this many prior speakers")
    ap.add_argument("--noise", type=float, default=0.0, help="Gaussian noise added with --speakers (mm)")
    args = ap.parse_args(argv)
    if args.speakers is not None:
        return speakers(args.speakers, args.noise)
    from lipcal.gestures import assign_utterances, fit_lips
    from lipcal.rate import Utterance

    rng = np.random.default_rng(0)
    print(f"{'video':9} {'noise':>5} {'region':9} {'n':>7} {'s err':>7} {'v err':>7} {'wn err':>7} "
          f"{'xi':>11} {'time':>6}")
    for label in ("slow", "habitual", "fast"):
        folder = ROOT / "sample_videos" / label
        if not folder.is_dir():
            continue
        truth = json.loads((folder / "truth.json").read_text())
        rows = list(csv.DictReader((folder / "points.csv").open()))
        t = np.array([float(r["t"]) for r in rows])
        up = np.array([float(r["upper_lip_mm"]) for r in rows])
        lo = np.array([float(r["lower_lip_mm"]) for r in rows])
        utts = [Utterance(u["start"], u["end"], u["syllables"], u["rate"], "given") for u in truth["utterances"]]
        for noise in (0.0, 0.1):
            n = t.size
            t0 = time.perf_counter()
            fits = fit_lips(t, up + rng.normal(0, noise, n) * (noise > 0),
                            lo + rng.normal(0, noise, n) * (noise > 0), contact_mm=0.3 if noise else 1e-3)
            el = time.perf_counter() - t0
            for region in ("upper_lip", "lower_lip"):
                fit = fits[region]
                g = [h for h in assign_utterances(fit.gestures, utts) if h.kind == "opening" and h.utterance >= 0]
                m, tr = truth["measured"][region], truth["regions"][region]
                s = np.mean([h.s for h in g])
                v = np.mean([h.v for h in g])
                print(f"{label:9} {noise:5.2f} {region:9} {len(g):3d}/{m['n_gestures']:<3d} "
                      f"{100 * (s / m['s'] - 1):+6.1f}% {100 * (v / m['v'] - 1):+6.1f}% "
                      f"{100 * (fit.wn.mean() / tr['wn'] - 1):+6.1f}% {fit.xi.mean():5.3f}/{tr['xi']:.2f} {el:5.1f}s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
