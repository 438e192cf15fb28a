"""The exact response of one lip region to piecewise-constant targets.

Each gesture is a step of the muscle force (docs/model.md#eq-5): between two
switches the region obeys ``x'' + 2 xi wn x' + wn^2 x = wn^2 u`` with a constant
target ``u``, so its motion is the closed-form underdamped response from the state
(position, velocity) it had at the switch. The state is propagated exactly from
switch to switch and every sample is computed from the state at the last switch
before it, so no error accumulates over frames. The gesture fit, the
identification and the synthesizer all use this one function.

Examples
--------
>>> import numpy as np
>>> from lipcal.model.response import piecewise_response
>>> x = piecewise_response([0.0, 0.5, 10.0], xi=0.3, wn=40.0, switch_times=[0.0, 1.0], targets=[2.0, 5.0])
>>> np.round(x, 6).tolist()
[0.0, 2.0, 5.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["Response", "response_with_states", "piecewise_response"]


@dataclass(frozen=True)
class Response:
    """A piecewise response and the region's state at each switch.

    Attributes
    ----------
    x : ndarray (n,)
        Displacement at the sample times (mm).
    position, velocity : ndarray (k,)
        Displacement (mm) and velocity (mm/s) at each switch, just as its target takes over.
    """

    x: np.ndarray
    position: np.ndarray
    velocity: np.ndarray


def response_with_states(t, *, switch_times, targets, wn, xi, x0=0.0, v0=0.0):
    """Response to ``targets[k]`` from ``switch_times[k]`` on, with the state at each switch.

    Parameters
    ----------
    t : array_like (n,)
        Sample times (s).
    switch_times : array_like (k,)
        Non-decreasing; the first is the start of the motion, with state ``x0``, ``v0``.
        A later switch placed before the start acts from the start.
    targets : array_like (k,)
        Target displacement after each switch (mm).
    wn, xi : float or array_like (k,)
        Natural frequency (rad/s, > 0) and damping ratio (0 < xi < 1), one value or one per segment.
    x0, v0 : float
        Displacement (mm) and velocity (mm/s) at the start. Before it the region rests at ``x0``.

    Returns
    -------
    Response

    Raises
    ------
    ParameterError
        Empty or mismatched switch times and targets, or ``wn``, ``xi`` outside their ranges.
    """
    t = np.asarray(t, dtype=float)
    sw = np.asarray(switch_times, dtype=float)
    u = np.asarray(targets, dtype=float)
    if sw.ndim != 1 or sw.shape != u.shape or sw.size == 0:
        raise ParameterError("switch_times and targets must be non-empty sequences of the same length")
    k = sw.size
    wn = np.broadcast_to(np.asarray(wn, dtype=float), (k,))
    xi = np.broadcast_to(np.asarray(xi, dtype=float), (k,))
    if not (np.all(wn > 0) and np.all((xi > 0) & (xi < 1))):
        raise ParameterError(f"need wn > 0 and 0 < xi < 1, got wn={wn.tolist()}, xi={xi.tolist()}")
    # Propagating backwards from a switch placed before the start would grow as exp(xi wn |tau|).
    starts = np.maximum(sw, sw[0])
    pos = np.empty(k)
    vel = np.empty(k)
    pos[0], vel[0] = x0, v0
    for j in range(k - 1):
        sig = xi[j] * wn[j]
        wd = wn[j] * math.sqrt(1.0 - xi[j] ** 2)
        a = pos[j] - u[j]
        b = (vel[j] + sig * a) / wd
        tau = starts[j + 1] - starts[j]
        e = math.exp(-sig * tau)
        c, s = math.cos(wd * tau), math.sin(wd * tau)
        pos[j + 1] = u[j] + e * (a * c + b * s)
        vel[j + 1] = e * ((b * wd - sig * a) * c - (a * wd + sig * b) * s)
    seg = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, k - 1)
    sig = xi[seg] * wn[seg]
    wd = wn[seg] * np.sqrt(1.0 - xi[seg] ** 2)
    a = pos[seg] - u[seg]
    b = (vel[seg] + sig * a) / wd
    tau = t - starts[seg]
    x = u[seg] + np.exp(-sig * tau) * (a * np.cos(wd * tau) + b * np.sin(wd * tau))
    return Response(x=np.where(t < starts[0], x0, x), position=pos, velocity=vel)


def piecewise_response(t, *, xi, wn, switch_times, targets, x0=0.0, v0=0.0):
    """Displacement under piecewise-constant targets (see :func:`response_with_states`).

    Parameters
    ----------
    t : array_like
        Times (s).
    xi, wn : float
        Damping ratio and natural frequency (rad/s).
    switch_times : sequence of float
        Times at which the target takes each value of ``targets``; the first is
        the start of the motion (state ``x0``, ``v0`` there).
    targets : sequence of float
        Target after each switch (mm).
    x0, v0 : float
        Displacement (mm) and speed (mm/s) at ``switch_times[0]``.

    Returns
    -------
    ndarray
        Displacement (mm); ``x0`` before the first switch.

    Examples
    --------
    >>> round(float(piecewise_response([10.0], xi=0.3, wn=40, switch_times=[0, 1], targets=[2, 5])[0]), 6)
    5.0
    """
    return response_with_states(t, switch_times=switch_times, targets=targets, wn=wn, xi=xi, x0=x0, v0=v0).x
