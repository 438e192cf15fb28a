"""What the gestures measured at each rate, as the posterior's :class:`~lipcal.infer.Observation` items.

A group's observation comes from the pooled identification's target steps (slow and
habitual rates) or, where that cannot resolve the openings (fast rates with the lips in
contact for much of each syllable), from the gesture-by-gesture fits.
"""

from __future__ import annotations

import math

import numpy as np

from ..model import viscoelastic as ve
from ..profile import REGIONS

__all__ = ["observations_for", "gesture_xi", "pooled_xi", "gestures_from_identification",
           "observation_from_steps", "observation_from_gesture_fits", "robust_openings"]


def observations_for(groups, xi_obs):
    """One Observation per rate group and region from the group's gestures and ``xi_obs[(label, region)]``."""
    from ..infer import Observation

    obs = []
    for g in groups:
        for r in REGIONS:
            gs = g.gestures[r]
            xi, xi_se = xi_obs.get((g.label, r), (None, None))
            obs.append(Observation.from_gestures(r, g.rate.mean, [x.s for x in gs], [x.v for x in gs],
                                                 xi=xi, xi_se=xi_se, label=g.label))
    return obs


def gesture_xi(gs):
    """xi and its standard error from gestures' own fits (the "local" ones if there are enough).

    Gestures with "shared" dynamics carry their run's xi: one value per run, so the
    standard error is over the distinct values (runs), not over the gestures.
    """
    local = [g.xi for g in gs if g.dynamics == "local"]
    if len(local) >= 3:
        vals = np.asarray(local, dtype=float)
    else:
        vals = np.asarray([g.xi for g in gs], dtype=float)
        shared = [round(g.xi, 9) for g in gs if g.dynamics == "shared"]
        if shared and len(set(shared)) < len(shared):
            vals = np.asarray(sorted(set(round(g.xi, 9) for g in gs)), dtype=float)
    if vals.size < 2 or np.ptp(vals) == 0:
        return None, None
    return float(np.clip(vals.mean(), *ve.XI_BOUNDS)), float(max(vals.std(ddof=1) / math.sqrt(vals.size), 1e-3))


def pooled_xi(free, region):
    """Precision-weighted damping ratio of a region over the rate groups' free fits."""
    est = [(e.xi_, e.xi_sd_) for (_, r), e in free.items()
           if r == region and np.isfinite(e.xi_sd_) and e.xi_sd_ > 0 and 0 < e.xi_ < 1]
    if not est:
        return None
    w = np.array([1.0 / sd**2 for _, sd in est])
    return float(np.clip(np.sum(w * np.array([x for x, _ in est])) / w.sum(), 0.03, 0.97))


def gestures_from_identification(ident, trajs, region, min_amplitude_mm):
    """Opening gestures (lipcal.gestures.Gesture) from the identified target steps."""
    from ..gestures import Gesture

    wd = ident.wn_ * math.sqrt(1.0 - ident.xi_**2)
    out = []
    for tr, sw, steps in zip(trajs, ident.switches_, ident.steps_):
        ends = list(sw[1:]) + [float(tr.t[-1])]
        before2 = [float(tr.t[0])] * 2 + list(sw[:-2])
        for k, (onset, end, step) in enumerate(zip(sw, ends, steps)):
            if step < min_amplitude_mm:
                continue
            n = int(np.sum((tr.t >= onset) & (tr.t < end) & tr.used))
            # the step is the new target minus the old one, and the old one (a closure, hidden
            # by lip contact) is only measured if the lips were seen moving towards it: frames
            # in the two windows before the switch; from a closed rest they never were
            seen_before = int(np.sum((tr.t >= before2[k]) & (tr.t < onset) & tr.used))
            if n < 3 or seen_before < 3:
                continue
            peak = min(onset + math.pi / wd, end)
            out.append(Gesture(region=region, kind="opening", onset=float(onset), peak=float(peak),
                               offset=float(end), s=float(step), v=float(step * 2.0 * wd / math.pi),
                               wn=float(ident.wn_), xi=float(ident.xi_), rmse=float(ident.rmse_), n_frames=n,
                               start_level=0.0, final=float(step), dynamics="shared",
                               cut_off=bool(end - onset < (math.pi - math.acos(ident.xi_)) / wd)))
    return tuple(out)


