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
# # Calibrating a speaker from video, step by step
#
# `lipcal fit VIDEO...` does all of this in one command. Here the stages are run one
# at a time with the library, with a plot after each, on the bundled sample videos:
# one synthetic speaker reading 八百标兵奔北坡，炮兵并排北边跑。 at 117, 190 and 286
# syllables/min. Because the speaker is synthetic, every stage can be checked against
# the truth the renderer recorded (`truth.json`) and the generating profile
# (`sample_videos/profile.json`).
#
# 1. **track**: six lip points per frame, head-compensated lip displacements (px);
# 2. **rate**: utterances and their speech rate, from the audio;
# 3. **gestures**: pixels to mm, then a piecewise second-order fit of each lip's
#    displacement: each gesture's target step `s` and `v = s / (T/4)`;
# 4. **identify**: per rate group, the lip dynamics `wn`, `xi` from the trajectories
#    (step-response least squares);
# 5. **infer**: the emcee posterior of the speaker's parameters (xi, F(R)/m, the
#    strategy) from the gestures;
# 6. **profile**: the result, validated, written as JSON.
#
# Run as a script (`python notebooks/01_calibrate_speaker.py`) or in Jupyter via
# jupytext. Figures and `profile.json` are written to the working directory.

# %%
import json
import os
from pathlib import Path

import matplotlib

if not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import lipcal
from lipcal import gestures as G
from lipcal import scale as S
from lipcal.fit import fit_trajectories, group_gestures, utterance_groups
from lipcal.identify import LipDynamicsIdentifier, Trajectory
from lipcal.profile import REGIONS, load_profile, save_profile
from lipcal.rate import measure_rate
from lipcal.tracking.track import track_video

SAMPLES = Path(os.environ.get("LIPCAL_SAMPLES", Path(lipcal.__file__).resolve().parents[1] / "sample_videos"))
OUT = Path.cwd()
LABELS = ("slow", "habitual", "fast")
videos = [SAMPLES / label / "video.mp4" for label in LABELS]
truth = {label: json.loads((SAMPLES / label / "truth.json").read_text(encoding="utf-8")) for label in LABELS}
true_profile = load_profile(SAMPLES / "profile.json")

# %% [markdown]
# ## 1. Track the lips
#
# `track_video` finds the face (OpenCV's Haar cascade) and the lips in the first
# frame, then follows six points with lipcal's optical flow. `Tracks.valid` flags the
# frames where every point is confident. The displacements are head-compensated and
# positive when the mouth opens. As `lipcal fit` does, the tracks are taken unsmoothed
# (`smooth=False`): the step-response fit below is the model-based smoother, and the
# tracker's RTS smoother (for display) would blunt the fast gestures' dynamics.

# %%
tracks = {label: track_video(path, smooth=False) for label, path in zip(LABELS, videos)}
for label, tr in tracks.items():
    print(f"{label:>8}: {tr.n_frames} frames at {tr.fps:g} fps, {tr.valid.mean():.0%} confident")

# %%
label = "habitual"
tr = tracks[label]
mm_per_px_true = truth[label]["mm_per_px"]
points = np.genfromtxt(SAMPLES / label / "points.csv", delimiter=",", names=True)
fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
for i, region in enumerate(("upper_lip", "lower_lip")):
    ax[i].plot(points["t"], points[f"{region}_mm"] / mm_per_px_true, color="0.6", lw=3, label="truth")
    ax[i].plot(tr.t, getattr(tr, f"{region}_px"), color="tab:blue", lw=1, label="tracked")
    ax[i].set_ylabel(f"{region} (px)")
ax[0].legend(fontsize=8)
ax[1].set_xlabel("time (s)")
fig.suptitle(f"{label}: tracked lip displacement against the renderer's truth")
fig.tight_layout()
fig.savefig(OUT / "01_tracks.png", dpi=100)
plt.close(fig)

# %% [markdown]
# ## 2. Speech rate per utterance
#
# `measure_rate` splits the audio at pauses of at least 0.8 s and counts syllable
# nuclei (no transcript given). The rate of an utterance runs from its first
# syllable's onset to its last one's end.

# %%
reports = {label: measure_rate(path) for label, path in zip(LABELS, videos)}
for label, rep in reports.items():
    for u, tu in zip(rep.utterances, truth[label]["utterances"]):
        print(f"{label:>8}: {u.start:5.2f}-{u.end:5.2f} s, {u.syllables} syllables, {u.rate:6.1f}/min "
              f"(truth {tu['syllables']} syllables, {tu['rate']:.1f}/min)")

