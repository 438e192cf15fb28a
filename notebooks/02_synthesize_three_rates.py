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
# # Synthesizing one sentence at three speech rates
#
# A speaker profile says how the lips move at every rate in its valid range. This
# notebook takes the bundled sample speaker's profile (`sample_videos/profile.json`, the
# profile the sample videos were rendered from), synthesizes the tongue twister
# 八百标兵奔北坡 at the paper's three rates (slow 117, habitual 190, fast 286
# syllables/min) and compares:
#
# 1. the lip curves at the three rates;
# 2. the gesture amplitudes, three ways: what the profile's strategy asks for, eq. 12
#    (corrected) evaluated at the profile's speed and force, and what a gesture fit
#    (`lipcal.gestures.fit_lips`) measures back from the synthesized curves;
# 3. one rendered frame per rate, at the widest opening.
#
# Run it as a script (`python notebooks/02_synthesize_three_rates.py`) or open it in
# Jupyter with jupytext. Figures are written to the working directory.

# %%
import os
from pathlib import Path

import matplotlib

if not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import lipcal
from lipcal.gestures import fit_lips
from lipcal.model import viscoelastic as ve
from lipcal.profile import load_profile
from lipcal.synth import animate

SAMPLES = Path(os.environ.get("LIPCAL_SAMPLES", Path(lipcal.__file__).resolve().parents[1] / "sample_videos"))
OUT = Path.cwd()
TEXT = "八百标兵奔北坡"
PINYIN = "ba bai biao bing ben bei po"   # plot titles: matplotlib's default font has no CJK glyphs
RATES = {"slow": 117.0, "habitual": 190.0, "fast": 286.0}

profile = load_profile(SAMPLES / "profile.json")
print(f"profile: {profile.data.get('name', 'sample speaker')}, strategy {profile.strategy.label}, "
      f"reference rate {profile.reference_rate:g}, valid rates {profile.valid_range[0]:g}-{profile.valid_range[1]:g}")

# %% [markdown]
# ## 1. Animate at each rate
#
# `animate` runs the synthesizer's front end (text -> syllables -> visemes -> timing ->
# coarticulated targets) and the profile's second-order dynamics
# `x'' + 2 xi wn x' + wn^2 x = wn^2 u(t)`, with `(xi, wn)` of each lip at that rate.
# `Animation.regions` records the true dynamics it used.

# %%
anims = {label: animate(TEXT, profile=profile, rate=rate) for label, rate in RATES.items()}
for label, a in anims.items():
    lo = a.regions["lower_lip"]
    print(f"{label:>8}: {a.n_frames} frames ({a.duration:.2f} s), lower lip xi {lo.xi:.3f}, wn {lo.wn:.1f} rad/s, "
          f"s {lo.s:.2f} mm, v {lo.v:.1f} mm/s, F/m {lo.force_per_mass:.0f} mm/s^2")

# %%
fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
colours = {"slow": "tab:blue", "habitual": "tab:green", "fast": "tab:red"}
for label, a in anims.items():
    tn = a.t / a.t[-1]        # normalised time: the same sentence at three speeds
    axes[0].plot(tn, a.upper_lip, color=colours[label], label=f"{label} ({a.rate:g}/min)")
    axes[1].plot(tn, a.lower_lip, color=colours[label])
    axes[2].plot(tn, a.aperture, color=colours[label])
axes[0].set_ylabel("upper lip (mm)")
axes[1].set_ylabel("lower lip (mm)")
axes[2].set_ylabel("aperture (mm)")
axes[2].set_xlabel("time / utterance duration")
axes[0].legend(loc="upper right", fontsize=8)
fig.suptitle(f"{PINYIN} at three rates (sample speaker)")
fig.tight_layout()
fig.savefig(OUT / "02_curves.png", dpi=100)
plt.close(fig)

# %% [markdown]
# ## 2. Amplitudes against eq. 12
#
# Under the profile's strategy each lip's gesture has a mean speed `v(R)` and a
# displacement `s(R)` at rate `R`; `s` must be eq. 12 (corrected) at that speed and the
# force per mass `F(R)/m`:
#
# `s = sqrt(pi^4 v^4 / (16 a^2 (1 - xi^2)^2 - pi^4 v^4))` (in eq. 10's length unit, cm by default).
#
# The synthesizer scales each lip's CV opening targets so that their mean step is that
# `s`. A gesture fit on the synthesized curves measures the steps back, as the
# calibration would from a tracked video (frames where the lips touch are censored).

