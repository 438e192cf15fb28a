"""Coverage of lipcal's 95% intervals over synthetic speakers drawn from the prior.

For each speaker (``lipcal.infer.sample_prior_profile``), gestures are drawn at the
gesture level at three rates (``lipcal.infer.observations_from_profile``: step sizes
varying 15% from syllable to syllable, speeds with 5% measurement error, xi identified
with error 0.01; by default also as ``lipcal fit`` states for video: each region's s
and v times one measurement gain of log-sd ``lipcal.fit.TRACKING_GAIN_SD``, those of each
rate times an offset of log-sd ``lipcal.fit.RATE_OFFSET_SD``, and xi at each rate off by a
further ``lipcal.fit.XI_SPREAD_FLOOR``, and the speeds at each rate by a log error of sd
``lipcal.fit.SPEED_SD``), the posterior is sampled (``lipcal.fit.fit_gestures`` path without
video: ``lipcal.infer.infer``), and every true parameter is checked against its 95%
interval. A calibrated fit contains the truth about 95% of the time.

Run from the repository root: ``python tools/coverage_fit.py --speakers 20 --gestures 15``.
Prints one table (coverage per parameter with its binomial standard error
``sqrt(p (1 - p) / n)`` and the range 95% coverage would give by chance); nothing is asserted.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def truth_values(profile):
    """True values, named as :attr:`lipcal.infer.Posterior.estimates` names them."""
    out = {"lambda": profile.strategy.speed_share.mean}
    for name in profile.region_names:
        r = profile.region(name)
        for key in ("xi", "wn", "s_ref", "v_ref"):
            out[f"{name}.{key}"] = getattr(r, key).mean
        out[f"{name}.force_per_mass_ref"] = float(r.force(profile.reference_rate))
        fb = r.force_block
        for key, value in fb.items():
            if key not in ("model", "valid_range"):
                out[f"{name}.{key}"] = value["mean"]
    return out


def coverage(n_speakers=20, n_gestures=15, seed=0, rates=(117.0, 190.0, 286.0), video_errors=True, verbose=True):
    from lipcal.fit import RATE_OFFSET_SD, SPEED_SD, TRACKING_GAIN_SD, XI_SPREAD_FLOOR
    from lipcal.infer import infer, observations_from_profile, sample_prior_profile

    err = (dict(gain_sd=TRACKING_GAIN_SD, offset_sd=RATE_OFFSET_SD, xi_spread_floor=XI_SPREAD_FLOOR, speed_sd=SPEED_SD)
           if video_errors else dict(gain_sd=0.0, offset_sd=0.0, xi_spread_floor=0.0, speed_sd=0.0))

    rng = np.random.default_rng(seed)
    hits, labels = {}, []
    t0 = time.perf_counter()
    for i in range(n_speakers):
        prof = sample_prior_profile(rng, rates=rates)
        obs = observations_from_profile(prof, rates, n=n_gestures, rng=rng, gain_sd=err["gain_sd"],
                                        offset_sd=err["offset_sd"], xi_spread=err["xi_spread_floor"],
                                        speed_spread=err["speed_sd"])
        post = infer(obs, seed=i, **err)
        for name, value in truth_values(prof).items():
            hits.setdefault(name, []).append(post.estimates[name].contains(value))
        for j, rate in enumerate(post.rates):
            for region in post.regions:
                k = prof.kinematics(region, rate)
                for key in ("s", "v", "wn"):
                    hits.setdefault(f"{region}.{key}(R)", []).append(
                        post.at_rates[region][j][key].contains(float(getattr(k, key))))
        labels.append((prof.strategy.label, post.strategy.label, post.strategy.probabilities[post.strategy.label]))
        if verbose:
            print(f"speaker {i:2d}: truth {prof.strategy.label:<15} fit {post.strategy.label:<15} "
                  f"P={labels[-1][2]:.2f}  tau {post.tau.max():.0f}  steps {post.n_steps}")
    wall = time.perf_counter() - t0
    all_hits = np.concatenate([np.asarray(v) for v in hits.values()])
    if verbose:
        print(f"\n{n_speakers} speakers x {n_gestures} gestures per region and rate, {err}, {wall:.0f} s")
        lo, hi = _binomial_range(n_speakers)
        print(f"{'parameter':<28}{'coverage of 95% interval':>26}{'binomial se':>13}   "
              f"(95% coverage gives {lo:.2f}-{hi:.2f} by chance with {n_speakers} speakers)")
        for name, h in hits.items():
            p = float(np.mean(h))
            print(f"{name:<28}{p:>26.2f}{np.sqrt(p * (1 - p) / len(h)):>13.3f}")
        p = float(all_hits.mean())
        # one speaker's intervals share its data: the standard error over speakers (cluster)
        per_speaker = np.mean(np.array([np.concatenate([np.asarray(v).reshape(n_speakers, -1)[i]
                                                        for v in hits.values()])
                                        for i in range(n_speakers)]), axis=1)
        print(f"{'all':<28}{p:>26.3f}{per_speaker.std(ddof=1) / np.sqrt(n_speakers):>13.3f}   "
              f"({all_hits.size} intervals; se over the {n_speakers} speakers, whose intervals share data)")
        agree = np.mean([a == b for a, b, _ in labels])
        decisive = [(a == b) for a, b, p in labels if p >= 0.9]
        print(f"strategy label right: {agree:.2f}; among decisive (P >= 0.9) labels: "
              f"{np.mean(decisive) if decisive else float('nan'):.2f} of {len(decisive)}")
    return float(all_hits.mean()), hits, labels


def _binomial_range(n, p=0.95, mass=0.95):
    """Central range of the coverage fraction of n intervals with true coverage p (binomial)."""
    from scipy.stats import binom

    return binom.ppf((1 - mass) / 2, n, p) / n, binom.ppf(1 - (1 - mass) / 2, n, p) / n


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speakers", type=int, default=20)
    parser.add_argument("--gestures", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-video-errors", action="store_true",
                        help="no measurement gain, per-rate offset or xi spread (data and fit)")
    args = parser.parse_args(argv)
    coverage(args.speakers, args.gestures, args.seed, video_errors=not args.no_video_errors)


if __name__ == "__main__":
    main()
