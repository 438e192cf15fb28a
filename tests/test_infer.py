"""The emcee posterior: recovery of known speakers, strategy, convergence, calibration."""

import numpy as np
import pytest

from lipcal.errors import ConvergenceError, NotEnoughDataError, ParameterError
from lipcal.infer import (
    Observation,
    classify_strategy,
    infer,
    observations_from_profile,
    predict_kinematics,
    sample_prior_profile,
)
from lipcal.model.strategy import kinematics
from lipcal.profile import Profile, default_profile

RATES = [117.0, 190.0, 286.0]


def with_share(profile, share, label):
    d = profile.to_dict()
    d["strategy"] = {"label": label, "speed_share": {"mean": share, "sd": 0.0, "ci95": [share, share]},
                     "evidence": {}}
    return Profile.from_dict(d)


@pytest.fixture(scope="session")
def default_posterior():
    # exact means of the default profile, errors as 20 gestures of 15% spread would give
    obs = observations_from_profile(default_profile(), RATES, n=20)
    return infer(obs, seed=3)


def test_predict_kinematics_is_the_strategy_family(rng):
    p = default_profile()
    for share in (0.0, 0.3, 1.0):
        q = with_share(p, share, "mixed")
        for name in q.region_names:
            reg = q.region(name)
            k = kinematics(reg, q.strategy, RATES, reference_rate=190.0)
            s, v, wn = predict_kinematics(xi=np.r_[reg.xi.mean], s_ref=np.r_[reg.s_ref.mean],
                                          v_ref=np.r_[reg.v_ref.mean], share=np.r_[share],
                                          force_per_mass=np.asarray(reg.force(RATES))[None])
            np.testing.assert_allclose(s[0], k.s, rtol=1e-10)
            np.testing.assert_allclose(v[0], k.v, rtol=1e-10)
            np.testing.assert_allclose(wn[0], k.wn, rtol=1e-10)


def test_posterior_recovers_the_default_speaker(default_posterior):
    post, p = default_posterior, default_profile()
    assert post.converged and post.n_steps >= 50 * post.tau.max()
    assert 0.1 < post.acceptance_fraction < 0.7
    assert post.burn >= 2 * post.tau.max() - 1 and post.thin >= 1
    est = post.estimates
    for name in p.region_names:
        r = p.region(name)
        for key in ("xi", "wn", "s_ref", "v_ref"):
            assert est[f"{name}.{key}"].contains(getattr(r, key).mean), (name, key)
        assert est[f"{name}.force_per_mass_ref"].contains(r.force(190.0))
        for i, rate in enumerate(post.rates):
            k = p.kinematics(name, rate)
            assert post.at_rates[name][i]["s"].contains(k.s)
            assert post.at_rates[name][i]["v"].contains(k.v)
    assert est["lower_lip.slope"].contains(p.region("lower_lip").force.slope)
    assert est["lambda"].contains(1.0)          # keep_velocity: the interval reaches the bound
    assert post.strategy.label == "keep_velocity"
    assert post.strategy.probabilities["keep_velocity"] > 0.9
    ev = post.strategy.evidence()
    assert set(ev["probabilities"]) == {"keep_velocity", "keep_amplitude", "mixed", "flat"}


def test_keep_amplitude_speaker_is_labelled_so():
    p = with_share(default_profile(), 0.0, "keep_amplitude")
    post = infer(observations_from_profile(p, RATES, n=20), seed=1)
    assert post.strategy.label == "keep_amplitude"
    assert post.estimates["lambda"].contains(0.0)
    for name in p.region_names:
        # keep_amplitude: s does not change with rate, v rises with it
        assert abs(post.strategy.elasticity_s[name].mean) < 0.05
        assert post.strategy.elasticity_v[name].lo > 0.1


def test_single_rate_is_undetermined_and_deterministic():
    obs = observations_from_profile(default_profile(), [190.0], n=20)
    a = infer(obs, seed=7)
    b = infer(obs, seed=7)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert a.single_rate and "lambda" not in a.names
    assert a.strategy.label == "undetermined" and "not identifiable" in a.strategy.note
    assert "lower_lip.value" in a.estimates and "lower_lip.slope" not in a.estimates
    assert a.estimates["lower_lip.xi"].contains(0.35)


def test_unconverged_chain_raises_with_tau():
    obs = observations_from_profile(default_profile(), RATES, n=20)
    with pytest.raises(ConvergenceError) as err:
        infer(obs, seed=0, max_steps=300, block=150, pilot_steps=200)
    assert err.value.tau is not None and len(err.value.tau) == 11
    assert "max_steps" in str(err.value)


