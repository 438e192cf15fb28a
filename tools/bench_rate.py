"""Syllable-count and rate error of lipcal's counter against the plain de Jong & Wempe counter.

Mandarin sentences are spoken by espeak-ng (``cmn-latn-pinyin``) at four speeds;
the true syllable count is the number of characters. For each speed the script
prints the mean and RMS relative count error of both counters, and the rate
error of lipcal's utterance rate against ``syllables / (speech duration)``,
where the speech duration is taken from the waveform's first and last samples
above 1% of full scale (espeak-ng pads with silence). Then, on the sample
videos (sample_videos/<label>/video.mp4), the rate of each utterance from the
audio alone and with the transcript against truth.json.

    python tools/bench_rate.py            # ~1 minute on one core
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.io import wavfile

SENTENCES = [
    "八百标兵奔北坡炮兵并排北边跑", "我们明年一起去南方旅游然后慢慢回来",
    "中国科学技术大学位于安徽省合肥市是一所著名的大学", "妈妈骂马马慢慢跑", "今天天气很好我们去公园散步吧",
    "老师让我们每天练习写字", "他说明天会来这里看你", "雨一直下个不停路上没有人", "你能不能帮我买一瓶牛奶",
    "那年冬天我们在北京认识了", "留恋你的温柔我们永远难忘", "明明拿了两个梨",
]
SPEEDS = (80, 175, 300, 450)  # espeak-ng words/min; about 100, 220, 430 and 590 syllables/min


def speak(text, wpm, path):
    from pypinyin import Style, lazy_pinyin

    py = lazy_pinyin(text, style=Style.TONE3, neutral_tone_with_five=True)
    subprocess.run(["espeak-ng", "-v", "cmn-latn-pinyin", "-s", str(wpm), "-w", str(path), " ".join(py)],
                   check=True, capture_output=True)
    sr, x = wavfile.read(path)
    return x.astype(float) / 32768.0, sr, len(py)


def main():
    from lipcal.rate import syllable_nuclei, utterances_from_audio

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for wpm in SPEEDS:
            e_new, e_old, e_rate, rates = [], [], [], []
            for i, s in enumerate(SENTENCES):
                x, sr, n = speak(s, wpm, Path(tmp) / f"{i}_{wpm}.wav")
                e_new.append(syllable_nuclei(x, sr).size / n - 1)
                e_old.append(syllable_nuclei(x, sr, method="dejong").size / n - 1)
                loud = np.flatnonzero(np.abs(x) > 0.01)
                true_rate = 60 * n / ((loud[-1] - loud[0]) / sr)
                u = utterances_from_audio(x, sr)
                if len(u) == 1:
                    e_rate.append(u[0].rate / true_rate - 1)
                rates.append(true_rate)
            rows.append((wpm, np.mean(rates), e_old, e_new, e_rate))
    print(f"{'espeak wpm':>10} {'syl/min':>8} | {'de Jong mean':>12} {'rms':>6} | {'lipcal mean':>11} {'rms':>6} "
          f"| {'rate err mean':>13} {'rms':>6}")
    for wpm, r, old, new, er in rows:
        pct = lambda v: 100 * np.mean(v)  # noqa: E731
        rms = lambda v: 100 * np.sqrt(np.mean(np.square(v)))  # noqa: E731
        print(f"{wpm:>10} {r:>8.0f} | {pct(old):>11.1f}% {rms(old):>5.1f}% | {pct(new):>10.1f}% {rms(new):>5.1f}% "
              f"| {pct(er):>12.1f}% {rms(er):>5.1f}%")
    samples = Path(__file__).resolve().parents[1] / "sample_videos"
    import json

    from lipcal.rate import measure_rate

    for label in ("slow", "habitual", "fast"):
        folder = samples / label
        if not (folder / "video.mp4").exists():
            continue
        truth = json.loads((folder / "truth.json").read_text())
        for text in (None, truth["text"]):
            rep = measure_rate(folder / "video.mp4", text=text)
            errs = [u.rate / tu["rate"] - 1 for u, tu in zip(rep.utterances, truth["utterances"])]
            counts = [f"{u.syllables}/{tu['syllables']}" for u, tu in zip(rep.utterances, truth["utterances"])]
            print(f"sample {label:8} ({'text' if text else 'audio'}): {len(rep.utterances)}/"
                  f"{len(truth['utterances'])} utterances, syllables {' '.join(counts)}, rate error "
                  + " ".join(f"{100 * e:+.1f}%" for e in errs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
