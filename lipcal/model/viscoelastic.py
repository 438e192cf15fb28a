r"""One lip region as an underdamped visco-elastic system (Zhou & Wang 2009, eqs. 4-12).

A patch of lip skin pulled by one linear muscle obeys

.. math:: m\ddot x + c\dot x + kx = F\,u(t)                                  \qquad (4)

and so moves by the step response of a damped oscillator. From the average speed
``v`` and the displacement ``s`` of a gesture, with contraction time ``T/4 = s/v``
(eq. 7) and a stiffness that grows with displacement (eq. 10), the paper ties
speed, displacement and the force per mass ``a = F/m`` together (eqs. 11, 12).

Conventions
-----------
* Lengths are millimetres, times seconds, speeds mm/s, the force per mass
  ``a = F/m`` is mm/s^2 (an acceleration: m and F are not separately
  identifiable from kinematics, see docs/model.md#identifiability).
* Eq. 10, ``K = k (1 + s^2)^alpha``, adds 1 to ``s^2``, so ``s`` there is a pure
  number: ``s`` measured in a chosen length unit. That unit is the keyword
  ``nonlinear_unit_mm`` (millimetres per unit); lipcal's default is the
  centimetre (``10.0``), under which lips stiffen mildly over their working range
  of a few millimetres (1.12x at 5 mm). ``nonlinear_unit_mm=1.0`` reproduces the
  paper's formulas read with ``s`` in millimetres. Profiles record the unit.
* ``s`` is the *final* value of the step response, not its first peak
  (see :func:`first_peak`).
* Eq. 12 is implemented as corrected (docs/model.md#eq-12), ``(1 - xi^2)^2`` in the
  denominator; ``printed=True`` gives the paper's printed form, for comparison
  only.

Examples
--------
>>> import numpy as np
>>> from lipcal.model import viscoelastic as ve
>>> v = ve.speed_from_displacement(5.0, force_per_mass=6000.0, xi=0.35)
>>> round(float(v), 2)
97.69
>>> round(float(ve.displacement_from_speed(v, force_per_mass=6000.0, xi=0.35)), 6)
5.0
"""

from __future__ import annotations

import numpy as np
from scipy import optimize

from ..errors import ModelDomainError, ParameterError

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_NONLINEAR_UNIT_MM",
    "XI_BOUNDS",
    "damped_frequency",
    "step_response",
    "period",
    "contraction_time",
    "rise_time",
    "first_peak",
    "stiffness",
    "nonlinear_stiffness",
    "natural_frequency_from_gesture",
    "speed_from_displacement",
    "displacement_from_speed",
    "speed_limit",
    "force_per_mass_from_gesture",
]

DEFAULT_ALPHA = 0.5
"""Exponent of the nonlinear stiffness (eq. 10); the paper uses 0.5."""

DEFAULT_NONLINEAR_UNIT_MM = 10.0
"""Millimetres per unit of ``s`` inside eq. 10's ``1 + s^2`` (10: centimetres)."""

XI_BOUNDS = (0.02, 0.98)
"""Damping ratios lipcal fits and infers: underdamped (eq. 4), kept off 0 and 1, where
the period or the oscillation that identifies ``wn`` vanishes."""


# ----------------------------------------------------------------- validation
def _finite(name, value):
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    return arr


def _xi(xi):
    arr = _finite("xi (damping ratio)", xi)
    if np.any((arr <= 0) | (arr >= 1)):
        raise ParameterError(
            f"xi (damping ratio) must lie in (0, 1) for the underdamped model, got {xi!r}"
        )
    return arr


def _positive(name, value, *, allow_zero=False):
    arr = _finite(name, value)
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        bound = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{name} must be {bound}, got {value!r}")
    return arr


def _alpha(alpha):
    arr = _finite("alpha (eq. 10 exponent)", alpha)
    if arr.ndim or arr < 0:
        raise ParameterError(f"alpha (eq. 10 exponent) must be a scalar >= 0, got {alpha!r}")
    return float(arr)


def _out(x):
    """Return a Python float for scalar input, an array otherwise."""
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


