"""Syllable-count and rate error of lipcal's syllable counters: espeak-ng Mandarin, real English speech, samples.

One run, every counter side by side (``twoband``, the default; ``adaptive``; ``dejong``,
the plain de Jong & Wempe 2009 counter):

1. espeak-ng Mandarin (``cmn-latn-pinyin``) at four speeds; the true syllable count is
   the number of characters. Mean and RMS relative count error per counter, and the
   default counter's rate error against ``syllables / (speech duration)``, the duration
   from the waveform's first and last samples above 1% of full scale (espeak-ng pads
   with silence), with the counted and with the true count.
2. Real read English (``tests/data/speech``: GRID, LibriVox, CMU and praatio phrases,
   CMU ARCTIC; ``--extra DIR`` adds a set built with ``tools/build_speech_set.py
   --measure-only``): mean absolute and signed (bias) error per clip, per set; the
   default counter's error by utterance length; the rate with the true count given
   against the forced-aligned speech span.
3. Harder versions of the real clips (``--variants``): white noise and four-talker
   babble at 20/15/10 dB, 8 kHz, clipping, stereo with a silent channel, and how many
   clips the default counter states a low confidence for.
4. Bad input: silence, hiss, a tone, a synthetic melody, one syllable, clipping.
5. The lips as a second witness (``--lips``): GRID's five clips with the MediaPipe and
   dlib lip references (``tests/data/speech/grid_lips``), lips alone, audio alone, the
   visual span, the span and the added syllables, clean and with noise or babble.
6. The sample videos (sample_videos/<label>/video.mp4) against truth.json.

    python tools/bench_rate.py                       # sections 1, 2, 4, 6: ~2 minutes on 2 cores
    python tools/bench_rate.py --variants --lips     # everything: ~6 minutes
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import zlib
from pathlib import Path

import numpy as np
from scipy.io import wavfile

ROOT = Path(__file__).resolve().parents[1]
SPEECH = ROOT / "tests" / "data" / "speech"
SENTENCES = [
    "八百标兵奔北坡炮兵并排北边跑", "我们明年一起去南方旅游然后慢慢回来",
    "中国科学技术大学位于安徽省合肥市是一所著名的大学", "妈妈骂马马慢慢跑", "今天天气很好我们去公园散步吧",
    "老师让我们每天练习写字", "他说明天会来这里看你", "雨一直下个不停路上没有人", "你能不能帮我买一瓶牛奶",
    "那年冬天我们在北京认识了", "留恋你的温柔我们永远难忘", "明明拿了两个梨",
]
SPEEDS = (80, 175, 300, 450)  # espeak-ng words/min; about 100, 220, 430 and 590 syllables/min
COUNTERS = ("twoband", "adaptive", "dejong")
VARIANTS = ("white_20", "white_15", "white_10", "babble_20", "babble_15", "8k", "clip_0.3", "clip_0.1",
            "stereo_silent")


def speak(text, wpm, path):
    from pypinyin import Style, lazy_pinyin

    py = lazy_pinyin(text, style=Style.TONE3, neutral_tone_with_five=True)
    subprocess.run(["espeak-ng", "-v", "cmn-latn-pinyin", "-s", str(wpm), "-w", str(path), " ".join(py)],
                   check=True, capture_output=True)
    sr, x = wavfile.read(path)
    return x.astype(float) / 32768.0, sr, len(py)


def pct(v):
    return 100 * float(np.mean(v)) if len(v) else float("nan")


def mae(v):
    return 100 * float(np.mean(np.abs(v))) if len(v) else float("nan")


def rms(v):
    return 100 * float(np.sqrt(np.mean(np.square(v)))) if len(v) else float("nan")


def count(x, sr, method):
    from lipcal.rate import syllable_nuclei

    return int(syllable_nuclei(x, sr, method=method).size)


# ------------------------------------------------------------------ data
def load_set(folder):
    from lipcal.tracking.video import read_audio

    folder = Path(folder)
    meta = json.loads((folder / "clips.json").read_text())
    out = []
    for c in meta["clips"]:
        x, sr = read_audio(folder / c["file"])
        out.append(dict(c, x=x.astype(float), sr=sr, shipped=folder.resolve() == SPEECH.resolve()))
    return out


def _in(c, s):
    return s == "all" or c["set"] == s or (s == "shipped" and c["shipped"])


def active_power(x, sr):
    w = int(0.01 * sr)
    n = x.size // w
    e = (x[: n * w].reshape(n, w) ** 2).mean(axis=1)
    edb = 10 * np.log10(e + 1e-20)
    return e[edb > edb.max() - 25].mean()


def babble(pool, n, seed):
    rng = np.random.default_rng(seed)
    out = np.zeros(n)
    for _ in range(4):  # four talkers
        s = pool[rng.integers(len(pool))]
        s = np.tile(s, int(np.ceil(n / s.size)) + 1)
        o = rng.integers(s.size - n)
        out += s[o:o + n] / np.sqrt(np.mean(s ** 2))
    return out


def variant(x, sr, kind, seed, pool):
    from scipy.signal import resample_poly

    rng = np.random.default_rng(seed)
    if kind.startswith(("white", "babble")):
        snr = float(kind.split("_")[1])
        nz = rng.standard_normal(x.size) if kind.startswith("white") else babble(pool, x.size, seed)
        nz = nz / np.sqrt(np.mean(nz ** 2)) * np.sqrt(active_power(x, sr) / 10 ** (snr / 10))
        return x + nz, sr
    if kind == "8k":
        return resample_poly(x, 1, 2), sr // 2
    if kind.startswith("clip"):
        c = float(kind.split("_")[1]) * np.abs(x).max()  # clip at this fraction of the peak, renormalise
        return np.clip(x, -c, c) / c * 0.99, sr
    if kind == "stereo_silent":
        return np.stack([x, np.zeros_like(x)], axis=1), sr
    raise ValueError(kind)


def seed_of(name):
    return zlib.crc32(name.encode()) % 10000


# --------------------------------------------------------------- sections
def espeak_section():
    from lipcal.rate import utterances_from_audio

    print("1. espeak-ng Mandarin: syllable count error mean / rms per counter; rate error of the default counter")
    head = " | ".join(f"{c:>8} mean    rms" for c in COUNTERS)
    print(f"{'wpm':>4} {'syl/min':>7} | {head} | rate err counted (mean/rms) | count given (mean/rms)")
    with tempfile.TemporaryDirectory() as tmp:
        for wpm in SPEEDS:
            err = {c: [] for c in COUNTERS}
            e_rate, e_given, rates = [], [], []
            for i, s in enumerate(SENTENCES):
                x, sr, n = speak(s, wpm, Path(tmp) / f"{i}_{wpm}.wav")
                for c in COUNTERS:
                    err[c].append(count(x, sr, c) / n - 1)
                loud = np.flatnonzero(np.abs(x) > 0.01)
                true_rate = 60 * n / ((loud[-1] - loud[0]) / sr)
                u = utterances_from_audio(x, sr)
                if len(u) == 1:
                    e_rate.append(u[0].rate / true_rate - 1)
                    e_given.append(60 * n / u[0].duration / true_rate - 1)
                rates.append(true_rate)
            cells = " | ".join(f"{pct(err[c]):>12.1f}% {rms(err[c]):>5.1f}%" for c in COUNTERS)
            print(f"{wpm:>4} {np.mean(rates):>7.0f} | {cells} | {pct(e_rate):>12.1f}% / {rms(e_rate):4.1f}% "
                  f"| {pct(e_given):>10.1f}% / {rms(e_given):4.1f}%")


def real_section(clips):
    from lipcal.rate import utterances_from_audio

    real = [c for c in clips if c["set"] != "word"]
    sets = sorted({c["set"] for c in real}) + (["shipped"] if not all(c["shipped"] for c in real) else []) + ["all"]
    print(f"\n2. real speech: {len(real)} clips, {sum(c['syllables'] for c in real)} syllables; per clip mean "
          "|count/true - 1| / mean signed error (bias)")
    size = {s: sum(1 for c in real if _in(c, s)) for s in sets}
    print(f"{'counter':>9} | " + " | ".join(f"{f'{s} ({size[s]})':>15}" for s in sets) + " | outside the truth range")
    counts = {}
    for m in COUNTERS:
        cells = []
        counts[m] = {c["id"]: count(c["x"], c["sr"], m) for c in clips}
        for s in sets:
            e = [counts[m][c["id"]] / c["syllables"] - 1 for c in real if _in(c, s)]
            cells.append(f"{mae(e):6.1f}% {pct(e):+6.1f}%")
        out = [0 if lo <= counts[m][c["id"]] <= hi else min(abs(counts[m][c["id"]] - lo), abs(counts[m][c["id"]] - hi))
               / c["syllables"] for c in real for lo, hi in [c["syllables_range"]]]
        print(f"{m:>9} | " + " | ".join(f"{v:>15}" for v in cells) + f" | {mae(out):5.1f}%")
    words = [c for c in clips if c["set"] == "word"]
    if words:
        print("one-syllable words, counted by each counter: "
              + "; ".join(f"{m} " + " ".join(f"{counts[m][c['id']]}" for c in words) for m in COUNTERS)
              + f" ({', '.join(c['id'] for c in words)})")
    e = np.array([counts["twoband"][c["id"]] / c["syllables"] - 1 for c in real])
    n = np.array([c["syllables"] for c in real])
    print("twoband count error by utterance length (bias, sd, rms):")
    for lo, hi in ((1, 6), (7, 10), (11, 30)):
        sel = (n >= lo) & (n <= hi)
        if sel.sum() > 1:
            print(f"  {lo:2}-{hi:2} syllables: {sel.sum():2} clips  {pct(e[sel]):+5.1f}%  "
                  f"{100 * e[sel].std(ddof=1):4.1f}%  {rms(e[sel]):4.1f}%")
    boot = np.random.default_rng(0).choice(e, size=(2000, e.size)).mean(axis=1)
    print(f"  all: bias {pct(e):+.1f}% (95% bootstrap {100 * np.percentile(boot, 2.5):+.1f}% to "
          f"{100 * np.percentile(boot, 97.5):+.1f}%), sd {100 * e.std(ddof=1):.1f}%")
    # rate with the true count: the audio's speech span against the forced alignment's
    rel = []
    for c in real:
        if not c.get("aligned_span"):
            continue
        u = utterances_from_audio(c["x"], c["sr"])
        if u:
            a0, a1 = c["aligned_span"]
            rel.append((a1 - a0) / (u[-1].end - u[0].start) - 1)
    print(f"rate with the true count given (audio's edges) against the forced-aligned span: {len(rel)} clips, "
          f"mean {pct(rel):+.1f}%, sd {100 * np.std(rel, ddof=1):.1f}%, within 5%: {int(np.sum(np.abs(rel) <= 0.05))}"
          f"/{len(rel)}")
    return counts


def variants_section(clips):
    from lipcal.rate import syllable_nuclei, utterances_from_audio

    real = [c for c in clips if c["set"] != "word"]
    pool = [c["x"] for c in real if c["set"] == "librivox"]
    sets = sorted({c["set"] for c in real})
    print(f"\n3. harder versions of the {len(real)} real clips: MAE / bias per set ({', '.join(sets)}); "
          "low = clips the default counter states a low confidence for")
    for kind in ("clean",) + VARIANTS:
        res = {m: {s: [] for s in sets} for m in ("adaptive", "twoband")}
        low = 0
        for c in real:
            x, sr = (c["x"], c["sr"]) if kind == "clean" else variant(c["x"], c["sr"], kind, seed_of(c["id"]), pool)
            res["adaptive"][c["set"]].append(syllable_nuclei(x, sr, method="adaptive").size / c["syllables"] - 1)
            u = utterances_from_audio(x, sr)
            res["twoband"][c["set"]].append(sum(v.syllables for v in u) / c["syllables"] - 1)
            low += any(v.low_confidence for v in u) or not u
        cell = lambda m: " | ".join(f"{mae(res[m][s]):5.1f}/{pct(res[m][s]):+6.1f}" for s in sets)  # noqa: E731
        print(f"{kind:14} adaptive {cell('adaptive')}   twoband {cell('twoband')}   low {low}/{len(real)}")


def bad_section(clips):
    from lipcal.errors import LipcalError
    from lipcal.rate import measure_rate

    print("\n4. bad input (lipcal rate): the result or the message")
    sr = 16000
    t = np.arange(3 * sr) / sr
    rng = np.random.default_rng(0)
    notes = 440.0 * 2 ** (np.array([0, 4, 7, 12, 7, 4, 0, 5, 9, 12, 9, 5]) / 12)
    melody = np.concatenate([sum(np.sin(2 * np.pi * f * k * t[: sr // 4]) / k for k in (1, 2, 3))
                             * np.minimum(1, 8 * (1 - t[: sr // 4] / 0.25)) for f in notes])
    cases = {"silence": np.zeros(3 * sr), "hiss": 1e-3 * rng.standard_normal(3 * sr),
             "tone 440 Hz": 0.3 * np.sin(2 * np.pi * 440 * t), "melody (synthetic)": 0.2 * melody}
    by_id = {c["id"]: c for c in clips}
    if "cards_004_five" in by_id:
        cases["one syllable (five)"] = by_id["cards_004_five"]["x"]
    if "grid_bbaf2n" in by_id:
        g = by_id["grid_bbaf2n"]["x"]
        c = 0.05 * np.abs(g).max()
        cases["GRID clipped at 5%"] = np.clip(g, -c, c) / c * 0.99
        cases["GRID stereo, one channel silent"] = np.stack([g, np.zeros_like(g)], axis=1)
    with tempfile.TemporaryDirectory() as tmp:
        for name, x in cases.items():
            p = Path(tmp) / "a.wav"
            wavfile.write(p, sr, (np.clip(x, -1, 1) * 32767).astype(np.int16))
            try:
                rep = measure_rate(p)
                u = rep.utterances
                why = "; ".join(sorted({v.low_confidence for v in u if v.low_confidence})) or "confident"
                notes_ = "; ".join(rep.audio_check.notes())
                print(f"  {name:32} {len(u)} utterance(s), {sum(v.syllables for v in u)} syllables: {why}"
                      + (f" [{notes_}]" if notes_ else ""))
            except LipcalError as exc:
                print(f"  {name:32} {type(exc).__name__}: {str(exc).replace(str(p), 'FILE')}")
        if "grid_bbaf2n" in by_id:
            from scipy.signal import resample_poly

            p = Path(tmp) / "b.wav"
            wavfile.write(p, 8000, (resample_poly(by_id["grid_bbaf2n"]["x"], 1, 2) * 32767).astype(np.int16))
            rep = measure_rate(p)
            print(f"  {'GRID at 8 kHz':32} {len(rep.utterances)} utterance(s), "
                  f"{sum(v.syllables for v in rep.utterances)} syllables (true 6) "
                  f"[{'; '.join(rep.audio_check.notes())}]")


def lips_section(clips):
    import csv

    from lipcal.rate import utterances_from_audio
    from lipcal.witness import combine_with_lips

    grid = [c for c in clips if c["set"] == "grid"]
    pool = [c["x"] for c in clips if c["set"] == "librivox"]
    lips_dir = SPEECH / "grid_lips"
    if not grid or not lips_dir.is_dir():
        return
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import find_peaks

    print(f"\n5. lips as a second witness, GRID ({len(grid)} clips, {sum(c['syllables'] for c in grid)} syllables): "
          "MAE / bias of the count")
    for ref in ("mediapipe", "dlib"):
        series = {}
        for c in grid:
            rows = list(csv.DictReader((lips_dir / ref / f"{c['id'][5:]}.csv").read_text().splitlines()))
            t = np.array([float(r["t"]) for r in rows])
            o = np.array([float(r["lower_inner_y"]) - float(r["upper_inner_y"]) for r in rows])
            series[c["id"]] = (t, o)
        for kind in ("clean", "white_10", "babble_20", "babble_15"):
            res = {k: [] for k in ("lips", "adaptive", "+span", "+span+add", "twoband", "+span ", "+span+add ")}
            for c in grid:
                x, sr = (c["x"], c["sr"]) if kind == "clean" else variant(c["x"], c["sr"], kind, seed_of(c["id"][5:]),
                                                                          pool)
                t, o = series[c["id"]]
                lo, hi = np.percentile(o, [5, 95])
                s = gaussian_filter1d(o, 0.7)
                pk, _ = find_peaks(s, prominence=0.08 * (hi - lo))
                op = t[o > lo + 0.25 * (hi - lo)]
                n_lips = int(np.sum((t[pk] >= op[0] - 0.18) & (t[pk] <= op[-1] + 0.18)))
                res["lips"].append(n_lips / c["syllables"] - 1)
                for m, sfx in (("adaptive", ""), ("twoband", " ")):
                    u = utterances_from_audio(x, sr, method=m)
                    res[m].append(sum(v.syllables for v in u) / c["syllables"] - 1)
                    for add, key in ((False, "+span" + sfx), (True, "+span+add" + sfx)):
                        comb = combine_with_lips(u, t, o, add=add)
                        res[key].append(sum(v.syllables for v in comb.utterances) / c["syllables"] - 1)
            print(f"  {ref:9} {kind:9} "
                  + "  ".join(f"{k.strip()} {mae(v):4.1f}/{pct(v):+5.1f}" for k, v in res.items()))


def samples_section():
    from lipcal.rate import measure_rate

    samples = ROOT / "sample_videos"
    print("\n6. sample videos (espeak-ng speech track): utterances found, syllables counted/true, rate error")
    for label in ("slow", "habitual", "fast"):
        folder = samples / label
        if not (folder / "video.mp4").exists():
            continue
        truth = json.loads((folder / "truth.json").read_text())
        for method, text in [(m, None) for m in COUNTERS] + [("twoband", truth["text"])]:
            rep = measure_rate(folder / "video.mp4", text=text, method=method)
            errs = [u.rate / tu["rate"] - 1 for u, tu in zip(rep.utterances, truth["utterances"])]
            counts = [f"{u.syllables}/{tu['syllables']}" for u, tu in zip(rep.utterances, truth["utterances"])]
            print(f"  {label:8} {'text' if text else method:8}: {len(rep.utterances)}/{len(truth['utterances'])} "
                  f"utterances, syllables {' '.join(counts)}, rate error " + " ".join(f"{100 * e:+.1f}%" for e in errs))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--extra", action="append", default=[], metavar="DIR",
                    help="another real-speech set (clips.json + FLAC, tools/build_speech_set.py --measure-only)")
    ap.add_argument("--variants", action="store_true", help="noise, babble, 8 kHz, clipping, stereo (section 3)")
    ap.add_argument("--lips", action="store_true", help="the lips as a second witness on GRID (section 5)")
    ap.add_argument("--no-espeak", action="store_true", help="skip section 1")
    args = ap.parse_args(argv)
    if not args.no_espeak:
        espeak_section()
    clips = load_set(SPEECH) if (SPEECH / "clips.json").exists() else []
    for d in args.extra:
        clips += load_set(d)
    if clips:
        real_section(clips)
        if args.variants:
            variants_section(clips)
        bad_section(clips)
        if args.lips:
            lips_section(clips)
    samples_section()
    return 0


if __name__ == "__main__":
    sys.exit(main())
