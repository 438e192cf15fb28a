"""Speaking strategies: the speed-share family between keep_velocity and keep_amplitude."""


import numpy as np
from numpy.testing import assert_allclose

from lipcal.model import viscoelastic as ve
from lipcal.profile import Estimate, Profile, default_profile

RATES = np.array([117.0, 190.0, 286.0])


def profile_with(label, share):
    d = default_profile().to_dict()
    d["strategy"] = {"label": label, "speed_share": Estimate.exact(share).to_dict(), "evidence": {"method": "test"}}
    return Profile.from_dict(d)


def test_keep_velocity_keeps_speed_and_follows_eq12():
    p = profile_with("keep_velocity", 1.0)
    r = p.region("lower_lip")
    k = p.kinematics("lower_lip", RATES)
    assert_allclose(k.v, r.v_ref.mean)
    a = r.force(RATES)
    assert_allclose(k.s, ve.displacement_from_speed(r.v_ref.mean, force_per_mass=a, xi=r.xi.mean), rtol=1e-12)
    assert np.all(np.diff(k.s) < 0), "more force at a faster rate, same speed: smaller amplitude"


def test_keep_amplitude_keeps_displacement_and_follows_eq11():
    p = profile_with("keep_amplitude", 0.0)
    r = p.region("upper_lip")
    k = p.kinematics("upper_lip", RATES)
    assert_allclose(k.s, r.s_ref.mean)
    assert_allclose(k.v, ve.speed_from_displacement(r.s_ref.mean, force_per_mass=r.force(RATES), xi=r.xi.mean))
    assert np.all(np.diff(k.v) > 0)


def test_mixed_lies_between_and_satisfies_eq11():
    kv = profile_with("keep_velocity", 1.0).kinematics("lower_lip", RATES)
    ka = profile_with("keep_amplitude", 0.0).kinematics("lower_lip", RATES)
    p = profile_with("mixed", 0.5)
    km = p.kinematics("lower_lip", RATES)
    assert_allclose(km.v, np.sqrt(kv.v * ka.v), rtol=1e-12)  # geometric blend at lambda = 1/2
    lo, hi = np.minimum(kv.s, ka.s), np.maximum(kv.s, ka.s)
    assert np.all((km.s >= lo - 1e-9) & (km.s <= hi + 1e-9))
    r = p.region("lower_lip")
    # Whatever the strategy, each (s, v) pair is a solution of eq. 11 at that rate's force.
    assert_allclose(ve.speed_from_displacement(km.s, force_per_mass=r.force(RATES), xi=r.xi.mean), km.v, rtol=1e-10)


def test_wn_from_quarter_period():
    k = default_profile().kinematics("upper_lip", RATES)
    assert_allclose(k.s / ve.contraction_time(xi=k.xi, wn=k.wn), k.v, rtol=1e-12)
