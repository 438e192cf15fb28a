"""Profile assembly: the posterior, the rate groups and the diagnostics made into a :class:`~lipcal.profile.Profile`."""

from __future__ import annotations

import math

from ..errors import ParameterError, ProfileError
from ..model.force import force_from_dict
from ..profile import Profile, default_profile, provenance

__all__ = ["force_block", "build_profile", "posterior_diagnostics", "range_warnings", "null_non_finite"]


def force_block(post, region):
    """The profile's ``force`` block of ``region`` from the posterior (constant, linear or knee model)."""
    est = post.estimates
    lo, hi = post.valid_range
    if post.single_rate:
        return {"model": "constant", "value": est[f"{region}.value"].to_dict(), "valid_range": [lo, hi],
                "note": (f"all gestures come from one rate ({post.rates[0]:.0f} syllables/min): the force per "
                         "mass there; its change with rate is not identifiable")}
    if f"{region}.knee" in est:
        block = {"model": "piecewise_linear", "knee": est[f"{region}.knee"].to_dict(),
                 "at_knee": est[f"{region}.at_knee"].to_dict(), "slope_low": est[f"{region}.slope_low"].to_dict(),
                 "slope_high": est[f"{region}.slope_high"].to_dict(), "valid_range": [lo, hi]}
        try:
            force_from_dict(block)
        except ParameterError:
            # A slope divides by the knee's distance to an end of the range: where the knee nears
            # that end its samples are heavy-tailed, and the line of the means can dip below zero
            # while every sample is positive. Instead: the mean knee and, at it and at the range's ends, the
            # posterior mean force; the line through them is positive wherever every sample is.
            # sd and ci95 stay the parameters' own.
            knee = est[f"{region}.knee"].mean
            a = post.predict(region, [lo, knee, hi])[3].mean(axis=0)
            means = {"at_knee": a[1], "slope_low": (a[1] - a[0]) / (knee - lo) if knee > lo else None,
                     "slope_high": (a[2] - a[1]) / (hi - knee) if hi > knee else None}
            for k, m in means.items():
                if m is not None:
                    block[k] = dict(block[k], mean=float(m))
            block["note"] = ("the means of the knee model's parameters make a force that is not positive over "
                             "the valid range (the knee is poorly determined and its slopes' samples are "
                             "heavy-tailed); at_knee and the slopes are the points of the posterior mean force "
                             "curve at the mean knee and the range's ends (sd and ci95 are the parameters' own)")
        return block
    return {"model": "linear", "slope": est[f"{region}.slope"].to_dict(),
            "intercept": est[f"{region}.intercept"].to_dict(), "valid_range": [lo, hi]}


