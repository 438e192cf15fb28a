# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Running and scoring a VCMRT study
#
# The paper evaluates its synthetic lips with two listening-free "viewing" tests
# (section 5): the VCMRT (visible Chinese modified rhyme test: see a reference clip,
# pick which of two synthetic animations of a syllable pair matches, rate it) and the
# DAM (rate six features 0-100). `lipcal.evaluate` builds the study as a static browser
# page, and scores the CSV the page downloads the paper's way.
#
# This notebook:
#
# 1. builds a small study (`make_study`): the profile under test is the bundled sample
#    speaker's, the reference clips are the synthesizer's rendering from the default
#    profile (no real video here; the page says so);
# 2. looks at the item weights (the visual distance of the pair, from the confusion
#    tree of initials plus the finals' lip features; weight 0 = identical visemes,
#    dropped);
# 3. simulates ten viewers with a seeded random generator (a stated observer model, not
#    a person: see below) and writes the responses CSV;
# 4. scores it (`read_responses`, `score_responses`) and prints it beside Table 1.
#
# Run as a script (`python notebooks/03_vcmrt_study.py`) or in Jupyter via jupytext.
# Files are written to the working directory.

# %%
import csv
import json
import os
from pathlib import Path

import matplotlib

if not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import lipcal
from lipcal.evaluate import default_tree, item_weight, make_study, read_responses, score_responses
from lipcal.evaluate.items import DAM_FEATURES, in_carrier
from lipcal.evaluate.objective import curves_from_animation, dtw
from lipcal.evaluate.score import COLUMNS, PAPER_TABLE1, paper_table
from lipcal.profile import default_profile, load_profile
from lipcal.synth import animate

SAMPLES = Path(os.environ.get("LIPCAL_SAMPLES", Path(lipcal.__file__).resolve().parents[1] / "sample_videos"))
OUT = Path.cwd()
under_test = load_profile(SAMPLES / "profile.json")
reference = default_profile()

# %% [markdown]
# ## 1. A small study
#
# Three of the paper's figure-9 pairs as single-syllable items, one double- and one
# triple-syllable item joined from them, at the three rates, plus the DAM clips. Clips
# are small (160x120) to keep this quick; a real study uses the default 320x240 or more.

# %%
pairs = [("ban", "fan"), ("zai", "zhai"), ("sao", "bao")]
study = make_study(OUT / "study", profile=under_test, reference_profile=reference, pairs=pairs,
                   n_double=1, n_triple=1, size=(160, 120), seed=7, overwrite=True)
print(f"{study.path.name}: {study.n_vcmrt} VCMRT items, {study.n_dam} DAM items, {study.n_stimuli} clips, "
      f"reference clips: {study.reference_kind}")
for w in study.warnings:
    print("warning:", w)

# The page's data: window.LIPCAL_STUDY = {...};
raw = (study.path / "study-data.js").read_text(encoding="utf-8")
manifest = json.loads(raw[raw.index("{"):raw.rindex("}") + 1])
print(manifest["reference_note"])

# %% [markdown]
# ## 2. Item weights
#
# A VCMRT item counts in proportion to how different its two members look. Initials
# are compared by the height of their lowest common ancestor in the visual confusion
# tree (docs/model.md#confusion-tree: z c s / j q x join at 1, ..., root at 4); finals by
# the Euclidean distance of their lip features, scaled so that a/u is the root height.

# %%
tree = default_tree()
print("tree: z-j", tree.distance("z", "j"), " z-b", tree.distance("z", "b"), " b-f", tree.distance("b", "f"))
for it in manifest["vcmrt"][:5 + 2]:
    print(f"{it['id']:<34} weight {it['weight']:.2f}  (recomputed {item_weight(it['target'], it['foil']):.2f})")

# %% [markdown]
# ## 3. Simulated viewers
#
# The observer model (an assumption, stated so it can be argued with): the viewer
# compares the reference clip's lip motion with each member's, by the DTW distance of
# their lip curves (mm per matched frame; `lipcal.evaluate.objective.dtw`), with
# Gaussian perceptual noise of 0.25 mm on each comparison, and picks the closer one.
# A correct pick is rated `95 - 15 d` (d = DTW distance to the target) plus noise of
# sd 4, clipped to 0-100; a wrong pick is rated too but scores 0. DAM features are
# rated `95 - 15 d` plus noise of sd 3 for the reference vs the synthetic clip of the
# same text. The numbers below therefore say how well the *scoring* works and how far
# apart the two profiles' animations are, not what people would answer.

# %%
rng = np.random.default_rng(20090707)
cache = {}


def lips(text, rate, profile):
    key = (text, rate, id(profile))
    if key not in cache:
        cache[key] = curves_from_animation(animate(text, profile=profile, rate=rate)).stack()[:, :2]
    return cache[key]


def distance(a, b):
    return dtw(a, b).normalized


# the distances do not depend on the viewer: compute them once
vcmrt_d = {}
for it in manifest["vcmrt"]:
    target, foil = (in_carrier(it[k], manifest["carrier"])[0] for k in ("target", "foil"))
    ref = lips(target, it["rate_spm"], reference)
    vcmrt_d[it["id"]] = (distance(ref, lips(target, it["rate_spm"], under_test)),
                         distance(ref, lips(foil, it["rate_spm"], under_test)))
