"""Muscle force per mass against speech rate (Zhou & Wang 2009, eqs. 1-3).

Lip EMG amplitude grows with speech rate (Wohlert & Hammen 2000) and force is
linear in EMG (eq. 1), so the force of a lip region is a (piecewise) linear
function of rate ``R`` (syllables per minute): linear for the lower lip,
piecewise linear with a knee ``R2`` for the upper lip (eq. 3). Kinematics fix
only ``F/m`` (docs/model.md#identifiability), so lipcal's coefficients are those
of the force per mass ``a(R) = F(R)/m`` in mm/s^2:

* lower lip, :class:`LinearForce`:  ``a(R) = slope * R + intercept``
  (the paper's ``C3 R + D3`` divided by ``m``);
* upper lip, :class:`PiecewiseLinearForce`: continuous at the knee,
  ``a(R) = at_knee + slope_low * (R - knee)`` below it and
  ``at_knee + slope_high * (R - knee)`` above it (the paper's ``C1, D1`` and
  ``C2, D2``, see :meth:`PiecewiseLinearForce.paper_coefficients`).

Both are valid on ``[R1, R3]`` (``valid_range``); asking outside it raises
:class:`~lipcal.errors.OutOfRangeError` unless ``extrapolate=True``.

Examples
--------
>>> lower = LinearForce(slope=30.0, intercept=1000.0, valid_range=(100.0, 300.0))
>>> lower(190.0)
6700.0
>>> lower(400.0)
Traceback (most recent call last):
...
lipcal.errors.OutOfRangeError: rate 400 syllables/min is outside the force-rate fit's valid range [100, 300]; ...
>>> lower(400.0, extrapolate=True)
13000.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import OutOfRangeError, ParameterError

__all__ = ["LinearForce", "PiecewiseLinearForce", "force_from_dict"]


def _check_range(valid_range):
    try:
        lo, hi = (float(x) for x in valid_range)
    except (TypeError, ValueError):
        raise ParameterError(f"valid_range must be two rates (R1, R3), got {valid_range!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
        raise ParameterError(f"valid_range must satisfy 0 < R1 <= R3, got {valid_range!r}")
    return lo, hi


def _check_finite(**values):
    for name, value in values.items():
        if not isinstance(value, (int, float, np.floating, np.integer)) or not np.isfinite(value):
            raise ParameterError(f"{name} must be a finite number, got {value!r}")


class _Base:
    valid_range: tuple[float, float]

    def _rates(self, rate, extrapolate):
        r = np.asarray(rate, dtype=float)
        if not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise ParameterError(f"speech rate must be a positive number of syllables/min, got {rate!r}")
        lo, hi = self.valid_range
        if not extrapolate:
            outside = (r < lo) | (r > hi)
            if np.any(outside):
                bad = r[outside].ravel()[0] if r.ndim else float(r)
                raise OutOfRangeError(
                    f"rate {bad:g} syllables/min is outside the force-rate fit's valid range "
                    f"[{lo:g}, {hi:g}]; ask for a rate inside it, or allow extrapolation "
                    "(--extrapolate; extrapolate=True) knowing the model was not fitted there",
                    rate=float(bad),
                    valid_range=(lo, hi),
                )
        return r

    def __call__(self, rate, *, extrapolate=False):
        """Force per mass ``F(R)/m`` (mm/s^2) at rate(s) ``R`` (syllables/min).

        Raises
        ------
        OutOfRangeError
            If a rate lies outside ``valid_range`` and ``extrapolate`` is false.
        ParameterError
            If the force per mass would not be positive at that rate.
        """
        r = self._rates(rate, extrapolate)
        a = self._evaluate(r)
        if np.any(a <= 0):
            raise ParameterError(
                f"the force-rate relation gives a non-positive force per mass at rate {rate!r}; "
                "its coefficients do not describe a contracting muscle there"
            )
        return float(a) if a.ndim == 0 else a

    def slope_at(self, rate):
        """Derivative ``d a / d R`` at a rate (mm/s^2 per syllable/min)."""
        raise NotImplementedError


@dataclass(frozen=True)
class LinearForce(_Base):
    """Force per mass linear in rate: ``a(R) = slope * R + intercept``.

    Parameters
    ----------
    slope : float
        mm/s^2 per (syllable/min).
    intercept : float
        mm/s^2.
    valid_range : (float, float)
        ``(R1, R3)`` in syllables/min.

    Examples
    --------
    >>> f = LinearForce(slope=20.0, intercept=2000.0, valid_range=(110, 300))
    >>> f.to_dict()["model"]
    'linear'
    """

    slope: float
    intercept: float
    valid_range: tuple[float, float]

    def __post_init__(self):
        _check_finite(slope=self.slope, intercept=self.intercept)
        object.__setattr__(self, "valid_range", _check_range(self.valid_range))
        lo, hi = self.valid_range
        if min(self._evaluate(np.array([lo, hi]))) <= 0:
            raise ParameterError(
                "force per mass must be positive over the whole valid range; "
                f"slope={self.slope:g}, intercept={self.intercept:g} on [{lo:g}, {hi:g}] is not"
            )

    def _evaluate(self, r):
        return self.slope * r + self.intercept

    def slope_at(self, rate):
        return float(self.slope)

    def to_dict(self):
        return {"model": "linear", "slope": self.slope, "intercept": self.intercept,
                "valid_range": list(self.valid_range)}


@dataclass(frozen=True)
class PiecewiseLinearForce(_Base):
    """Force per mass piecewise linear in rate, continuous at a knee ``R2``.

    Parameters
    ----------
    knee : float
        ``R2`` (syllables/min), inside ``valid_range``.
    at_knee : float
        ``a(R2)`` (mm/s^2).
    slope_low, slope_high : float
        Slopes below and above the knee (mm/s^2 per syllable/min).
    valid_range : (float, float)
        ``(R1, R3)``.

    Examples
    --------
    >>> f = PiecewiseLinearForce(knee=200, at_knee=5000, slope_low=10, slope_high=30,
    ...                          valid_range=(100, 300))
    >>> f([100, 200, 300]).tolist()
    [4000.0, 5000.0, 8000.0]
    >>> [round(c, 6) for c in f.paper_coefficients()]
    [10.0, 3000.0, 30.0, -1000.0]
    """

    knee: float
    at_knee: float
    slope_low: float
    slope_high: float
    valid_range: tuple[float, float]

    def __post_init__(self):
        _check_finite(knee=self.knee, at_knee=self.at_knee, slope_low=self.slope_low,
                      slope_high=self.slope_high)
        object.__setattr__(self, "valid_range", _check_range(self.valid_range))
        lo, hi = self.valid_range
        if not lo <= self.knee <= hi:
            raise ParameterError(
                f"knee R2 = {self.knee:g} must lie inside the valid range [{lo:g}, {hi:g}]"
            )
        if min(self._evaluate(np.array([lo, self.knee, hi]))) <= 0:
            raise ParameterError("force per mass must be positive over the whole valid range")

    def _evaluate(self, r):
        slope = np.where(r < self.knee, self.slope_low, self.slope_high)
        return self.at_knee + slope * (r - self.knee)

    def slope_at(self, rate):
        return float(self.slope_low if rate < self.knee else self.slope_high)

    def paper_coefficients(self):
        """The paper's ``(C1, D1, C2, D2)`` per unit mass: ``a = C R + D`` on each side."""
        d1 = self.at_knee - self.slope_low * self.knee
        d2 = self.at_knee - self.slope_high * self.knee
        return (float(self.slope_low), float(d1), float(self.slope_high), float(d2))

    def to_dict(self):
        return {"model": "piecewise_linear", "knee": self.knee, "at_knee": self.at_knee,
                "slope_low": self.slope_low, "slope_high": self.slope_high,
                "valid_range": list(self.valid_range)}


def force_from_dict(d):
    """Build a force-rate relation from a profile's ``force`` block (means only).

    Estimates ``{"mean", "sd", "ci95"}`` are read at their mean.

    Examples
    --------
    >>> force_from_dict({"model": "linear", "slope": {"mean": 20.0}, "intercept": 2000.0,
    ...                  "valid_range": [110, 300]})(150)
    5000.0
    """
    def val(x):
        return float(x["mean"]) if isinstance(x, dict) else float(x)

    model = d.get("model")
    if model == "linear":
        return LinearForce(slope=val(d["slope"]), intercept=val(d["intercept"]),
                           valid_range=tuple(d["valid_range"]))
    if model == "piecewise_linear":
        return PiecewiseLinearForce(knee=val(d["knee"]), at_knee=val(d["at_knee"]),
                                    slope_low=val(d["slope_low"]), slope_high=val(d["slope_high"]),
                                    valid_range=tuple(d["valid_range"]))
    if model == "constant":
        lo, hi = _check_range(d["valid_range"])
        return LinearForce(slope=0.0, intercept=val(d["value"]), valid_range=(lo, hi))
    raise ParameterError(f"unknown force model {model!r}; expected 'linear', 'piecewise_linear' or 'constant'")