# ----------------------------------------------------------- eqs. 5, 6, 7
def damped_frequency(*, xi, wn):
    """Damped natural frequency ``wd = wn sqrt(1 - xi^2)`` (rad/s).

    Examples
    --------
    >>> round(damped_frequency(xi=0.6, wn=10.0), 6)
    8.0
    """
    return _out(_positive("wn (natural frequency)", wn) * np.sqrt(1.0 - _xi(xi) ** 2))


def step_response(t, *, xi, wn, final=1.0):
    r"""Unit-step response of the underdamped system (eq. 5), scaled to ``final``.

    .. math:: x(t) = s\left[1 - \frac{e^{-\xi\omega_n t}}{\sqrt{1-\xi^2}}
              \cos(\omega_d t - \varphi)\right],\quad
              \varphi = \arctan\frac{\xi}{\sqrt{1-\xi^2}}

    Parameters
    ----------
    t : array_like
        Times since the onset of the force (s). Times before 0 give 0.
    xi : float
        Damping ratio, in (0, 1).
    wn : float
        Natural frequency ``sqrt(k/m)`` (rad/s).
    final : float
        Final value ``s = F/k`` (mm).

    Returns
    -------
    float or ndarray
        Displacement from rest (mm).

    Examples
    --------
    >>> round(step_response(0.0, xi=0.3, wn=40.0, final=5.0), 12)
    0.0
    >>> round(step_response(10.0, xi=0.3, wn=40.0, final=5.0), 6)
    5.0
    """
    t = _finite("t", t)
    xi = _xi(xi)
    wn = _positive("wn (natural frequency)", wn)
    final = _finite("final", final)
    root = np.sqrt(1.0 - xi**2)
    wd = wn * root
    phi = np.arctan(xi / root)
    tt = np.maximum(t, 0.0)
    x = final * (1.0 - np.exp(-xi * wn * tt) / root * np.cos(wd * tt - phi))
    return _out(np.where(t < 0, 0.0, x))


def period(*, xi, wn):
    """Period of the damped oscillation ``T = 2 pi / wd`` (eq. 6), in s.

    Eq. 6 writes it as ``2 pi sqrt(m / (k (1 - xi^2)))``, the same with
    ``wn = sqrt(k/m)``.

    Examples
    --------
    >>> round(period(xi=0.6, wn=10.0), 6)
    0.785398
    """
    return _out(2.0 * np.pi / damped_frequency(xi=xi, wn=wn))


def contraction_time(*, xi, wn):
    """The paper's contraction time ``t_con = T/4`` (eq. 7), in s.

    See :func:`rise_time` for the exact time to first reach the final value.

    Examples
    --------
    >>> round(contraction_time(xi=0.6, wn=10.0), 6)
    0.19635
    """
    return _out(np.asarray(period(xi=xi, wn=wn)) / 4.0)


def rise_time(*, xi, wn):
    """Exact time for the step response to first reach its final value, in s.

    ``(pi - arccos xi) / wd``. It tends to the paper's ``T/4`` only as
    ``xi -> 0`` and is longer for any real damping (by 22% at ``xi = 0.35``).

    Examples
    --------
    >>> t = rise_time(xi=0.35, wn=40.0)
    >>> round(step_response(t, xi=0.35, wn=40.0), 9)
    1.0
    >>> round(t / contraction_time(xi=0.35, wn=40.0), 3)
    1.228
    """
    xi_a = _xi(xi)
    return _out((np.pi - np.arccos(xi_a)) / damped_frequency(xi=xi, wn=wn))


def first_peak(*, xi, final=1.0):
    """Value of the first overshoot peak, ``s (1 + exp(-pi xi / sqrt(1 - xi^2)))``.

    It comes at ``T/2``. At ``xi = 0.35`` it is 31% above ``s``: "peak over time
    to peak" is not (s, v).

    Examples
    --------
    >>> round(first_peak(xi=0.35, final=1.0), 3)
    1.309
    """
    xi = _xi(xi)
    return _out(_finite("final", final) * (1.0 + np.exp(-np.pi * xi / np.sqrt(1.0 - xi**2))))