dam_d = {it["id"]: distance(lips(it["text"], it["rate_spm"], reference), lips(it["text"], it["rate_spm"], under_test))
         for it in manifest["dam"]}
for it in manifest["vcmrt"][:3]:
    d_target, d_foil = vcmrt_d[it["id"]][:2]
    print(f"{it['id']:<22} DTW distance to the target {d_target:.2f} mm, to the foil {d_foil:.2f} mm")

N_VIEWERS = 10   # as many as the paper's
rows = []
for v in range(N_VIEWERS):
    viewer = f"sim{v + 1:02d}"
    for it in manifest["vcmrt"]:
        d_t, d_f = vcmrt_d[it["id"]]
        noisy_t, noisy_f = d_t + rng.normal(0, 0.25), d_f + rng.normal(0, 0.25)
        chosen = it["target"] if noisy_t <= noisy_f else it["foil"]
        rating = float(np.clip(95 - 15 * min(noisy_t, noisy_f) + rng.normal(0, 4), 0, 100))
        rows.append({"viewer": viewer, "test": "vcmrt", "item": it["id"], "rate": it["rate"],
                     "syllables": it["syllables"], "target": it["target"], "foil": it["foil"],
                     "chosen": chosen, "rating": f"{rating:.0f}", "feature": ""})
    for it in manifest["dam"]:
        for feature in DAM_FEATURES:
            rating = float(np.clip(95 - 15 * dam_d[it["id"]] + rng.normal(0, 3), 0, 100))
            rows.append({"viewer": viewer, "test": "dam", "item": it["id"], "rate": it["rate"], "syllables": "",
                         "target": "", "foil": "", "chosen": "", "rating": f"{rating:.0f}", "feature": feature})

responses_csv = OUT / "responses.csv"
with open(responses_csv, "w", newline="", encoding="utf-8") as fh:
    w = csv.DictWriter(fh, fieldnames=COLUMNS)
    w.writeheader()
    w.writerows(rows)
n_right = sum(r["chosen"] == r["target"] for r in rows if r["test"] == "vcmrt")
print(f"{responses_csv.name}: {len(rows)} rows from {N_VIEWERS} simulated viewers; "
      f"{n_right} of {N_VIEWERS * len(manifest['vcmrt'])} VCMRT picks correct")

# %% [markdown]
# ## 4. Scores, beside Table 1
#
# VCMRT score per rate and syllable count: the weighted mean of the ratings, a wrong
# pick counting 0 and weight-0 items dropped. DAM: mean and sd per rate and feature
# (`lipcal eval score responses.csv --table` prints the same table).

# %%
scores = score_responses(read_responses([responses_csv]))
(OUT / "scores.json").write_text(scores.to_json(), encoding="utf-8")   # what `lipcal eval score -o` writes
print(json.dumps(scores.to_dict()["vcmrt"], indent=1))

from rich.console import Console

Console(width=110, highlight=False).print(paper_table(scores))

# %%
labels = ["slow", "habitual", "fast"]
fig, ax = plt.subplots(figsize=(7, 3.5))
xs = np.arange(3)
for j, n in enumerate(("1", "2", "3")):
    ours = [scores.vcmrt.get(r, {}).get(n, np.nan) for r in labels]
    paper = [PAPER_TABLE1[r][n] for r in labels]
    ax.bar(xs + (j - 1) * 0.27, ours, width=0.25, label=f"{n}-syllable (simulated viewer)", alpha=0.8)
    ax.plot(xs + (j - 1) * 0.27, paper, "k_", markersize=18, mew=2)
ax.plot([], [], "k_", markersize=12, mew=2, label="paper, Table 1")
ax.set_xticks(xs, labels)
ax.set_ylabel("VCMRT score")
ax.set_ylim(0, 100)
ax.legend(fontsize=7, loc="lower left")
fig.tight_layout()
fig.savefig(OUT / "03_vcmrt_scores.png", dpi=100)
plt.close(fig)
print("figure: 03_vcmrt_scores.png")

# %%
# accuracy of the picks per single-syllable pair (all rates and viewers) beside the DTW margin
for a, b in pairs:
    picks = [r for r in rows if r["test"] == "vcmrt" and r["syllables"] == 1 and {r["target"], r["foil"]} == {a, b}]
    margin = np.mean([vcmrt_d[r["item"]][1] - vcmrt_d[r["item"]][0] for r in picks])
    acc = np.mean([r["chosen"] == r["target"] for r in picks])
    print(f"{a}/{b}: {acc:.0%} correct of {len(picks)}, mean DTW margin foil - target {margin:+.2f} mm")

# %% [markdown]
# Reading the result: the DAM ratings land near Table 1 because the observer model was
# written to rate a close animation in the high 80s; that part shows the scoring, not
# the synthesizer. The VCMRT part is more telling. The reference clips come from the
# default profile and the answers from the sample speaker's profile, so a target is
# never an exact match. Where the two members' lip curves differ little, the target is
# only a few hundredths of a mm closer than the foil (the margins printed above), well
# inside the assumed 0.25 mm perceptual noise, and the picks are near chance; the
# larger a pair's margin, the more often it is told apart. With one item per cell,
# this small study has wide sampling error; a real study uses the 40 pairs of figure 9
# and ten or more people.
