"""Tests of lipcal.fit.assemble: the profile made from a posterior."""

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
TEXT = "八百标兵奔北坡，炮兵并排北边跑。"
RATES = (117.0, 190.0, 286.0)


def _knee_posterior(heavy_tailed):
    """A posterior-like object for :func:`lipcal.fit.assemble.force_block`: upper-lip samples of the knee
    model on [114, 182] syllables/min with the reference rate at its top (as when the slow and
    habitual samples are fitted alone). Every sample's force is positive over the range. With
    ``heavy_tailed`` the knee comes within 0.05 syllables/min of the bottom, where its low slope
    (the force's change over the distance to the knee) grows without bound."""
    from types import SimpleNamespace

    from lipcal.profile import Estimate

    rng = np.random.default_rng(3)
    lo, hi, n = 114.0, 182.0, 4000
    a_ref = rng.normal(4400.0, 100.0, n)
    knee = rng.uniform(lo + 0.05 if heavy_tailed else 140.0, hi if heavy_tailed else 160.0, n)
    a_lo = rng.uniform(500.0, 4000.0, n)
    b_lo, b_hi = (1.0 - a_lo / a_ref) / (knee - lo), np.zeros(n)
    est = {"upper_lip.knee": Estimate.from_samples(knee), "upper_lip.at_knee": Estimate.from_samples(a_ref),
           "upper_lip.slope_low": Estimate.from_samples(b_lo * a_ref),
           "upper_lip.slope_high": Estimate.from_samples(b_hi * a_ref)}

    def predict(region, rates):
        """Per-sample (s, v, wn, force per mass) at ``rates``; only the force is used here. The
        reference rate is the top of the range, so the force is a_ref from the knee up."""
        rate, k = np.asarray(rates, float)[None], knee[:, None]
        force = np.where(rate < k, a_ref[:, None] * (1.0 + b_lo[:, None] * (rate - k)), a_ref[:, None])
        return None, None, None, force

    post = SimpleNamespace(estimates=est, valid_range=(lo, hi), single_rate=False, predict=predict)
    return post, a_lo, a_ref


def test_knee_model_with_heavy_tailed_slopes_still_makes_a_positive_force():
    """The means of heavy-tailed slope samples made a line that is negative at the range's bottom
    (here -4066 mm/s^2, every sample at least 500): `lipcal fit` then wrote no profile at all (seen
    with notebooks/01_calibrate_speaker.py). The block now holds the points of the posterior mean
    force curve, and says so; its force at the range's ends is the samples' mean force there."""
    from lipcal.fit.assemble import force_block
    from lipcal.model.force import force_from_dict

    post, a_lo, a_ref = _knee_posterior(heavy_tailed=True)
    est = post.estimates
    plain = est["upper_lip.at_knee"].mean + est["upper_lip.slope_low"].mean * (114.0 - est["upper_lip.knee"].mean)
    assert plain < 0  # the case: the line of the means is not a force
    block = force_block(post, "upper_lip")
    assert "mean force curve" in block["note"]
    force = force_from_dict(block)
    # the samples' mean force at both ends, to round-off (a 4000-sample mean, no sampling error here)
    assert force(114.0) == pytest.approx(a_lo.mean(), rel=1e-9)
    assert force(182.0) == pytest.approx(a_ref.mean(), rel=1e-9)
    # sd and interval stay the parameter's own
    assert block["slope_low"]["sd"] == est["upper_lip.slope_low"].sd


def test_knee_model_with_well_placed_knee_keeps_the_means():
    from lipcal.fit.assemble import force_block

    post, _, _ = _knee_posterior(heavy_tailed=False)
    block = force_block(post, "upper_lip")
    assert "note" not in block
    for k in ("knee", "at_knee", "slope_low", "slope_high"):
        assert block[k] == post.estimates[f"upper_lip.{k}"].to_dict()


def test_a_rate_record_may_name_why_its_rates_are_doubtful():
    # build_profile copies the utterances' low-confidence reasons into the group's rate record;
    # the schema takes them as a list of strings and nothing else
    from lipcal.errors import ProfileError
    from lipcal.profile import Estimate, Profile, default_profile

    d = default_profile().to_dict()
    e = Estimate.normal(5.0, 0.5).to_dict()
    rec = {"label": "single", "start": 0.5, "end": 3.0, "syllables": 6, "rate": Estimate.normal(144.0, 15.0).to_dict(),
           "rate_source": "audio", "upper_lip": {"s": e, "v": e, "wn": e}, "lower_lip": {"s": e, "v": e, "wn": e},
           "low_confidence": ["audio clipped (2.0% of samples at full scale)"]}
    d["rates"] = [rec]
    assert Profile.from_dict(d).to_dict()["rates"][0]["low_confidence"] == rec["low_confidence"]
    d["rates"] = [dict(rec, low_confidence="clipped")]
    with pytest.raises(ProfileError):
        Profile.from_dict(d)
