"""Render lipcal's sample videos: one synthetic speaker at a slow, a habitual and a fast rate.

The speaker's profile is *not* the bundled default (so that fitting the default
cannot pass by accident): lower damping (xi 0.30 upper, 0.27 lower against 0.40
and 0.35), different reference displacements and speeds (upper 2.5 mm at
62 mm/s, lower 5.0 mm at 125 mm/s, against 3/55 and 6/110), hence natural
frequencies 30-33% higher, and steeper force-rate slopes (lower lip +0.35% per
syllable/min; upper +0.25% below a knee at 215 and +0.55% above it). Like the
paper's speaker it keeps its lip speed as the rate changes (keep_velocity), so
its gestures shrink with rate: lower-lip s = 7.5, 5.0 and 3.6 mm at 117, 190
and 286 syllables/min (eq. 12).

It reads the bilabial-rich tongue twister 八百标兵奔北坡，炮兵并排北边跑。 at 117,
190 and 286 syllables/min (the paper's slow, habitual and fast rates), repeated
1, 2 and 3 times: each repetition is one utterance, animated from rest with
0.5 s of rest before and after, so consecutive utterances are 1.0 s apart (a
pause that audio-based utterance detection with a 0.8 s minimum finds). Video:
640x480, 30 fps, H.264 (crf 23), the espeak-ng speech track (AAC), smooth head
motion of up to 3 px per axis, sensor noise of sd 2.5 levels.

Writes, for label in slow, habitual, fast: ``sample_videos/<label>/video.mp4``,
``truth.json`` and ``points.csv`` (the layout of sample_videos/README.md),
``sample_videos/profile.json`` and ``sample_videos/README.md``; and the one-video
speaker ``sample_videos/speaker.mp4``: the same speaker reading the passage at the
three rates in one recording, as the paper's speakers did (slow once, habitual
twice, fast three times, 1 s between the sentences and 2.5 s between the rates),
with ``speaker.truth.json`` (each rate's truth under ``rates``) and ``speaker.points.csv``.
``truth.json``, ``points.csv`` and the rendered frames are deterministic for a
seed; the H.264 bytes themselves can differ slightly between runs (x264 here is
not bit-reproducible from run to run), within the encoder's error.

Run from the repository root: ``python tools/make_sample_videos.py`` (about a
minute). ``--size 320x240 --seconds 2 --out DIR`` makes a small short version
(the tests use it).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from lipcal.model import viscoelastic as ve
from lipcal.profile import Estimate, Profile, atomic_write_bytes, default_profile, provenance, save_profile
from lipcal.synth import animate
from lipcal.synth.animation import Animation
from lipcal.synth.render import POINT_NAMES, render_video

ROOT = Path(__file__).resolve().parents[1]
PASSAGE = "八百标兵奔北坡，炮兵并排北边跑。"
RATES = {"slow": (117.0, 1), "habitual": (190.0, 2), "fast": (286.0, 3)}
REST_S = 0.5
BLOCK_REST_S = 1.25  # rest before and after each rate's block of the one-video speaker
RENDER = {"size": (640, 480), "fps": 30.0, "head_motion_px": 3.0, "noise_sd": 2.5, "crf": 23, "audio": True}
SEED = 20091010


# ------------------------------------------------------------------ the speaker
def _region(s, v, xi, unit):
    a = ve.force_per_mass_from_gesture(s=s, v=v, xi=xi, nonlinear_unit_mm=unit)
    wn = ve.natural_frequency_from_gesture(s=s, v=v, xi=xi)
    return a, {
        "xi": Estimate.exact(xi).to_dict(),
        "wn": Estimate.exact(round(wn, 4)).to_dict(),
        "s_ref": Estimate.exact(s).to_dict(),
        "v_ref": Estimate.exact(v).to_dict(),
    }


def sample_profile():
    """The sample speaker's true profile (exact estimates: sd 0)."""
    base = default_profile().to_dict()
    ref = base["model"]["reference_rate"]
    unit = base["units"]["nonlinear_length_mm"]
    a_low, lower = _region(5.0, 125.0, 0.27, unit)
    slope = 0.0035 * a_low
    lower["force"] = {"model": "linear", "slope": Estimate.exact(round(slope, 4)).to_dict(),
                      "intercept": Estimate.exact(round(a_low - slope * ref, 3)).to_dict(),
                      "valid_range": [100.0, 320.0]}
    a_up, upper = _region(2.5, 62.0, 0.30, unit)
    knee = 215.0
    s_lo, s_hi = 0.0025 * a_up, 0.0055 * a_up
    upper["force"] = {"model": "piecewise_linear", "knee": Estimate.exact(knee).to_dict(),
                      "at_knee": Estimate.exact(round(a_up + s_lo * (knee - ref), 3)).to_dict(),
                      "slope_low": Estimate.exact(round(s_lo, 4)).to_dict(),
                      "slope_high": Estimate.exact(round(s_hi, 4)).to_dict(),
                      "valid_range": [100.0, 320.0]}
    base.update({
        "name": "lipcal sample speaker (synthetic)",
        "description": ("The known speaker of lipcal's sample videos; written by tools/make_sample_videos.py. "
                        "Deliberately unlike the default profile."),
        "regions": {"upper_lip": upper, "lower_lip": lower},
        "rates": [],
        "strategy": {"label": "keep_velocity", "speed_share": Estimate.exact(1.0).to_dict(),
                     "evidence": {"method": "synthetic", "note": "ground truth of the sample videos"}},
        "diagnostics": {"note": "ground truth, not fitted"},
        "provenance": {**provenance(seed=SEED), "created": "2026-12-14T00:00:00+00:00"},
    })
    return Profile.from_dict(base)


