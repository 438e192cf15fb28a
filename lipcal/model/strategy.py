"""Speaking strategies: how a speaker's lip speed and amplitude follow the rate.

When the rate rises the force per mass ``a(R)`` rises (:mod:`lipcal.model.force`), and
eq. 11 ties ``a``, ``s`` and ``v`` together, leaving one degree of freedom that
the speaker chooses (Kuehn & Moll 1976; Ostry & Munhall 1985):

* ``keep_velocity``: ``v(R) = v_ref`` and ``s`` from eq. 12 (the paper's speaker);
* ``keep_amplitude``: ``s(R) = s_ref`` and ``v`` from eq. 11;
* ``mixed``: both change. lipcal parametrises the family by the *speed share*
  ``lambda`` in [0, 1], a geometric blend of the two speeds,
  ``v(R) = v_ref**lambda * v_ka(R)**(1 - lambda)`` with ``v_ka(R)`` the
  keep-amplitude speed, and ``s`` from eq. 12 at that speed. ``lambda = 1`` is
  keep_velocity, ``lambda = 0`` keep_amplitude.

The gesture's natural frequency then follows from eqs. 7-8,
``wn = pi v / (2 s sqrt(1 - xi^2))``.

Examples
--------
>>> from lipcal.profile import default_profile
>>> p = default_profile()
>>> k = kinematics(p.region("lower_lip"), p.strategy, [117, 190, 286],
...                reference_rate=p.reference_rate)
>>> bool(k.s[0] > k.s[1] > k.s[2])     # keep_velocity: amplitude shrinks with rate
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import viscoelastic as ve

__all__ = ["Kinematics", "kinematics"]


@dataclass(frozen=True)
class Kinematics:
    """Gesture kinematics of one region at one or more rates.

    Attributes
    ----------
    rate : float or ndarray
        Syllables per minute.
    force_per_mass : float or ndarray
        ``F(R)/m`` (mm/s^2).
    s : float or ndarray
        Displacement, final value of the step response (mm).
    v : float or ndarray
        Mean speed ``s / (T/4)`` (mm/s).
    wn : float or ndarray
        Natural frequency of the gesture (rad/s).
    xi : float
        Damping ratio.
    """

    rate: object
    force_per_mass: object
    s: object
    v: object
    wn: object
    xi: float


def kinematics(region, strategy, rate, *, reference_rate, alpha=ve.DEFAULT_ALPHA,
               nonlinear_unit_mm=ve.DEFAULT_NONLINEAR_UNIT_MM, extrapolate=False):
    """``(s, v, wn)`` of a region's gestures at ``rate`` under a strategy.

    Parameters
    ----------
    region : lipcal.profile.RegionParams
        ``xi``, ``s_ref``, ``v_ref`` and ``force`` are used (at their means).
    strategy : lipcal.profile.Strategy
        Its ``share`` (lambda) selects the member of the family.
    rate : float or array_like
        Syllables per minute.
    reference_rate : float
        Rate at which ``s_ref`` and ``v_ref`` hold (unused by the formulas
        themselves, which depend only on ``a(R)``; kept to state the contract).
    alpha, nonlinear_unit_mm : float
        Eq. 10's exponent and length unit.
    extrapolate : bool
        Allow rates outside the force relation's valid range.

    Returns
    -------
    Kinematics

    Raises
    ------
    lipcal.errors.OutOfRangeError
        Rate outside the valid range (unless ``extrapolate``).
    lipcal.errors.ModelDomainError
        The strategy asks for a speed beyond eq. 12's limit at that rate.
    """
    del reference_rate  # the formulas need only a(R); see docstring
    xi = region.xi.mean
    a = np.asarray(region.force(rate, extrapolate=extrapolate), dtype=float)
    share = strategy.share
    kw = dict(force_per_mass=a, xi=xi, alpha=alpha, nonlinear_unit_mm=nonlinear_unit_mm)
    v_ka = np.asarray(ve.speed_from_displacement(region.s_ref.mean, **kw))
    if share >= 1.0:
        v = np.broadcast_to(region.v_ref.mean, a.shape).astype(float)
    elif share <= 0.0:
        v = v_ka
    else:
        v = region.v_ref.mean**share * v_ka ** (1.0 - share)
    if share <= 0.0:
        s = np.broadcast_to(region.s_ref.mean, a.shape).astype(float)
    else:
        s = np.asarray(ve.displacement_from_speed(v, **kw))
    wn = np.asarray(ve.natural_frequency_from_gesture(s=s, v=v, xi=xi))

    def out(x):
        x = np.asarray(x, dtype=float)
        return float(x) if x.ndim == 0 else x.copy()

    return Kinematics(rate=out(np.asarray(rate, dtype=float)), force_per_mass=out(a), s=out(s),
                      v=out(v), wn=out(wn), xi=float(xi))