# --------------------------------------------------------------- eqs. 8, 10
def stiffness(*, s, v, xi, mass=1.0):
    r"""Linear stiffness from a gesture's displacement and mean speed (eq. 8).

    .. math:: k = \frac{\pi^2 m v^2}{4 (1-\xi^2) s^2}

    With ``mass=1`` (the default) it is the stiffness per mass, ``wn^2``
    (1/s^2).

    Parameters
    ----------
    s : array_like
        Displacement (mm), > 0.
    v : array_like
        Mean speed during contraction (mm/s), > 0.
    xi : float
        Damping ratio.
    mass : float
        Mass (any unit; ``k`` comes out in that unit per s^2).

    Examples
    --------
    >>> round(stiffness(s=5.0, v=100.0, xi=0.35), 3)
    1124.741
    """
    s = _positive("s (displacement, mm)", s)
    v = _positive("v (speed, mm/s)", v)
    xi = _xi(xi)
    mass = _positive("mass", mass)
    return _out(np.pi**2 * mass * v**2 / (4.0 * (1.0 - xi**2) * s**2))


def nonlinear_stiffness(k, s, *, alpha=DEFAULT_ALPHA, nonlinear_unit_mm=DEFAULT_NONLINEAR_UNIT_MM):
    """Stiffness at displacement ``s``: ``K = k (1 + (s/unit)^2)^alpha`` (eq. 10).

    Parameters
    ----------
    k : array_like
        Linear stiffness (any unit; ``K`` has the same).
    s : array_like
        Displacement (mm).
    alpha : float
        Exponent (0.5 in the paper, after Zhang, Prakash & Sung 2004).
    nonlinear_unit_mm : float
        Millimetres per unit of ``s`` in ``1 + s^2`` (10 = centimetres).

    Examples
    --------
    >>> round(nonlinear_stiffness(1.0, 5.0), 6)    # 5 mm = 0.5 cm
    1.118034
    >>> round(nonlinear_stiffness(1.0, 5.0, nonlinear_unit_mm=1.0), 6)
    5.09902
    """
    k = _positive("k (stiffness)", k)
    s = _positive("s (displacement, mm)", s, allow_zero=True)
    unit = _positive("nonlinear_unit_mm", nonlinear_unit_mm)
    return _out(k * (1.0 + (s / unit) ** 2) ** _alpha(alpha))


def natural_frequency_from_gesture(*, s, v, xi):
    """Natural frequency implied by a gesture's ``(s, v)`` (eqs. 7-8), rad/s.

    ``T/4 = s/v`` gives ``wn = pi v / (2 s sqrt(1 - xi^2))``; the square of it is
    :func:`stiffness` per unit mass.

    Examples
    --------
    >>> wn = natural_frequency_from_gesture(s=5.0, v=100.0, xi=0.35)
    >>> round(5.0 / contraction_time(xi=0.35, wn=wn), 6)
    100.0
    """
    return _out(np.sqrt(stiffness(s=s, v=v, xi=xi)))


# ----------------------------------------------------------- eqs. 11 and 12
def _g(s_u, alpha):
    """``s / (1 + s^2)^alpha`` in the eq. 10 unit: what ``pi^2 v^2 / (4 (1-xi^2) a)`` equals."""
    return s_u / (1.0 + s_u**2) ** alpha


def _g_sup(alpha):
    """Supremum of :func:`_g` over s >= 0 (in the eq. 10 unit), and where it is reached."""
    if alpha < 0.5:
        return np.inf, np.inf
    if alpha == 0.5:
        return 1.0, np.inf
    s_star = 1.0 / np.sqrt(2.0 * alpha - 1.0)
    return float(_g(s_star, alpha)), s_star