# ------------------------------------------------------------ the animation
def concatenate(parts):
    """One :class:`Animation` from several, back to back (times shifted by whole frames)."""
    fps = parts[0].fps
    out = {k: [] for k in ("upper_lip", "lower_lip", "width", "protrusion", "upper_raw", "lower_raw", "viseme")}
    syllables, gestures = [], []
    offset_frames = 0
    n_syl = 0
    for a in parts:
        off = offset_frames / fps
        for k in out:
            out[k].append(np.asarray(getattr(a, k)))
        for s in a.syllables:
            syllables.append(replace(s, index=s.index + n_syl, start=s.start + off,
                                     initial_end=s.initial_end + off, end=s.end + off))
        for g in a.gestures:
            gestures.append(replace(g, onset=g.onset + off, syllable=g.syllable + n_syl if g.syllable >= 0 else -1))
        offset_frames += a.n_frames
        n_syl += len(a.syllables)
    n = offset_frames
    arrays = {k: np.concatenate(v) for k, v in out.items()}
    return Animation(fps=fps, t=np.arange(n) / fps, rate=parts[0].rate, text="".join(a.text for a in parts),
                     syllables=tuple(syllables), gestures=tuple(gestures), regions=dict(parts[0].regions),
                     **arrays)


def make_animation(profile, rate, repeats, *, text=PASSAGE, max_seconds=None):
    parts = [animate(text, profile=profile, rate=rate, fps=RENDER["fps"], lead_in=REST_S, lead_out=REST_S)
             for _ in range(repeats)]
    anim = concatenate(parts)
    if max_seconds is not None and anim.duration > max_seconds:
        anim = truncate(anim, int(round(max_seconds * anim.fps)))
    return anim


def truncate(anim, n):
    """The first ``n`` frames (syllables and gestures that start in them)."""
    end = n / anim.fps
    kw = {k: np.asarray(getattr(anim, k))[:n] for k in
          ("t", "upper_lip", "lower_lip", "width", "protrusion", "upper_raw", "lower_raw", "viseme")}
    return Animation(fps=anim.fps, rate=anim.rate, text=anim.text, regions=dict(anim.regions),
                     syllables=tuple(s for s in anim.syllables if s.start < end),
                     gestures=tuple(g for g in anim.gestures if g.onset < end), **kw)


def speaker_animation(profile, *, text=PASSAGE, block_rest=BLOCK_REST_S):
    """The one-video speaker: each rate of :data:`RATES` in turn, its repetitions back to back.

    Returns the animation and, per rate label, ``(rate, first frame, frame count, its animations)``.
    """
    parts, blocks, frame = [], {}, 0
    for label, (rate, repeats) in RATES.items():
        block = []
        for k in range(repeats):
            block.append(animate(text, profile=profile, rate=rate, fps=RENDER["fps"],
                                 lead_in=block_rest if k == 0 else REST_S,
                                 lead_out=block_rest if k == repeats - 1 else REST_S))
        n = sum(a.n_frames for a in block)
        blocks[label] = (rate, frame, n, block)
        frame += n
        parts += block
    return concatenate(parts), blocks


