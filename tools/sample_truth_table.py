"""A profile fitted from the bundled sample videos, against their truth.

The sample videos are rendered from a known speaker (``sample_videos/profile.json``),
and each records what its animation really did (``sample_videos/<rate>/truth.json``;
for the one-video speaker ``sample_videos/speaker.truth.json``, per rate under
``rates``). This prints, for a profile that ``lipcal fit`` wrote from them (the
one-video speaker, or the three videos of one rate each), the
README's table (s, v and wn at each rate against the truth, with the 95% intervals
and the relative error), the rates, damping ratios and strategy against the truth,
and how many of the 29 parameters with a known truth lie outside their 95% intervals
(the same 29 as ``tests/test_fit.py``: at each rate its rate and each lip's s, v and
wn; per lip xi, wn, s_ref and v_ref).

Usage (from the repository root)::

    make demo                                        # writes demo_out/profile.json (speaker.mp4)
    python tools/sample_truth_table.py demo_out/profile.json
    python tools/sample_truth_table.py other.json --samples renders/ --truth sample_videos/profile.json

Prints; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

REGIONS = ("upper_lip", "lower_lip")


def _est(d):
    return d["mean"], d["ci95"][0], d["ci95"][1]


def rows(profile, samples, true=None):
    """``(name, truth, (mean, lo, hi))`` of the 29 parameters, in the order of the test.

    ``samples`` holds ``<rate>/truth.json`` for each rate group of ``profile``; ``true``
    is the speaker they were rendered from (a :class:`lipcal.profile.Profile`; default
    the one in ``samples/profile.json``).
    """
    from lipcal.profile import load_profile

    if true is None:
        true = load_profile(samples / "profile.json")
    speaker = None
    if any(Path(s["path"]).name.startswith("speaker.") for s in profile["provenance"]["sources"]):
        speaker = json.loads((samples / "speaker.truth.json").read_text())["rates"]
    out = []
    for r in REGIONS:
        for k in ("xi", "wn", "s_ref", "v_ref"):
            out.append((f"{r}.{k}", getattr(true.region(r), k).mean, _est(profile["regions"][r][k])))
    for rec in profile["rates"]:
        tr = (speaker[rec["label"]] if speaker is not None
              else json.loads((samples / rec["label"] / "truth.json").read_text()))
        us = tr["utterances"]
        rate = 60.0 * sum(u["syllables"] for u in us) / sum(u["end"] - u["start"] for u in us)
        out.append((f"{rec['label']}.rate", rate, _est(rec["rate"])))
        for r in REGIONS:
            for k in ("s", "v", "wn"):
                out.append((f"{rec['label']}.{r}.{k}", tr["regions"][r][k], _est(rec[r][k])))
    return out


def _fmt(x):
    """Three significant digits, as the fit's own table prints them (62.0, 125, 3.11)."""
    return f"{x:#.3g}".rstrip(".")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("profile", help="a profile lipcal fit wrote from the three sample videos")
    ap.add_argument("--samples", default=str(ROOT / "sample_videos"), help="the sample videos' folder")
    ap.add_argument("--truth", help="the speaker the videos were rendered from (default: SAMPLES/profile.json; "
                                    "for other renderings of the samples, sample_videos/profile.json)")
    args = ap.parse_args(argv)
    from lipcal.errors import LipcalError
    from lipcal.profile import load_profile

    samples = Path(args.samples)
    try:
        profile = json.loads(Path(args.profile).read_text(encoding="utf-8"))
        true = load_profile(Path(args.truth) if args.truth else samples / "profile.json")
        table = rows(profile, samples, true)
    except (OSError, ValueError, KeyError, TypeError, LipcalError) as exc:
        print(f"sample_truth_table: {args.profile} is not a profile of the sample videos in {samples}, "
              f"or their truth is missing ({type(exc).__name__}: {exc}); write a profile with `make demo` "
              f"(demo_out/profile.json), and give --truth for renderings without their own profile.json",
              file=sys.stderr)
        return 2
    by = {name: (truth, est) for name, truth, est in table}
    print("| rate | region | s truth | s fitted [95%] | v truth | v fitted [95%] | wn truth | wn fitted [95%] |")
    print("|---|---|---|---|---|---|---|---|")
    errs = {"s": [], "v": [], "wn": []}
    for rec in profile["rates"]:
        for r in REGIONS:
            cells = [rec["label"], r.replace("_", " ")]
            for k in ("s", "v", "wn"):
                truth, (m, lo, hi) = by[f"{rec['label']}.{r}.{k}"]
                err = 100.0 * (m / truth - 1.0)
                errs[k].append(err)
                cells += [_fmt(truth), f"{_fmt(m)} [{_fmt(lo)}, {_fmt(hi)}] ({err:+.1f}%)"]
            print("| " + " | ".join(cells) + " |")
    print()
    for rec in profile["rates"]:
        truth, (m, lo, hi) = by[f"{rec['label']}.rate"]
        print(f"rate {rec['label']}: {m:.0f} [{lo:.0f}, {hi:.0f}] (truth {truth:.1f}, {100 * (m / truth - 1):+.1f}%)")
    for r in REGIONS:
        truth, (m, lo, hi) = by[f"{r}.xi"]
        print(f"xi {r}: {m:.3f} [{lo:.3f}, {hi:.3f}] (truth {truth:.2f})")
    st = profile["strategy"]
    probs = st["evidence"]["probabilities"]
    print(f"strategy: {st['label']} (P = {probs[st['label']]:.2f}); the sample speaker's: {true.strategy.label}")
    print(f"largest |error|: s and v {max(abs(e) for e in errs['s'] + errs['v']):.1f}%, "
          f"wn {max(abs(e) for e in errs['wn']):.1f}%")
    misses = [(name, truth, est) for name, truth, est in table if not est[1] <= truth <= est[2]]
    print(f"outside their 95% intervals: {len(misses)} of {len(table)}"
          + "".join(f"\n  {name}: truth {truth:.4g}, {_fmt(m)} [{_fmt(lo)}, {_fmt(hi)}]"
                    for name, truth, (m, lo, hi) in misses))
    return 0


if __name__ == "__main__":
    sys.exit(main())