def speed_from_displacement(
    s, *, force_per_mass, xi, alpha=DEFAULT_ALPHA, nonlinear_unit_mm=DEFAULT_NONLINEAR_UNIT_MM
):
    r"""Mean lip speed from displacement at a given force per mass (eq. 11).

    .. math:: v = \sqrt{\frac{4 s (1-\xi^2) a}{\pi^2 (1 + s^2)^{\alpha}}}

    with ``a = F(R)/m`` and ``s`` inside ``1 + s^2`` in units of
    ``nonlinear_unit_mm``. For ``alpha = 0.5`` this is the paper's eq. 11.

    Parameters
    ----------
    s : array_like
        Displacement (mm), >= 0.
    force_per_mass : array_like
        ``F(R)/m`` (mm/s^2), > 0; see :mod:`lipcal.model.force`.
    xi : float
        Damping ratio, in (0, 1).
    alpha : float
        Exponent of eq. 10.
    nonlinear_unit_mm : float
        Length unit of eq. 10, in mm.

    Returns
    -------
    float or ndarray
        Speed (mm/s).

    Examples
    --------
    >>> round(speed_from_displacement(4.0, force_per_mass=5000.0, xi=0.3), 3)
    82.756
    """
    s = _positive("s (displacement, mm)", s, allow_zero=True)
    a = _positive("force_per_mass (F/m, mm/s^2)", force_per_mass)
    xi = _xi(xi)
    alpha = _alpha(alpha)
    unit = _positive("nonlinear_unit_mm", nonlinear_unit_mm)
    v2 = 4.0 * s * (1.0 - xi**2) * a / (np.pi**2 * (1.0 + (s / unit) ** 2) ** alpha)
    return _out(np.sqrt(v2))


def speed_limit(*, force_per_mass, xi, alpha=DEFAULT_ALPHA, nonlinear_unit_mm=DEFAULT_NONLINEAR_UNIT_MM):
    r"""Largest speed for which eq. 12 has a displacement (mm/s); ``inf`` if none.

    For ``alpha = 0.5``: ``v^2 < 4 (1 - xi^2) a L / pi^2`` with ``L`` the eq. 10
    unit in mm (docs/model.md#eq-12-limit). For ``alpha > 0.5`` eq. 11 has a maximum
    speed, reached at ``s = L / sqrt(2 alpha - 1)``; for ``alpha < 0.5`` every
    speed has a displacement.

    Examples
    --------
    >>> round(speed_limit(force_per_mass=6000.0, xi=0.35), 2)
    146.09
    """
    a = _positive("force_per_mass (F/m, mm/s^2)", force_per_mass)
    xi = _xi(xi)
    unit = _positive("nonlinear_unit_mm", nonlinear_unit_mm)
    g_sup, _ = _g_sup(_alpha(alpha))
    return _out(np.sqrt(4.0 * (1.0 - xi**2) * a * unit * g_sup / np.pi**2))


