"""Checks of the numbers a user passes in, with one style of message.

Examples
--------
>>> positive_number("fps", 30)
30.0
>>> positive_number("lead_in (s)", 0, allow_zero=True)
0.0
>>> positive_number("fps", float("nan"))
Traceback (most recent call last):
...
lipcal.errors.ParameterError: fps must be a positive finite number, got nan
"""

from __future__ import annotations

import math
import numbers

from .errors import ParameterError

__all__ = ["positive_number"]


def positive_number(name, value, *, allow_zero=False):
    """``value`` as a float if it is a finite number > 0 (>= 0 with ``allow_zero``).

    Raises
    ------
    ParameterError
        Not a number (booleans and strings are not), not finite, or out of range; the
        message names ``name``.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        kind = "a finite number >= 0" if allow_zero else "a positive finite number"
        raise ParameterError(f"{name} must be {kind}, got {value!r}")
    return v