# ------------------------------------------------------------------ truth
def utterances(anim, min_pause=0.8):
    """Syllable runs separated by at least ``min_pause`` s; rate includes the pauses inside."""
    runs, cur = [], []
    for s in anim.syllables:
        if cur and s.start - cur[-1].end >= min_pause:
            runs.append(cur)
            cur = []
        cur.append(s)
    if cur:
        runs.append(cur)
    return [{"start": r[0].start, "end": r[-1].end, "syllables": len(r),
             "rate": 60.0 * len(r) / (r[-1].end - r[0].start)} for r in runs]


def measured(anim):
    """Mean over opening gestures of the target step and step / (T/4), per region."""
    out = {}
    for name in ("upper_lip", "lower_lip"):
        reg = anim.regions[name]
        t4 = ve.contraction_time(xi=reg.xi, wn=reg.wn)
        steps = [g.step for g in anim.gestures if g.region == name and g.kind == "opening"]
        s = float(np.mean(steps)) if steps else float("nan")
        out[name] = {"s": s, "v": s / t4, "n_gestures": len(steps)}
    return out


def truth_dict(anim, result, profile, render):
    return {
        "rate": anim.rate,
        "text": anim.text,
        "fps": result.fps,
        "size": list(result.size),
        "mm_per_px": result.mm_per_px,
        "n_frames": result.n_frames,
        "profile": profile.to_dict(),
        "regions": {k: {"xi": r.xi, "wn": r.wn, "s": r.s, "v": r.v, "force_per_mass": r.force_per_mass}
                    for k, r in anim.regions.items()},
        "utterances": utterances(anim),
        "syllables": [{"index": s.index, "text": s.text, "pinyin": s.pinyin, "initial": s.initial,
                       "final": s.final, "start": s.start, "initial_end": s.initial_end, "end": s.end}
                      for s in anim.syllables],
        "gestures": [{"region": g.region, "onset": g.onset, "start_target": g.start_target, "target": g.target,
                      "kind": g.kind, "syllable": g.syllable} for g in anim.gestures],
        "measured": measured(anim),
        "render": {"head_motion_px": render["head_motion_px"], "noise_sd": render["noise_sd"],
                   "crf": render["crf"], "seed": render["seed"], "audio": render["audio"]},
        "point_names": list(POINT_NAMES),
        "coordinates": "image px, x right, y down, pixel centres at integers (OpenCV)",
    }


def points_csv(anim, result):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    header = ["frame", "t"] + [f"{n}_{c}" for n in POINT_NAMES for c in ("x", "y")] + \
        ["head_dx", "head_dy", "upper_lip_mm", "lower_lip_mm", "width_mm"]
    w.writerow(header)
    for i in range(result.n_frames):
        row = [i, f"{i / result.fps:.6f}"] + [f"{v:.4f}" for v in result.points[i].ravel()] + \
            [f"{v:.4f}" for v in result.head[i]] + \
            [f"{anim.upper_lip[i]:.5f}", f"{anim.lower_lip[i]:.5f}", f"{anim.width[i]:.5f}"]
        w.writerow(row)
    return buf.getvalue().encode("utf-8")


def make_one(label, rate, repeats, out_dir, *, profile, size, seconds=None, seed=SEED, progress=None):
    folder = Path(out_dir) / label
    folder.mkdir(parents=True, exist_ok=True)
    anim = make_animation(profile, rate, repeats, max_seconds=seconds)
    render = dict(RENDER, size=size, seed=int(seed) + int(rate))
    result = render_video(anim, folder / "video.mp4", size=size, fps=render["fps"], audio=render["audio"],
                          head_motion_px=render["head_motion_px"], noise_sd=render["noise_sd"],
                          crf=render["crf"], seed=render["seed"], progress=progress)
    atomic_write_bytes(folder / "truth.json",
                       (json.dumps(truth_dict(anim, result, profile, render), indent=1, ensure_ascii=False)
                        + "\n").encode("utf-8"))
    atomic_write_bytes(folder / "points.csv", points_csv(anim, result))
    return folder, result