def observation_from_steps(region, group, gestures, ident, xi_obs):
    """An Observation from the opening steps of a pooled identification (one ``wn`` for the group)."""
    from ..infer import Observation

    s = np.array([g.s for g in gestures])
    n = s.size
    mean = float(s.mean())
    se_log_s = max(float(s.std(ddof=1) / math.sqrt(n)) / mean, 1e-3)
    wd_rel = ident.wn_sd_ / ident.wn_ if ident.wn_sd_ > 0 else 1e-3
    se_log_v = math.hypot(se_log_s, wd_rel)
    v = mean * 2.0 * ident.wn_ * math.sqrt(1.0 - ident.xi_**2) / math.pi
    xi, xi_se = xi_obs if xi_obs is not None else (None, None)
    return Observation(region=region, rate=group.rate.mean, s=mean, v=v, s_se=se_log_s * mean,
                       v_se=se_log_v * v, n=n, corr=se_log_s / se_log_v, xi=xi, xi_se=xi_se, label=group.label)


def observation_from_gesture_fits(region, group, gestures, xi, xi_se):
    """Observation from gestures of :func:`lipcal.gestures.fit_lips`, their shared dynamics counted once.

    Gestures of one run share that run's ``(wn, xi)`` ("shared" dynamics), so their
    ``v / s = 2 wd / pi`` is one measurement, not one per gesture: treating them as
    independent makes ``wn`` look many times better known than it is. The steps
    ``s`` vary independently from gesture to gesture; the log speed/step ratio's
    standard error is taken over clusters (a run's shared gestures form one, a
    "local" gesture its own), cluster-robust with the factor ``G / (G - 1)``, and
    never below the per-gesture one.
    """
    from ..infer import Observation

    s = np.array([g.s for g in gestures], dtype=float)
    v = np.array([g.v for g in gestures], dtype=float)
    base = Observation.from_gestures(region, group.rate.mean, s, v, xi=xi, xi_se=xi_se, label=group.label)
    q = np.log(v / s)
    keys = [("shared", round(g.wn, 9), round(g.xi, 9)) if g.dynamics == "shared" else ("local", i)
            for i, g in enumerate(gestures)]
    _, idx = np.unique(np.array([str(k) for k in keys]), return_inverse=True)
    n_c = int(idx.max()) + 1
    if n_c < 2:
        return base
    dev = np.bincount(idx, weights=q - q.mean(), minlength=n_c)
    se_q = max(math.sqrt(n_c / (n_c - 1.0) * float(np.sum(dev**2))) / q.size,
               float(q.std(ddof=1)) / math.sqrt(q.size), 1e-3)
    se_log_s = base.s_se / base.s
    se_log_v = math.hypot(se_log_s, se_q)
    return Observation(region=region, rate=group.rate.mean, s=base.s, v=base.v, s_se=base.s_se,
                       v_se=se_log_v * base.v, n=base.n, corr=se_log_s / se_log_v, xi=xi, xi_se=xi_se,
                       label=group.label)


def robust_openings(gestures, min_amplitude_mm):
    """Opening gestures with a positive step, outliers (beyond 5 robust sd above the median) dropped."""
    gs = [g for g in gestures if g.kind == "opening" and g.s >= min_amplitude_mm and g.v > 0]
    if len(gs) < 4:
        return tuple(gs)
    s = np.array([g.s for g in gs])
    med = np.median(s)
    mad = 1.4826 * np.median(np.abs(s - med))
    return tuple(g for g in gs if mad == 0 or g.s <= med + 5.0 * mad)