def build_profile(post, groups, *, scale, diagnostics, sources, seed, rate_source):
    """A validated :class:`~lipcal.profile.Profile` from the posterior, the rate groups and the diagnostics.

    Raises
    ------
    ProfileError
        The fitted numbers do not make a valid profile (named field, and what to try).
    """
    base = default_profile().to_dict()
    est = post.estimates
    regions = {}
    for r in post.regions:
        regions[r] = {k: est[f"{r}.{k}"].to_dict() for k in ("xi", "wn", "s_ref", "v_ref")}
        regions[r]["force"] = force_block(post, r)
    rates = []
    for i, g in enumerate(groups):
        rec = {"label": g.label, "source": "lipcal fit", "start": float(g.start), "end": float(g.end),
               "syllables": int(g.syllables), "rate": g.rate.to_dict(), "rate_source": rate_source}
        doubts = sorted({u.low_confidence for _, u in g.utterances if getattr(u, "low_confidence", "")})
        if doubts:  # why some of the group's utterance rates are not to be trusted (lipcal.rate)
            rec["low_confidence"] = doubts
        for r in post.regions:
            at = post.at_rates[r][i]
            rec[r] = {"s": at["s"].to_dict(), "v": at["v"].to_dict(), "wn": at["wn"].to_dict(),
                      "gestures": len(g.gestures.get(r, ()))}
        rates.append(rec)
    strategy = {"label": post.strategy.label, "evidence": post.strategy.evidence()}
    if not post.single_rate:
        strategy["speed_share"] = est["lambda"].to_dict()
    mm = {"value": None, "method": "none"}
    geometry = dict(base.get("geometry", {}))
    if scale is not None:
        mm = {"value": float(scale["mm_per_px"]), "method": scale["method"]}
        if scale.get("mouth_width_mm") is not None:
            mm["mouth_width_mm"] = float(scale["mouth_width_mm"])
        if scale.get("rest_width_mm") is not None:
            geometry["mouth_width_mm"] = float(scale["rest_width_mm"])
    data = {
        "format": "lipcal-profile",
        "version": 1,
        "name": "fitted speaker",
        "description": ("Fitted by lipcal fit: identification by step-response least squares, posterior by "
                        "emcee; every number is a posterior mean, sd and 95% interval."),
        "units": base["units"],
        "mm_per_px": mm,
        "model": {"alpha": post.alpha, "reference_rate": post.reference_rate, "eq12": "corrected"},
        "geometry": geometry,
        "regions": regions,
        "rates": rates,
        "strategy": strategy,
        "diagnostics": diagnostics,
        "provenance": provenance(seed=int(seed), sources=sources),
    }
    try:
        return Profile.from_dict(data)
    except ProfileError as exc:
        raise ProfileError(f"the fitted parameters do not make a valid profile ({exc}); the data may hold "
                           "too few gestures, or rates the model cannot describe") from None


def posterior_diagnostics(post):
    """The sampler's convergence and the stated error terms, for the profile's diagnostics."""
    return {
        "sampler": "emcee EnsembleSampler (independence Metropolis-Hastings + differential evolution)",
        "tau": {n: float(t) for n, t in zip(post.names, post.tau)},
        "acceptance_fraction": post.acceptance_fraction,
        "n_steps": post.n_steps, "n_walkers": post.n_walkers, "burn": post.burn, "thin": post.thin,
        "n_samples": int(post.samples.shape[0]),
        "converged": "chain >= 50 tau and tau stable to 5%",
        "seed": post.seed,
        "tau_xi": {r: post.estimates[f"{r}.tau_xi"].mean for r in post.regions},
        "gain_sd": post.gain_sd,
        "offset_sd": post.offset_sd,
        "speed_sd": post.speed_sd,
        "gain": {r: post.estimates[f"{r}.gain"].to_dict() for r in post.regions if f"{r}.gain" in post.estimates},
    }


def range_warnings(groups):
    """A warning for each rate group outside the model's literature range of rates."""
    lo, hi = default_profile().valid_range
    out = []
    for g in groups:
        if not lo <= g.rate.mean <= hi:
            out.append(f"rate group {g.label} at {g.rate.mean:.0f} syllables/min lies outside the model's "
                       f"literature range {lo:.0f}-{hi:.0f}; the fit there is an extrapolation of the model")
    return out


def null_non_finite(obj, where="diagnostics"):
    """``obj`` with every NaN or infinite number replaced by None, and the paths of those replaced.

    A diagnostic that could not be computed (a library comparison on too few
    trajectories, an autocorrelation time of a constant chain) is recorded as null
    with a warning; it never stops a fit whose estimates are finite.

    Examples
    --------
    >>> null_non_finite({"a": 1.0, "b": [float("nan"), 2], "c": {"d": float("inf")}})
    ({'a': 1.0, 'b': [None, 2], 'c': {'d': None}}, ['diagnostics.b[0]', 'diagnostics.c.d'])
    """
    found = []

    def clean(x, path):
        if isinstance(x, dict):
            return {k: clean(v, f"{path}.{k}") for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v, f"{path}[{i}]") for i, v in enumerate(x)]
        if isinstance(x, float) and not math.isfinite(x):
            found.append(path)
            return None
        return x

    return clean(obj, where), found