def test_a_parameter_that_never_moves_is_named_not_a_crash(monkeypatch):
    # emcee's autocorrelation time is NaN for a parameter that no walker has moved (it divides by
    # its zero variance): seen on a speaker drawn from the prior, where the progress report then
    # failed on int(NaN) after the whole fit. The chain must end in a ConvergenceError naming it.
    import emcee

    obs = observations_from_profile(default_profile(), RATES, n=20)
    real = emcee.EnsembleSampler.get_autocorr_time

    def stuck(self, **kw):
        tau = np.array(real(self, **kw), dtype=float)
        tau[0] = np.nan
        return tau

    monkeypatch.setattr(emcee.EnsembleSampler, "get_autocorr_time", stuck)
    seen = []
    with pytest.raises(ConvergenceError) as err:
        infer(obs, seed=0, max_steps=300, block=150, pilot_steps=200, progress=lambda i, n: seen.append((i, n)))
    assert "did not move" in str(err.value)
    assert np.isnan(err.value.tau[0])
    assert seen and all(n <= 200 + 300 for _, n in seen)


def test_small_coverage_over_speakers_from_the_prior():
    """The 95% intervals contain the truth about 95% of the time (tools/coverage_fit.py: more)."""
    rng = np.random.default_rng(11)
    hits = []
    for i in range(3):
        prof = sample_prior_profile(rng, rates=RATES)
        post = infer(observations_from_profile(prof, RATES, n=15, rng=rng), seed=i)
        for name in prof.region_names:
            r = prof.region(name)
            for key in ("xi", "wn", "s_ref", "v_ref"):
                hits.append(post.estimates[f"{name}.{key}"].contains(getattr(r, key).mean))
            for j, rate in enumerate(post.rates):
                k = prof.kinematics(name, rate)
                hits.append(post.at_rates[name][j]["s"].contains(k.s))
                hits.append(post.at_rates[name][j]["v"].contains(k.v))
        hits.append(post.estimates["lambda"].contains(prof.strategy.speed_share.mean))
    # 3 speakers x 21 intervals; with 95% coverage, 57 or fewer hits of 63 has probability < 1%
    # even for independent intervals (binomial); the intervals of one speaker are correlated,
    # so the bound is loose on purpose.
    assert np.mean(hits) >= 0.85


def test_classify_strategy():
    assert classify_strategy(0.0, 0.0) == "flat"
    assert classify_strategy(0.05, -0.4, rope=0.1) == "keep_velocity"


def test_observation_validation():
    with pytest.raises(ParameterError):
        Observation(region="lower_lip", rate=190, s=-1, v=10, s_se=0.1, v_se=1, n=10)
    with pytest.raises(NotEnoughDataError):
        Observation(region="lower_lip", rate=190, s=1, v=10, s_se=0.1, v_se=1, n=2)
    with pytest.raises(ParameterError):
        Observation(region="lower_lip", rate=190, s=1, v=10, s_se=0.1, v_se=1, n=5, xi=0.3)
    with pytest.raises(NotEnoughDataError):
        Observation.from_gestures("lower_lip", 190, [1.0, 2.0], [10.0, 20.0])
    o = Observation.from_gestures("lower_lip", 190, [1.0, 2.0, 3.0], [10.0, 20.0, 30.0])
    assert o.s == 2.0 and o.corr > 0.99
    with pytest.raises(ParameterError):
        infer([o, Observation(region="upper_lip", rate=117, s=1, v=10, s_se=0.1, v_se=1, n=5)])
    with pytest.raises(NotEnoughDataError):
        infer([])


@pytest.fixture(scope="session")
def gained_observations():
    # the default speaker's exact means, every s and v of the lower lip read 8% low (a tracker's gain)
    from dataclasses import replace

    obs = observations_from_profile(default_profile(), RATES, n=20)
    g = 0.92
    return tuple(replace(o, s=o.s * g, v=o.v * g, s_se=o.s_se * g, v_se=o.v_se * g) if o.region == "lower_lip"
                 else o for o in obs)


_PLAIN = {}


def _plain_posterior(obs):
    """The posterior without the video error terms, computed once."""
    if "post" not in _PLAIN:
        _PLAIN["post"] = infer(obs, seed=1)
    return _PLAIN["post"]