# %% [markdown]
# ## 3. Gestures
#
# Pixels become millimetres from the rest mouth width (assumed 52 mm, an adult mean,
# unless the scale is known). Each lip's displacement is then fitted as a sum of
# step responses of one second-order system (`fit_lips`: the lower lip first, the
# upper lip with the lower lip's change times); frames where the lips touch are
# censored. Each gesture gives a target step `s` and `v = s / (T/4)`.

# %%
CONTACT_MM = 0.5
series, fits = {}, {}
for label, tr in tracks.items():
    aperture_px = tr.upper_lip_px + tr.lower_lip_px
    scale = S.pixel_scale(rest_width_px=S.rest_width_px(tr.width_px, aperture_px))
    xs = {r: np.where(tr.valid, S.px_to_mm(getattr(tr, f"{r}_px"), scale), np.nan) for r in REGIONS}
    contact = (xs["upper_lip"] + xs["lower_lip"]) < CONTACT_MM
    series[label] = (tr.t, xs, contact, scale)
    fits[label] = G.fit_lips(tr.t, xs["upper_lip"], xs["lower_lip"], contact_mm=CONTACT_MM)
    print(f"{label:>8}: {scale.mm_per_px:.4f} mm/px from the mouth width (truth {truth[label]['mm_per_px']:.4f})")

print(f"\n{'rate':>8} {'region':>9} {'n':>3} {'s (mm)':>7} {'true s':>7} {'v (mm/s)':>9} {'true v':>7}")
for label in LABELS:
    for region in REGIONS:
        opening = [g for g in fits[label][region].gestures if g.kind == "opening"]
        m = truth[label]["measured"][region]
        print(f"{label:>8} {region:>9} {len(opening):3d} {np.mean([g.s for g in opening]):7.2f} {m['s']:7.2f} "
              f"{np.mean([g.v for g in opening]):9.1f} {m['v']:7.1f}")

# %%
label = "habitual"
t, xs, contact, _ = series[label]
fit = fits[label]["lower_lip"]
fig, ax = plt.subplots(figsize=(9, 3.5))
ax.plot(t, xs["lower_lip"], color="0.5", lw=1, label="tracked (mm)")
ax.plot(t[contact], xs["lower_lip"][contact], ".", color="tab:red", ms=3, label="lips touching (censored)")
for g in fit.gestures:
    colour = "tab:green" if g.kind == "opening" else "tab:purple"
    ax.annotate("", xy=(g.onset, g.final), xytext=(g.onset, g.start_level),
                arrowprops=dict(arrowstyle="->", color=colour, lw=1))
ax.plot([], [], color="tab:green", label="opening step s")
ax.plot([], [], color="tab:purple", label="closing step")
ax.set_xlabel("time (s)")
ax.set_ylabel("lower lip (mm)")
ax.legend(fontsize=7, ncol=2)
ax.set_title(f"{label}: lower-lip gestures (arrows: start level -> final value at each onset)")
fig.tight_layout()
fig.savefig(OUT / "01_gestures.png", dpi=100)
plt.close(fig)

# %% [markdown]
# ## 4. Identify the dynamics per rate group
#
# Utterances are grouped by rate. For each group and lip, the runs of frames inside its
# utterances become trajectories whose target switches at the gesture onsets, the
# contact frames masked. Step-response least squares (`LipDynamicsIdentifier`,
# `method="step"`, the default: the most accurate at 30 fps, see `lipcal.identify`)
# reads `wn` and `xi` off them.

# %%
utterances = [tuple(reports[label].utterances) for label in LABELS]
groups = utterance_groups(utterances, fps=tracks["slow"].fps)


def runs(t, x, ok, onsets, min_frames=8):
    """Trajectories: runs of finite frames, switching at the onsets, ``ok`` as the mask."""
    idx = np.flatnonzero(np.isfinite(x))
    out = []
    for seg in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if idx.size else []:
        if seg.size < min_frames:
            continue
        tt = t[seg]
        switches = tuple(float(o) for o in sorted(onsets) if tt[0] < o < tt[-1])
        if ok[seg].sum() >= 5 + len(switches):
            out.append(Trajectory(tt, x[seg], switches=switches, mask=ok[seg]))
    return out


