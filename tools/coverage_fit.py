"""Coverage of lipcal's 95% intervals over synthetic speakers drawn from the prior.

For each speaker (``lipcal.infer.sample_prior_profile``), gestures are drawn at the
gesture level at three rates (``lipcal.infer.observations_from_profile``: step sizes
varying 15% from syllable to syllable, speeds with 5% measurement error, xi identified
with error 0.01), the posterior is sampled (``lipcal.fit.fit_gestures`` path without
video: ``lipcal.infer.infer``), and every true parameter is checked against its 95%
interval. A calibrated fit contains the truth about 95% of the time.

Run from the repository root: ``python tools/coverage_fit.py --speakers 20 --gestures 15``.
Prints one table; nothing is asserted.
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


def coverage(n_speakers=20, n_gestures=15, seed=0, rates=(117.0, 190.0, 286.0), verbose=True):
    from lipcal.infer import infer, observations_from_profile, sample_prior_profile

    rng = np.random.default_rng(seed)
    hits, labels = {}, []
    t0 = time.perf_counter()
    for i in range(n_speakers):
        prof = sample_prior_profile(rng, rates=rates)
        obs = observations_from_profile(prof, rates, n=n_gestures, rng=rng)
        post = infer(obs, seed=i)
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
        print(f"\n{n_speakers} speakers x {n_gestures} gestures per region and rate, {wall:.0f} s")
        print(f"{'parameter':<28}{'coverage of 95% interval':>26}")
        for name, h in hits.items():
            print(f"{name:<28}{np.mean(h):>26.2f}")
        print(f"{'all':<28}{all_hits.mean():>26.3f}   ({all_hits.size} intervals)")
        agree = np.mean([a == b for a, b, _ in labels])
        decisive = [(a == b) for a, b, p in labels if p >= 0.9]
        print(f"strategy label right: {agree:.2f}; among decisive (P >= 0.9) labels: "
              f"{np.mean(decisive) if decisive else float('nan'):.2f} of {len(decisive)}")
    return float(all_hits.mean()), hits, labels


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speakers", type=int, default=20)
    parser.add_argument("--gestures", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    coverage(args.speakers, args.gestures, args.seed)


if __name__ == "__main__":
    main()
