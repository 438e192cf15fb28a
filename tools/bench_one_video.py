"""``lipcal fit`` on single videos that hold three rates, for speakers other than the bundled one.

For each speaker drawn from the prior (``lipcal.infer.sample_prior_profile``; the first
may be the bundled sample speaker with ``--bundled``) one video is rendered as
``sample_videos/speaker.mp4`` is (``tools/make_sample_videos.py``: the passage once at 117,
twice at 190 and three times at 286 syllables/min, pauses between), fitted with
``lipcal.fit.fit_videos`` (true scale, default jobs), and compared with its truth:

- each rate group's rate against the true rate (goal: within 5%);
- s and v at each rate and lip (goal: within 10%), xi (goal: within 0.05);
- the strategy label (goal: right, or honestly mixed/undetermined with P < 0.9);
- how many of the numbers with a known truth (per lip xi, wn, s_ref, v_ref; per rate the
  rate and each lip's s, v, wn: 29 for three groups) lie inside their 95% intervals;
- the fit's wall time over the video's duration (goal: at most 1 on 2 cores).

Run from the repository root: ``python tools/bench_one_video.py --speakers 5`` (a few
minutes a speaker on 2 cores: rendering and fitting). Prints; asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

REGIONS = ("upper_lip", "lower_lip")


def render_speaker(profile, folder, *, seed):
    """The one-video speaker of ``profile`` rendered into ``folder``; returns (video, truth per rate, mm/px)."""
    from lipcal.synth.render import render_video
    from tools.make_sample_videos import RENDER, concatenate, speaker_animation, utterances

    anim, blocks = speaker_animation(profile)
    video = Path(folder) / "speaker.mp4"
    res = render_video(anim, video, size=RENDER["size"], fps=RENDER["fps"], audio=True,
                       head_motion_px=RENDER["head_motion_px"], noise_sd=RENDER["noise_sd"], crf=RENDER["crf"],
                       seed=seed)
    truth = {}
    for label, (rate, first, _, parts) in blocks.items():
        one = concatenate(parts)
        us = utterances(one)
        true_rate = 60.0 * sum(u["syllables"] for u in us) / sum(u["end"] - u["start"] for u in us)
        truth[label] = {"rate": true_rate, "regions": {k: {"xi": r.xi, "wn": r.wn, "s": r.s, "v": r.v}
                                                        for k, r in one.regions.items()}}
    return video, truth, res.mm_per_px, anim.duration


def compare(res, profile, truth):
    """Errors and interval hits of one fit against its truth."""
    prof = res.profile
    rows = []
    for r in REGIONS:
        for k in ("xi", "wn", "s_ref", "v_ref"):
            rows.append((f"{r}.{k}", getattr(profile.region(r), k).mean, getattr(prof.region(r), k)))
    errs = {"rate": [], "s": [], "v": [], "xi": []}
    labels = [g.label for g in res.groups]
    for i, g in enumerate(res.groups):
        tr = truth.get(g.label)
        if tr is None:
            continue
        rows.append((f"{g.label}.rate", tr["rate"], g.rate))
        errs["rate"].append(g.rate.mean / tr["rate"] - 1.0)
        for r in REGIONS:
            at = res.posterior.at_rates[r][i]
            for k in ("s", "v", "wn"):
                rows.append((f"{g.label}.{r}.{k}", tr["regions"][r][k], at[k]))
            errs["s"].append(at["s"].mean / tr["regions"][r]["s"] - 1.0)
            errs["v"].append(at["v"].mean / tr["regions"][r]["v"] - 1.0)
    for r in REGIONS:
        errs["xi"].append(prof.region(r).xi.mean - profile.region(r).xi.mean)
    hits = [est.contains(value) for _, value, est in rows]
    label = prof.strategy.label
    p = prof.data["strategy"]["evidence"].get("probabilities", {}).get(label, float("nan"))
    return {"groups": labels, "errs": errs, "hits": hits, "strategy": label, "p": p,
            "true_strategy": profile.strategy.label}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speakers", type=int, default=5, help="speakers drawn from the prior (default 5)")
    ap.add_argument("--seed", type=int, default=2026, help="seed of the draws and renders")
    ap.add_argument("--bundled", action="store_true", help="also the bundled sample speaker (first)")
    ap.add_argument("--keep", metavar="DIR", help="keep the rendered videos here")
    args = ap.parse_args(argv)
    from lipcal.fit import fit_videos
    from lipcal.infer import sample_prior_profile
    from lipcal.profile import load_profile

    rng = np.random.default_rng(args.seed)
    speakers = ([("bundled", load_profile(ROOT / "sample_videos" / "profile.json"))] if args.bundled else [])
    speakers += [(f"prior{k + 1}", sample_prior_profile(rng)) for k in range(args.speakers)]
    print("| speaker | groups | rate err (max) | s err (max) | v err (max) | xi err (max) | strategy (truth) | "
          "P | inside 95% | fit s / video s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    all_hits, ratios, n_ok = [], [], 0
    for k, (name, profile) in enumerate(speakers):
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(args.keep) / name if args.keep else Path(tmp)
            folder.mkdir(parents=True, exist_ok=True)
            video, truth, mm, duration = render_speaker(profile, folder, seed=args.seed + k)
            t0 = time.perf_counter()
            try:
                res = fit_videos(video, mm_per_px=mm, seed=k)
            except Exception as exc:  # noqa: BLE001 - a benchmark reports every outcome
                print(f"| {name} | fit failed: {type(exc).__name__}: {exc} |")
                continue
            wall = time.perf_counter() - t0
        c = compare(res, profile, truth)
        e = {key: max(abs(x) for x in v) if v else float("nan") for key, v in c["errs"].items()}
        honest = c["strategy"] == c["true_strategy"] or (c["strategy"] in ("mixed", "undetermined") and c["p"] < 0.9)
        goals = (len(c["groups"]) == 3 and e["rate"] <= 0.05 and e["s"] <= 0.10 and e["v"] <= 0.10
                 and e["xi"] <= 0.05 and honest)
        n_ok += goals
        all_hits += c["hits"]
        ratios.append(wall / duration)
        print(f"| {name} | {len(c['groups'])} | {100 * e['rate']:.1f}% | {100 * e['s']:.1f}% | {100 * e['v']:.1f}% | "
              f"{e['xi']:.3f} | {c['strategy']} ({c['true_strategy']}) | {c['p']:.2f} | "
              f"{sum(c['hits'])}/{len(c['hits'])} | {wall:.0f} / {duration:.0f} = {wall / duration:.2f} |")
    if all_hits:
        print(f"\nall goals met: {n_ok} of {len(ratios)} speakers; intervals holding the truth: "
              f"{100 * np.mean(all_hits):.1f}% of {len(all_hits)}; fit wall time / video duration "
              f"{min(ratios):.2f}-{max(ratios):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
