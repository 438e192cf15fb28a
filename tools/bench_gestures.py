"""s, v, wn and xi from lipcal.gestures against the sample videos' truth.

For each sample video (sample_videos/<slow|habitual|fast>/), the visible lip
displacements of points.csv (what a perfect tracker would see, mm) are fitted
with :func:`lipcal.gestures.fit_lips`, once as they are and once with 0.1 mm of
Gaussian tracking noise added (contact threshold 0.3 mm); the opening gestures
inside the utterances are averaged and compared with truth.json's ``measured``
(mean opening step and step / (T/4)) and ``regions`` (wn, xi).

    python tools/bench_gestures.py        # ~2-3 minutes on one core
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main():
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