trajectories = {}
for g in groups:
    for region in REGIONS:
        trajs = []
        for vi, u in g.utterances:
            t, xs, contact, _ = series[LABELS[vi]]
            inside = (t >= u.start - 0.3) & (t <= u.end + 0.3)
            f = fits[LABELS[vi]][region]
            onsets = [h.onset for h in (*f.gestures, *f.rejected) if u.start - 0.3 <= h.onset <= u.end + 0.3]
            trajs += runs(t, np.where(inside, xs[region], np.nan), ~contact, onsets)
        trajectories[(g.label, region)] = trajs

print(f"{'group':>8} {'rate':>6} {'region':>9} {'runs':>4} {'wn':>6} {'true wn':>7} {'xi':>5} {'true xi':>7}")
for g in groups:
    for region in REGIONS:
        ident = LipDynamicsIdentifier(method="step").fit(trajectories[(g.label, region)])
        true = truth[g.label]["regions"][region] if g.label in truth else {"wn": np.nan, "xi": np.nan}
        print(f"{g.label:>8} {g.rate.mean:6.1f} {region:>9} {len(trajectories[(g.label, region)]):4d} "
              f"{ident.wn_:6.1f} {true['wn']:7.1f} {ident.xi_:5.2f} {true['xi']:7.2f}")

# %% [markdown]
# ## 5-6. Posterior and profile
#
# `fit_trajectories` repeats the identification with the damping ratio pooled over the
# groups (the model holds it constant over rates; at fast rates the frames alone
# cannot separate it from the step sizes), takes each group's opening steps as its
# gestures' `(s, v)`, samples the posterior with emcee (`lipcal.infer.infer`) and
# builds the validated profile. Every number comes with its sd and 95% interval.

#
# Where a group's pooled identification cannot resolve enough openings (at the fast rate
# the lips touch for much of each syllable, and the unmasked frames are too few for one
# target per switch), the gesture-by-gesture fits above stand in, as in `lipcal fit`:
# each group's gestures from its own utterances.

# %%
fallback = group_gestures(groups, [fits[label] for label in LABELS], utterances)
scale0 = series["slow"][3]
scale = {"mm_per_px": scale0.mm_per_px, "method": "mouth_width", "mouth_width_mm": scale0.mouth_width_mm}
result = fit_trajectories(trajectories, groups, seed=0, scale=scale, sources=videos, fallback_gestures=fallback)
profile = result.profile
save_profile(profile, OUT / "profile.json")
for w in result.warnings:
    print("warning:", w)

print(f"strategy: {profile.strategy.label} (true: {true_profile.strategy.label})")
for region in REGIONS:
    fitted, true = profile.region(region), true_profile.region(region)
    for name in ("xi", "wn", "s_ref", "v_ref"):
        e = getattr(fitted, name)
        print(f"{region:>9} {name:>5}: {e.mean:8.3f} [{e.lo:8.3f}, {e.hi:8.3f}]  true {getattr(true, name).mean:8.3f}")

# %%
grid = np.linspace(*profile.valid_range, 50)
fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
for region, colour in (("upper_lip", "tab:purple"), ("lower_lip", "tab:orange")):
    s_post, v_post = result.posterior.predict(region, grid)[:2]
    for k, post in ((0, s_post), (1, v_post)):
        lo, mid, hi = np.nanpercentile(post, [2.5, 50, 97.5], axis=0)
        ax[k].fill_between(grid, lo, hi, color=colour, alpha=0.25)
        ax[k].plot(grid, mid, color=colour, label=f"{region} posterior")
    kt = true_profile.kinematics(region, grid)
    ax[0].plot(grid, kt.s, "--", color=colour, lw=1, label=f"{region} true")
    ax[1].plot(grid, kt.v, "--", color=colour, lw=1)
    for obs in result.observations:
        if obs.region == region:
            ax[0].plot(obs.rate, obs.s, "o", color=colour, mfc="none")
            ax[1].plot(obs.rate, obs.v, "o", color=colour, mfc="none")
ax[0].set_ylabel("displacement s (mm)")
ax[1].set_ylabel("mean speed v (mm/s)")
for a in ax:
    a.set_xlabel("rate (syllables/min)")
ax[0].legend(fontsize=7)
fig.suptitle("fitted profile (band: 95% posterior) against the generating profile (dashed); "
             "circles: mean of the gestures per rate")
fig.tight_layout()
fig.savefig(OUT / "01_s_v.png", dpi=100)
plt.close(fig)
print("wrote profile.json, 01_tracks.png, 01_gestures.png, 01_s_v.png")