def displacement_from_speed(
    v,
    *,
    force_per_mass,
    xi,
    alpha=DEFAULT_ALPHA,
    nonlinear_unit_mm=DEFAULT_NONLINEAR_UNIT_MM,
    printed=False,
):
    r"""Displacement from mean lip speed at a given force per mass (eq. 12, corrected).

    .. math:: s = \sqrt{\frac{\pi^4 v^4}{16 a^2 (1-\xi^2)^2 - \pi^4 v^4}}

    in the units of eq. 10 (``L = nonlinear_unit_mm``), the exact inverse of
    :func:`speed_from_displacement`. For ``alpha != 0.5`` the inverse is found
    numerically (on the rising branch of eq. 11 when ``alpha > 0.5``).

    Parameters
    ----------
    v : array_like
        Speed (mm/s), >= 0.
    force_per_mass : array_like
        ``F(R)/m`` (mm/s^2), > 0.
    xi : float
        Damping ratio, in (0, 1).
    alpha : float
        Exponent of eq. 10.
    nonlinear_unit_mm : float
        Length unit of eq. 10, in mm.
    printed : bool
        Use the paper's printed eq. 12, with ``(1 - xi^2)`` where the algebra
        gives ``(1 - xi^2)^2``. It is not the inverse of eq. 11 and is offered
        only to compare with the paper (``alpha = 0.5`` only).

    Returns
    -------
    float or ndarray
        Displacement (mm).

    Raises
    ------
    ModelDomainError
        If a speed is at or beyond :func:`speed_limit`: eq. 12 then has no real
        solution (the force at that rate cannot move the lip that fast).

    Examples
    --------
    >>> s = displacement_from_speed(100.0, force_per_mass=6000.0, xi=0.35)
    >>> round(s, 4)
    5.3051
    >>> round(displacement_from_speed(100.0, force_per_mass=6000.0, xi=0.35, printed=True), 3)
    4.886
    >>> displacement_from_speed(200.0, force_per_mass=6000.0, xi=0.35)
    Traceback (most recent call last):
    ...
    lipcal.errors.ModelDomainError: speed 200 mm/s has no displacement in eq. 12: at F/m = 6000 mm/s^2 and xi = 0.35 ...
    """
    v = _positive("v (speed, mm/s)", v, allow_zero=True)
    a = _positive("force_per_mass (F/m, mm/s^2)", force_per_mass)
    xi_a = _xi(xi)
    alpha = _alpha(alpha)
    unit = _positive("nonlinear_unit_mm", nonlinear_unit_mm)
    v, a, xi_a = np.broadcast_arrays(v, a, xi_a)
    limit = np.asarray(speed_limit(force_per_mass=a, xi=xi_a, alpha=alpha, nonlinear_unit_mm=unit))
    over = v >= limit
    if np.any(over):
        i = np.flatnonzero(over.ravel())[0]
        raise ModelDomainError(
            f"speed {v.ravel()[i]:g} mm/s has no displacement in eq. 12: at F/m = "
            f"{a.ravel()[i]:g} mm/s^2 and xi = {xi_a.ravel()[i]:g} the lip cannot move faster "
            f"than {limit.ravel()[i]:.1f} mm/s; lower the speed or raise the rate's force",
            limit=float(limit.ravel()[i]),
        )
    # q = s / (1 + s^2)^alpha in the eq. 10 unit
    q = np.pi**2 * v**2 / (4.0 * (1.0 - xi_a**2) * a) / unit
    if printed:
        if alpha != 0.5:
            raise ParameterError("the printed eq. 12 exists only for alpha = 0.5")
        v_u, a_u = v / unit, a / unit
        den = 16.0 * a_u**2 * (1.0 - xi_a**2) - np.pi**4 * v_u**4
        if np.any(den <= 0):
            raise ModelDomainError("the printed eq. 12 has no real solution at this speed")
        return _out(unit * np.sqrt(np.pi**4 * v_u**4 / den))
    if alpha == 0.5:
        s_u = q / np.sqrt(1.0 - q**2)
    else:
        _, s_star = _g_sup(alpha)
        hi_default = s_star if np.isfinite(s_star) else None
        s_u = np.empty_like(q)
        for idx, qi in np.ndenumerate(q):
            if qi == 0:
                s_u[idx] = 0.0
                continue
            hi = hi_default
            if hi is None:
                hi = max(1.0, qi)
                while _g(hi, alpha) < qi:
                    hi *= 2.0
            s_u[idx] = optimize.brentq(lambda x: _g(x, alpha) - qi, 0.0, hi, xtol=1e-14, rtol=1e-13)
    return _out(unit * s_u)


def force_per_mass_from_gesture(
    *, s, v, xi, alpha=DEFAULT_ALPHA, nonlinear_unit_mm=DEFAULT_NONLINEAR_UNIT_MM
):
    r"""Force per mass implied by a gesture's ``(s, v)``: eq. 11 solved for ``a``.

    .. math:: a = \frac{\pi^2 v^2 (1 + s^2)^\alpha}{4 (1-\xi^2) s}

    Examples
    --------
    >>> a = force_per_mass_from_gesture(s=5.0, v=100.0, xi=0.35)
    >>> round(speed_from_displacement(5.0, force_per_mass=a, xi=0.35), 6)
    100.0
    """
    s = _positive("s (displacement, mm)", s)
    v = _positive("v (speed, mm/s)", v)
    xi = _xi(xi)
    unit = _positive("nonlinear_unit_mm", nonlinear_unit_mm)
    return _out(np.pi**2 * v**2 * (1.0 + (s / unit) ** 2) ** _alpha(alpha) / (4.0 * (1.0 - xi**2) * s))