# %%
rows = []
for label, a in anims.items():
    fits = fit_lips(a.t, a.upper_lip, a.lower_lip)
    for region in ("upper_lip", "lower_lip"):
        k = profile.kinematics(region, a.rate)
        xi = profile.region(region).xi.mean
        a_r = profile.region(region).force(a.rate)
        s_eq12 = ve.displacement_from_speed(k.v, force_per_mass=a_r, xi=xi, alpha=profile.alpha,
                                            nonlinear_unit_mm=profile.nonlinear_unit_mm)
        # the synthesizer's own CV opening steps (CONTRACTS.md: their mean is s)
        cv_onsets = {round(sy.initial_end, 9) for sy in a.syllables}
        steps = [g.target - g.start_target for g in a.gestures
                 if g.region == region and g.kind == "opening" and round(g.onset, 9) in cv_onsets]
        fitted = [g.s for g in fits[region].gestures if g.kind == "opening"]
        rows.append((label, a.rate, region, k.v, k.s, float(s_eq12), float(np.mean(steps)),
                     float(np.mean(fitted)) if fitted else float("nan"), len(fitted)))

print(f"{'rate':>8} {'R':>5} {'region':>9} {'v (mm/s)':>9} {'s profile':>10} {'s eq.12':>8} "
      f"{'s targets':>10} {'s fitted':>9} {'n':>3}")
for label, rate, region, v, s, s12, st, sf, n in rows:
    print(f"{label:>8} {rate:5.0f} {region:>9} {v:9.1f} {s:10.3f} {s12:8.3f} {st:10.3f} {sf:9.3f} {n:3d}")

# %% [markdown]
# The profile's `s` and eq. 12 agree to rounding (the strategy computes `s` by eq. 12);
# the synthesizer's mean CV step equals them by construction. The fitted steps come
# from the curves alone: they differ from the targets where a gesture is cut off
# by the next one before it settles (fast speech) or clipped by lip contact, which is
# the error a calibration from video has to live with. Here is the amplitude against
# rate over the whole valid range, with the three rates marked:

# %%
grid = np.linspace(*profile.valid_range, 60)
fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
for region, colour in (("upper_lip", "tab:purple"), ("lower_lip", "tab:orange")):
    kg = profile.kinematics(region, grid)
    ax[0].plot(grid, kg.s, color=colour, label=f"{region}: eq. 12")
    ax[1].plot(grid, kg.v, color=colour, label=region)
    pts = [r for r in rows if r[2] == region]
    ax[0].plot([r[1] for r in pts], [r[7] for r in pts], "o", color=colour, mfc="none",
               label=f"{region}: fitted from curves")
ax[0].set_xlabel("rate (syllables/min)")
ax[0].set_ylabel("displacement s (mm)")
ax[1].set_xlabel("rate (syllables/min)")
ax[1].set_ylabel("mean speed v (mm/s)")
ax[0].legend(fontsize=7)
ax[1].legend(fontsize=7)
fig.suptitle(f"strategy {profile.strategy.label}: what changes with rate")
fig.tight_layout()
fig.savefig(OUT / "02_amplitude_vs_rate.png", dpi=100)
plt.close(fig)

# %% [markdown]
# ## 3. One rendered frame per rate
#
# `render_frames` draws the lip curves over the bundled face photograph with the
# muscle model (no video file needed). We show the frame of widest opening.

# %%
from lipcal.synth import render_frames

fig, ax = plt.subplots(1, 3, figsize=(10, 3))
for i, (label, a) in enumerate(anims.items()):
    widest = int(np.argmax(a.aperture))
    frame = next(f for f in render_frames(a, size=(320, 240)) if f.index == widest)
    x0, y0 = frame.points[:, 0].min(), frame.points[:, 1].min()
    x1, y1 = frame.points[:, 0].max(), frame.points[:, 1].max()
    pad = 25
    crop = frame.image[max(int(y0) - pad, 0):int(y1) + pad, max(int(x0) - pad, 0):int(x1) + pad]
    ax[i].imshow(crop)
    ax[i].set_title(f"{label}: aperture {a.aperture[widest]:.1f} mm", fontsize=9)
    ax[i].axis("off")
fig.tight_layout()
fig.savefig(OUT / "02_frames.png", dpi=100)
plt.close(fig)
print("figures:", ", ".join(p.name for p in sorted(OUT.glob("02_*.png"))))