def test_measurement_gain_term_covers_a_systematic_scale_error(gained_observations):
    """An 8% gain error is 1.6 sd of a 5% gain prior: inside the 95% interval of s_ref and v_ref with the
    term; without it the gestures' scatter (3.4% per rate, ~2% pooled) puts the truth outside. The
    damping ratio and wn (ratios of s and v) are the same with and without it."""
    truth = default_profile().region("lower_lip")
    plain = _plain_posterior(gained_observations)
    gained = infer(gained_observations, seed=1, gain_sd=0.05)
    assert not plain.estimates["lower_lip.s_ref"].contains(truth.s_ref.mean)
    assert gained.estimates["lower_lip.s_ref"].contains(truth.s_ref.mean)
    assert gained.estimates["lower_lip.v_ref"].contains(truth.v_ref.mean)
    assert gained.estimates["lower_lip.gain"].contains(0.92)
    assert "lower_lip.log_gain" in gained.names and "lower_lip.log_gain" not in plain.names
    for post in (plain, gained):
        assert post.estimates["lower_lip.xi"].contains(truth.xi.mean)
        assert post.estimates["lower_lip.wn"].contains(truth.wn.mean)
    # the posterior's predictions use the same model (gain parameters included)
    s, v, wn, a = gained.predict("lower_lip", [190.0])
    assert s.shape == (gained.samples.shape[0], 1)


def test_offset_and_floor_widen_and_are_validated(gained_observations):
    base = _plain_posterior(gained_observations)
    wide = infer(gained_observations, seed=1, offset_sd=0.05, xi_spread_floor=0.01)
    assert wide.estimates["lower_lip.s_ref"].sd > base.estimates["lower_lip.s_ref"].sd
    assert wide.estimates["lower_lip.xi"].sd > base.estimates["lower_lip.xi"].sd
    assert wide.estimates["lower_lip.tau_xi"].mean == pytest.approx(0.01)
    for bad in (dict(gain_sd=-0.1), dict(offset_sd=float("nan")), dict(xi_spread_floor=2.0)):
        with pytest.raises(ParameterError):
            infer(gained_observations, **bad)


def test_speed_error_widens_wn_and_s_by_at_most_its_quadrature_sum(gained_observations):
    """A per-rate speed error of 2% (speed_sd) is one more variance on each rate's log v: the wn at each
    rate is known worse, by at most the quadrature sum (the model ties the rates together, so by less);
    the steps, observed directly but tied to the speeds through the force and the strategy, by no more
    than that either; the means stay within their sds."""
    base = _plain_posterior(gained_observations)
    wide = infer(gained_observations, seed=1, speed_sd=0.02)
    assert wide.speed_sd == 0.02 and base.speed_sd == 0.0
    for r in ("upper_lip", "lower_lip"):
        for k in range(len(RATES)):
            b, w = base.at_rates[r][k]["wn"], wide.at_rates[r][k]["wn"]
            sd_b, sd_w = b.sd / b.mean, w.sd / w.mean   # of log wn, to first order
            assert sd_b < sd_w <= 1.1 * np.hypot(sd_b, 0.02)   # 10%: Monte Carlo error of an sd
            assert abs(w.mean - b.mean) < 2 * w.sd
            sb, sw = base.at_rates[r][k]["s"], wide.at_rates[r][k]["s"]
            assert sw.sd / sw.mean <= 1.1 * np.hypot(sb.sd / sb.mean, 0.02)
            assert abs(sw.mean - sb.mean) < 2 * sw.sd
    for bad in (-0.01, float("inf"), 1.0):
        with pytest.raises(ParameterError, match="speed_sd"):
            infer(gained_observations, speed_sd=bad)


def test_observations_speed_spread_moves_each_rates_speeds_together():
    """With no step spread and no speed noise every gesture's v/s is the model's; speed_spread multiplies
    one rate's speeds by one log-normal factor: over 200 rates the log ratios' sd is speed_spread to within
    the sampling error of an sd (sigma / sqrt(2 n), 5%; 3.5 of them allowed), and the steps are exact."""
    prof = default_profile()
    rates = np.linspace(120.0, 280.0, 200)
    obs = observations_from_profile(prof, rates, n=5, spread=0.0, speed_noise=0.0, speed_spread=0.03,
                                    rng=np.random.default_rng(7))
    d = []
    for o in obs:
        k = prof.kinematics(o.region, o.rate, extrapolate=True)
        assert o.s == pytest.approx(k.s, rel=1e-12)
        d.append(np.log((o.v / o.s) / (k.v / k.s)))
    d = np.array(d)
    assert d.std(ddof=1) == pytest.approx(0.03, rel=3.5 * 0.05)
    assert abs(d.mean()) < 3.5 * 0.03 / np.sqrt(d.size)