def make_speaker(out_dir, *, profile, size, seed=SEED, progress=None):
    """Render ``speaker.mp4`` with ``speaker.truth.json`` and ``speaker.points.csv`` into ``out_dir``."""
    out = Path(out_dir)
    anim, blocks = speaker_animation(profile)
    render = dict(RENDER, size=size, seed=int(seed) + 1)
    result = render_video(anim, out / "speaker.mp4", size=size, fps=render["fps"], audio=render["audio"],
                          head_motion_px=render["head_motion_px"], noise_sd=render["noise_sd"],
                          crf=render["crf"], seed=render["seed"], progress=progress)
    truth = truth_dict(anim, result, profile, render)
    for key in ("rate", "regions", "measured"):   # per rate, under "rates"
        truth.pop(key)
    truth["rates"] = {}
    for label, (rate, first, n, parts) in blocks.items():
        one = concatenate(parts)
        off = first / anim.fps
        truth["rates"][label] = {
            "rate": rate, "start": off, "end": off + n / anim.fps,
            "regions": {k: {"xi": r.xi, "wn": r.wn, "s": r.s, "v": r.v, "force_per_mass": r.force_per_mass}
                        for k, r in one.regions.items()},
            "utterances": [dict(u, start=u["start"] + off, end=u["end"] + off) for u in utterances(one)],
            "measured": measured(one),
        }
    atomic_write_bytes(out / "speaker.truth.json",
                       (json.dumps(truth, indent=1, ensure_ascii=False) + "\n").encode("utf-8"))
    atomic_write_bytes(out / "speaker.points.csv", points_csv(anim, result))
    return result


def readme(profile, results):
    """The sample folder's README.md (regenerated with the videos)."""
    lines = [
        "# lipcal sample videos",
        "",
        "Rendered by `tools/make_sample_videos.py` (do not edit by hand): one synthetic speaker "
        f"(`profile.json`, {profile.strategy.label}) reading {PASSAGE} over a real face photograph "
        "(scikit-image's astronaut), with the espeak-ng speech track, head motion and sensor noise, H.264.",
        "",
        "| folder | rate (syllables/min) | repetitions | frames | seconds | video size | mm per px |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, (rate, repeats, res, size) in results.items():
        lines.append(f"| {label} | {rate:g} | {repeats} | {res.n_frames} | {res.n_frames / res.fps:.1f} | "
                     f"{size / 1024:.0f} KiB | {res.mm_per_px:.4f} |")
    lines += [
        "",
        "Each folder: `video.mp4`, `truth.json` (every parameter: the generating profile, the true xi, wn, s, v and "
        "F/m at the rate, utterances, syllable timing, gesture targets, render settings) and `points.csv` (per "
        "frame: image x, y of left_corner, right_corner, upper_outer, upper_inner, lower_inner, lower_outer, the "
        "head offset, and the true upper_lip_mm, lower_lip_mm, width_mm). Image coordinates are pixels, x right, "
        "y down, pixel centres at integers. Frame 0 is the rest shape (lips lightly closed).",
        "",
        "`speaker.mp4` is the same speaker in one recording, as a user would bring one: the passage once at "
        "117, twice at 190 and three times at 286 syllables/min, 1 s between the sentences and 2.5 s between "
        "the rates (the main command of the README fits it). `speaker.truth.json` holds the truth of each "
        "rate under `rates` (its span in the video, utterances, xi, wn, s, v); `speaker.points.csv` the points "
        "as above.",
        "",
        f"Render settings: {RENDER['size'][0]}x{RENDER['size'][1]}, {RENDER['fps']:g} fps, crf {RENDER['crf']}, "
        f"head motion up to {RENDER['head_motion_px']:g} px per axis, noise sd {RENDER['noise_sd']:g} levels.",
        "",
    ]
    return "\n".join(lines).encode("utf-8")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "sample_videos"), help="output folder (default: sample_videos/)")
    ap.add_argument("--size", default="640x480", help="WxH px (default 640x480)")
    ap.add_argument("--seconds", type=float, default=None, help="cut each video to this many seconds")
    ap.add_argument("--only", choices=(*RATES, "speaker"), action="append", help="render only these")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    profile = sample_profile()
    save_profile(profile, out / "profile.json")
    results = {}
    for label, (rate, repeats) in RATES.items():
        if args.only and label not in args.only:
            continue
        folder, res = make_one(label, rate, repeats, out, profile=profile, size=(w, h), seconds=args.seconds)
        size = (folder / "video.mp4").stat().st_size
        results[label] = (rate, repeats, res, size)
        print(f"{label}: {rate:g} syllables/min, {res.n_frames} frames ({res.n_frames / res.fps:.1f} s), "
              f"{size / 1024:.0f} KiB -> {folder}")
    if not args.only or "speaker" in args.only:
        res = make_speaker(out, profile=profile, size=(w, h))
        size = (out / "speaker.mp4").stat().st_size
        print(f"speaker: the three rates in one video, {res.n_frames} frames ({res.n_frames / res.fps:.1f} s), "
              f"{size / 1024:.0f} KiB -> {out / 'speaker.mp4'}")
    if not args.only and args.seconds is None and (w, h) == RENDER["size"]:
        atomic_write_bytes(out / "README.md", readme(profile, results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
