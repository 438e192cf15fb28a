r"""Lip gestures, and their displacement ``s`` and speed ``v`` as the model defines them.

A lip region moves as the damped second-order system of the paper (eqs. 4-5)
driven by a piecewise-constant target ``u(t)``:

.. math:: \ddot x + 2\xi\omega_n\dot x + \omega_n^2 x = \omega_n^2 u(t).

Between two target changes the motion is the free response about the new
target, from whatever position and velocity the lip had (docs/model.md#eq-5
generalised to a non-zero initial state):

.. math:: x(t) = x_f + e^{-\xi\omega_n\tau}(A\cos\omega_d\tau + B\sin\omega_d\tau),
          \quad \tau = t - t_k,\ \omega_d = \omega_n\sqrt{1-\xi^2}.

A **gesture** is one target change: opening when the target rises (positive =
opening, the sign convention of :class:`lipcal.synth.animation.Animation`),
closing when it falls. Its displacement is the model's ``s``: the **final value
minus the starting level** (the target after the change minus the one before),
not the peak the data reach, which overshoots by up to 40% when the lip settles
and falls short when fast speech cuts the gesture off (docs/model.md#s-final-value).
Its speed is the model's ``v = s / (T/4)`` (eq. 7), with ``T = 2 pi / omega_d`` of
the fitted response.

How :func:`fit_gestures` finds them
-----------------------------------
1. The series is split into runs at gaps of missing frames (NaN, e.g. low
   tracking confidence) longer than ``max_gap_s``, and in the middle of every
   0.4 s in which the lip holds still (it has settled: pauses between
   utterances); shorter gaps are bridged by the model (their frames simply
   carry no residual).
2. Candidate target changes come from the turning points of the lightly
   smoothed series (alternating minima and maxima that differ by at least
   ``min_amplitude_mm / 2``): a change precedes each movement from one turning
   point to the next.
3. The whole run is fitted at once by least squares (Levenberg-Marquardt with
   an analytic Jacobian: MINPACK's ``lmder``, the algorithm of
   :func:`scipy.optimize.least_squares`'s ``method="lm"``, on LAPACK's Cholesky
   factor of the normal equations): the exact piecewise response, written as a
   superposition of step responses (the system is linear), with the initial
   state, every change time and step, and one ``(wn, xi)`` for the run. The
   starts come from a grid of ``(wn, xi)`` and of leads of the changes over the
   turning points, scored with the steps solved linearly; the eight best starts
   of distinct dynamics are run and the lowest cost wins. A second set of
   changes is then found one at a time at fixed dynamics (matching pursuit: at
   the fit's dynamics and three others, each refitted), and the lowest cost
   with the BIC's penalty wins (a fit from the turning points can settle on
   slow dynamics with huge steps when the lip turns long after or long before
   its target changes). Continuity of
   position and velocity across changes is built in, so a gesture cut off after
   two or three frames still has a final value: the target that the curvature
   of those frames points to. Changes closer than 1.5 frames are merged, steps
   below ``min_amplitude_mm / 4`` dropped, and small changes that do not lower
   the cost by the BIC's ``2 ln n`` residual variances removed; the run is then
   refitted, its dynamics searched again (the refit from where the first fit
   stopped could converge far away), the lowest cost with that penalty winning.
   A weak prior keeps steps within a few times the observed range where the
   frames cannot tell.
4. Each gesture whose window (change to next change) holds at least
   ``local_min_frames`` frames is refitted alone with the five parameters
   ``x_f, A, B, wn, xi`` of the formula above: its own ``wn`` and ``xi``
   (``dynamics="local"``). Shorter ones keep the run's
   (``dynamics="shared"``): three or four frames cannot determine five numbers.
5. Frames where the lips touch (``contact``) are censored, not fitted: the
   visible lip stops at contact while the dynamics press on, so there the model
   may lie below the observation but not above it.

Rejected gestures (kept with their reasons in :attr:`GestureFit.rejected`):
``"too small"`` (``|s| < min_amplitude_mm``; default 0.5 mm, about 1.4 px at
a typical 0.36 mm/px, the size of tracking noise), ``"too short"`` (fewer
than ``min_frames`` observed frames between the change and the next one),
``"poor fit"`` (the gesture's residual is over four times the run's and over
0.1 mm), ``"undetermined"`` (the standard error of ``s`` from the fit's
covariance is over 25% of ``s``: the frames do not fix the step; frames in
contact count there with the information of a censored observation, which is
most of a frame's where the model meets the observed lip and falls off below).

Examples
--------
>>> import numpy as np
>>> from lipcal.model import viscoelastic as ve
>>> from lipcal.gestures import fit_gestures
>>> t = np.arange(0, 2.0, 1 / 60)
>>> x = (6.0 * ve.step_response(t - 0.3, xi=0.35, wn=30.0)      # open by 6 mm at 0.3 s
...      - 6.0 * ve.step_response(t - 1.1, xi=0.35, wn=30.0))   # close again at 1.1 s
>>> fit = fit_gestures(t, x, region="lower_lip")
>>> [(g.kind, round(g.onset, 3), round(g.s, 3)) for g in fit.gestures]
[('opening', 0.3, 6.0), ('closing', 1.1, -6.0)]
>>> g = fit.gestures[0]
>>> round(g.wn, 2), round(g.xi, 3), round(g.v, 1)    # v = s / (T/4)
(30.0, 0.35, 107.3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .blas import one_blas_thread
from .checks import positive_number
from .errors import NotEnoughDataError, ParameterError
from .model import viscoelastic as ve
from .model.response import piecewise_response, response_with_states

__all__ = [
    "Gesture",
    "RejectedGesture",
    "REJECTION_REASONS",
    "GestureFit",
    "fit_gestures",
    "fit_lips",
    "find_gestures",
    "assign_utterances",
]

_MOVED_TO_SCALE = ("DEFAULT_MOUTH_WIDTH_MM", "Scale", "pixel_scale", "px_to_mm", "rest_width_px")


def __getattr__(name):
    """The pixel scale's names, which lived here, for one release (:mod:`lipcal.scale`)."""
    if name in _MOVED_TO_SCALE:
        import warnings

        from . import scale

        warnings.warn(f"lipcal.gestures.{name} moved to lipcal.scale.{name}; the old name goes in the next release",
                      DeprecationWarning, stacklevel=2)
        return getattr(scale, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_WN_BOUNDS = (3.0, 400.0)  # rad/s: from a 2 s to a 16 ms period
_N_STARTS = 8  # local fits from this many starts of distinct (wn, xi)
_SHORT_NFEV = 400  # evaluations of each start's run (to a loose tolerance; the best is then polished)
_MAX_REL_SD = 0.25  # a step known no better than this (relative standard error) is "undetermined"
_MAX_SEEDS = 4  # a run is also refitted seeded with up to this many other runs' dynamics
_REST_S = 0.4  # a lip still for this long (s) has settled: runs are split there
_PRIOR_NOISE_MM = 0.05  # scale of the weak prior on step sizes (see _RunProblem.ridge)
# dynamics (wn rad/s, xi) at which changes are also searched for one at a time (_greedy_refits)
_GREEDY_DYNAMICS = ((24.0, 0.4), (65.0, 0.15), (100.0, 0.4))


# ---------------------------------------------------------------- results
@dataclass(frozen=True)
class Gesture:
    """One opening or closing gesture of one lip region.

    Attributes
    ----------
    region : str
    kind : str
        ``"opening"`` (the target rises) or ``"closing"``.
    onset : float
        Fitted time of the target change (s).
    peak : float
        Time of the fitted response's extremum before the next change (s).
    offset : float
        Time of the next change, or the end of the observed run (s).
    s : float
        Final value minus starting level (mm), signed: > 0 opening, < 0 closing.
    v : float
        ``s / (T/4)`` (mm/s, eq. 7), signed like ``s``.
    wn, xi : float
        Natural frequency (rad/s) and damping ratio of the response.
    rmse : float
        Root-mean-square residual of the gesture's frames (mm).
    n_frames : int
        Observed (finite) frames between onset and offset.
    utterance : int
        Index of the utterance it belongs to (-1: none; see :func:`assign_utterances`).
    start_level, final : float
        Target before and after the change (mm); ``s = final - start_level``.
    dynamics : str
        ``"local"`` (``wn``, ``xi`` fitted to this gesture alone) or ``"shared"`` (the run's).
    cut_off : bool
        True when the next change came before the response first reached its
        final value (the exact rise time ``(pi - arccos xi) / wd``).
    s_sd : float
        Standard error of ``s`` from the fit's covariance (mm).
    """

    region: str
    kind: str
    onset: float
    peak: float
    offset: float
    s: float
    v: float
    wn: float
    xi: float
    rmse: float
    n_frames: int
    utterance: int = -1
    start_level: float = 0.0
    final: float = 0.0
    dynamics: str = "shared"
    cut_off: bool = False
    s_sd: float = 0.0

    def to_dict(self):
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


REJECTION_REASONS = {
    "too small": ("its step |s| is below min_amplitude_mm (0.5 mm by default, about 1.4 px at a typical "
                  "0.36 mm/px): the size of tracking noise, not a movement"),
    "too short": ("fewer than min_frames observed frames (2 by default) lie between its change and the next: "
                  "nothing to fit the response to"),
    "poor fit": ("the residual of its frames is over four times the run's and over 0.1 mm: the step-response "
                 "model does not describe this movement (a tracking glitch, a swallow, a smile)"),
    "undetermined": ("the standard error of s from the fit is over 25% of s: the frames do not fix the step, "
                     "usually because the next change cuts the gesture off after a frame or two, or lip contact "
                     "hides most of it (frequent at fast rates and 30 fps)"),
}
"""Each reason a candidate gesture is rejected for, explained in words (:class:`RejectedGesture`)."""


@dataclass(frozen=True)
class RejectedGesture:
    """A candidate gesture that was not kept, and why.

    ``reason`` is ``"too small"``, ``"too short"``, ``"poor fit"`` or ``"undetermined"``
    (explained in :data:`REJECTION_REASONS`).
    """

    region: str
    kind: str
    onset: float
    offset: float
    s: float
    n_frames: int
    reason: str


@dataclass(frozen=True)
class GestureFit:
    """What :func:`fit_gestures` found in one region's series.

    Attributes
    ----------
    region : str
    gestures : tuple of Gesture
        The accepted gestures, in time order.
    rejected : tuple of RejectedGesture
    wn, xi : ndarray
        The shared ``(wn, xi)`` of each run.
    wn_sd, xi_sd : ndarray
        Their standard errors (0 where held fixed; large where the frames cannot
        tell them apart, see :func:`fit_gestures`).
    runs : tuple of (float, float)
        Start and end time of each run of observed frames.
    changes : ndarray
        Every target change of the fitted model (s), accepted or not: pass it as
        ``changes`` to fit another region of the same recording.
    rmse : float
        Residual of the whole fit (mm): an estimate of the tracking noise.
    n_frames : int
        Observed frames used.
    states : tuple of (float, float, float)
        Per run, the fitted target, displacement (mm) and speed (mm/s) at its start:
        with the changes' steps they make the fitted response (:meth:`response`).
    """

    region: str
    gestures: tuple
    rejected: tuple
    wn: np.ndarray
    xi: np.ndarray
    wn_sd: np.ndarray
    xi_sd: np.ndarray
    runs: tuple
    changes: np.ndarray
    rmse: float
    n_frames: int
    states: tuple = ()

    def response(self, t):
        """The fitted model at times ``t`` (mm): each run's piecewise step response, NaN outside the runs.

        The response of every target change, accepted or rejected, with the run's
        shared ``(wn, xi)`` from the run's fitted start: the curve the gestures'
        steps were read from (a gesture's "local" dynamics are its own refit).

        Examples
        --------
        >>> import numpy as np
        >>> from lipcal.model import viscoelastic as ve
        >>> t = np.arange(0, 2.0, 1 / 60)
        >>> x = 6.0 * (ve.step_response(t - 0.3, xi=0.35, wn=30.0) - ve.step_response(t - 1.1, xi=0.35, wn=30.0))
        >>> fit = fit_gestures(t, x, region="lower_lip")
        >>> bool(np.nanmax(np.abs(fit.response(t) - x)) < 0.01)
        True
        """
        t = np.asarray(t, dtype=float)
        out = np.full(t.shape, np.nan)
        if len(self.states) != len(self.runs):
            return out
        changes = sorted([(g.onset, g.s) for g in (*self.gestures, *self.rejected)])
        onsets = np.array([c for c, _ in changes])
        steps = np.array([d for _, d in changes])
        # a change belongs to the run it lies in (a run's first change may lie up to half a
        # frame before its first frame): runs are cut at the midpoints between them
        ends = [run[1] for run in self.runs]
        cuts = [-np.inf] + [0.5 * (a[1] + b[0]) for a, b in zip(self.runs, self.runs[1:])] + [np.inf]
        for i, ((t0, t1), wn, xi, (u0, x0, v0)) in enumerate(zip(self.runs, self.wn, self.xi, self.states)):
            mine = (onsets > cuts[i]) & (onsets <= cuts[i + 1]) if onsets.size else np.zeros(0, bool)
            sel = (t >= t0) & (t <= ends[i])
            if not sel.any():
                continue
            levels = np.r_[u0, u0 + np.cumsum(steps[mine])]
            out[sel] = piecewise_response(t[sel], switch_times=np.r_[t0, onsets[mine]], targets=levels,
                                          wn=float(wn), xi=float(xi), x0=x0, v0=v0)
        return out

    def reasons(self):
        """Counts of the rejection reasons, e.g. ``{"too small": 3}``."""
        out = {}
        for r in self.rejected:
            out[r.reason] = out.get(r.reason, 0) + 1
        return out


# ------------------------------------------------------------ the model
def _residuals(model, x, contact):
    r = model - x
    if contact is not None:
        r = np.where(contact, np.maximum(r, 0.0), r)
    return r


# ---------------------------------------------------------- segmentation
def _turning_points(x, h):
    """Indices of alternating minima and maxima of ``x`` whose successive values differ by >= ``h``."""
    lo = hi = 0
    direction, ext, idx = 0, 0, []
    for i in range(1, x.size):
        if direction == 0:  # before the first move of h: track the lowest and highest so far
            if x[i] < x[lo]:
                lo = i
            if x[i] > x[hi]:
                hi = i
            if x[i] - x[lo] >= h:
                idx, direction, ext = [lo], 1, i
            elif x[hi] - x[i] >= h:
                idx, direction, ext = [hi], -1, i
        elif direction == 1:
            if x[i] > x[ext]:
                ext = i
            elif x[ext] - x[i] >= h:
                idx.append(ext)
                direction, ext = -1, i
        else:
            if x[i] < x[ext]:
                ext = i
            elif x[i] - x[ext] >= h:
                idx.append(ext)
                direction, ext = 1, i
    if direction != 0:
        idx.append(ext)
    return idx


def _initial_changes(tt, xs, h):
    """Initial change times and targets from the turning points of the smoothed run.

    The first movement starts from rest: its change is put a frame before it has
    covered 10% of the way. Later changes come before the turning point (the lip
    still moves the old way for a moment after the target has changed): half a
    frame before it.
    """
    tp = _turning_points(xs, h)
    changes, targets = [], []
    dt = float(np.median(np.diff(tt))) if tt.size > 1 else 0.0
    for j in range(len(tp) - 1):
        a, b = tp[j], tp[j + 1]
        if j == 0:
            frac = (xs[a:b + 1] - xs[a]) / (xs[b] - xs[a])
            k = a + int(np.argmax(frac >= 0.1))
            tc = tt[max(k - 1, 0)]
        else:
            tc = tt[a] - 0.5 * dt
        changes.append(max(tc, tt[0] + 1e-3))
        targets.append(xs[b])
    return changes, targets


# --------------------------------------------------------------- fitting
class _Offsets:
    """The frames' times after the run's start and after each change: what :func:`_basis` needs of them.

    A change's step response is evaluated only where its time is >= 0 (about half of
    the columns' frames); the mask and those times depend on the change times alone,
    so one set serves every ``(wn, xi)`` at the same changes (the grid of dynamics).
    """

    def __init__(self, t, t0, changes):
        self.n = t.size
        self.tau0 = t - t0
        self.changes = np.asarray(changes, float).ravel()
        tau = t[:, None] - self.changes[None, :]
        self.on = tau >= 0
        self.tp = tau[self.on]


class _Responses:
    """The unit-step responses of :func:`_basis` at one ``(wn, xi)``, and their derivatives.

    ``step(tau) = 1 - exp(-sigma tau) (cos wd tau + xi / r sin wd tau)`` with
    ``r = sqrt(1 - xi^2)``, ``sigma = xi wn``, ``wd = wn r``; the free response to a unit
    initial velocity ``h(tau) = exp(-sigma tau) sin(wd tau) / wd``. Derivatives
    (docs/design/gesture-fit.md#speed): in the change time, minus the impulse response
    ``g = wn / r exp(-sigma tau) sin(wd tau)``; in ``log wn``, ``tau g`` (a step
    response is a function of ``wn tau``) and ``-h + tau exp(-sigma tau) (cos - xi / r
    sin)``; in ``xi``, ``exp(-sigma tau) (wn tau cos - sin / r) / r^2`` and
    ``exp(-sigma tau) (xi sin / (wn r^3) - tau sin / r - xi tau cos / r^2)``.
    """

    def __init__(self, off, wn, xi):
        self.off, self.wn, self.xi = off, wn, xi
        r = math.sqrt(1.0 - xi * xi)
        self.r, self.sig, self.wd = r, xi * wn, wn * r
        k = xi / r
        self.parts0 = self._parts(off.tau0)
        self.parts = self._parts(off.tp)
        e, c, sn = self.parts0
        self.h0 = e * sn / self.wd
        self.step0 = 1.0 - e * (c + k * sn)

    def _parts(self, tau):
        arg = self.wd * tau
        return np.exp(-self.sig * tau), np.cos(arg), np.sin(arg)

    def basis(self):
        off = self.off
        K = off.changes.size
        Phi = np.empty((off.n, 3 + K))
        Phi[:, 0] = self.step0
        Phi[:, 1] = 1.0 - self.step0
        Phi[:, 2] = self.h0
        if K:
            e, c, sn = self.parts
            cols = Phi[:, 3:]
            cols[:] = 0.0
            cols[off.on] = 1.0 - e * (c + (self.xi / self.r) * sn)
        return Phi

    def impulse(self):
        """``g`` of the change columns' frames (those with tau >= 0, in the order of ``off.tp``)."""
        e, _, sn = self.parts
        return (self.wn / self.r) * e * sn

    def dynamics_jacobian(self, beta, want_wn, want_xi):
        """Derivatives of ``basis() @ beta`` in ``log wn`` and ``xi`` (the columns asked for)."""
        off, wn, xi, r = self.off, self.wn, self.xi, self.r
        k = xi / r
        e0, c0, s0 = self.parts0
        tau0 = off.tau0
        e, c, sn = self.parts
        tp = off.tp
        w0 = beta[0] - beta[1]
        out = []
        K = off.changes.size
        if want_wn:
            g0 = (wn / r) * e0 * s0
            d = w0 * tau0 * g0 + beta[2] * (-self.h0 + tau0 * e0 * (c0 - k * s0))
            if K:
                M = np.zeros((off.n, K))
                M[off.on] = tp * ((wn / r) * e * sn)
                d = d + M @ beta[3:]
            out.append(d)
        if want_xi:
            d = (w0 * e0 * (wn * tau0 * c0 - s0 / r) / (r * r)
                 + beta[2] * e0 * (xi * s0 / (wn * r ** 3) - tau0 * s0 / r - xi * tau0 * c0 / (r * r)))
            if K:
                M = np.zeros((off.n, K))
                M[off.on] = e * (wn * tp * c - sn / r) / (r * r)
                d = d + M @ beta[3:]
            out.append(d)
        return out


def _basis(t, t0, changes, wn, xi, offsets=None):
    """Superposition basis of the piecewise response (the system is linear).

    ``x(t) = u0 * step(t - t0) + x0 * (1 - step(t - t0)) + v0 * h(t - t0)
    + sum_k d_k * step(t - c_k)``, with ``step`` the unit-step response (eq. 5),
    ``h`` the free response to a unit initial velocity and ``d_k`` the step of the
    target at change ``c_k``. Columns: ``[u0, x0, v0, d_1 .. d_K]``.

    ``offsets`` (:class:`_Offsets` of ``t``, ``t0``, ``changes``) saves recomputing them.
    """
    off = _Offsets(t, t0, changes) if offsets is None else offsets
    return _Responses(off, wn, xi).basis()


def _spd_solve(A, b):
    """``A^-1 b`` for a symmetric positive semi-definite ``A`` (a normal matrix): Cholesky of ``A``
    scaled to a unit diagonal; None where that fails (singular to round-off)."""
    from scipy.linalg.lapack import dpotrf, dpotrs

    d = np.sqrt(np.diagonal(A))
    d = np.where(d > 0, d, 1.0)
    L, info = dpotrf(A / np.outer(d, d), lower=1, clean=1, overwrite_a=1)
    if info != 0:
        return None
    return dpotrs(L, b / d, lower=1)[0] / d


def _solve_linear(Phi, x, contact, ridge):
    """Least-squares amplitudes, with censored (contact) frames active only where the model rises above them.

    ``ridge`` (per column) adds rows ``ridge * beta``: a weak prior that keeps the
    steps within a few times the observed range where the frames cannot tell.
    Returns the amplitudes and the residuals (frames, then prior rows). Solved by
    the normal equations (the amplitudes only start the nonlinear fit, and the cost
    is second-order in their error); by ``lstsq`` where those are singular.
    """
    active = np.ones(x.size, bool) if contact is None else ~contact
    p = ridge.size
    diag = np.arange(p)
    r2 = ridge * ridge
    beta = np.zeros(Phi.shape[1])
    m = None
    for _ in range(8):
        Pa = Phi[active]
        A = Pa.T @ Pa
        A[diag, diag] += r2
        beta = _spd_solve(A, Pa.T @ x[active])
        if beta is None:
            beta = np.linalg.lstsq(np.vstack([Pa, np.diag(ridge)]), np.r_[x[active], np.zeros(p)], rcond=None)[0]
        m = Phi @ beta
        if contact is None:
            break
        new = ~contact | (m > x)
        if np.array_equal(new, active):
            break
        active = new
    return beta, np.r_[_residuals(m, x, contact), ridge * beta]


class _RunProblem:
    """Variable projection: nonlinear (wn, xi, change times), linear amplitudes solved inside."""

    def __init__(self, t, x, contact, t0):
        self.t, self.x, self.contact, self.t0 = t, x, contact, t0
        self.range = float(np.ptp(x)) + 0.1
        self._ridge = {}

    def ridge(self, K):
        """Prior rows: a step of three times the observed range costs one frame at 0.05 mm of noise."""
        if K not in self._ridge:
            self._ridge[K] = np.r_[0.0, 0.0, 0.0, np.full(K, _PRIOR_NOISE_MM / (3.0 * self.range))]
        return self._ridge[K]

    def offsets(self, changes):
        return _Offsets(self.t, self.t0, changes)

    def residual(self, wn, xi, changes, offsets=None):
        return _solve_linear(_basis(self.t, self.t0, changes, wn, xi, offsets=offsets), self.x, self.contact,
                             self.ridge(len(changes)))

    def cost(self, wn, xi, changes, offsets=None):
        r = self.residual(wn, xi, changes, offsets)[1]
        return float(r @ r)


class _LMResult:
    """What :func:`_levenberg_marquardt` found: ``x``, ``fun`` there, ``cost = fun @ fun / 2``, counts, ``status``."""

    __slots__ = ("x", "fun", "cost", "nfev", "njev", "status")

    def __init__(self, x, fun, nfev, njev, status):
        self.x, self.fun, self.nfev, self.njev, self.status = x, fun, nfev, njev, status
        self.cost = 0.5 * float(fun @ fun)


def _gauss_newton(As, gs, nonzero):
    """The Gauss-Newton step of the scaled normal equations and what :func:`_lm_parameter` needs of it:
    ``(y, ||y||, w.w)`` with ``w = L^-1 y / ||y||`` (``L`` the Cholesky factor of ``As``; None where
    a column is all zero), or None where ``As`` is singular to round-off.

    A column of zeros (as a change time whose frames are all censored gives) has a zero
    Gauss-Newton step, as MINPACK's pivoted QR gives it.
    """
    from scipy.linalg.lapack import dpotrf, dpotrs, dtrtrs

    full_rank = bool(nonzero.all())
    Anz = As if full_rank else As[np.ix_(nonzero, nonzero)]
    L, info = dpotrf(Anz, lower=1, clean=1, overwrite_a=0)
    if info != 0:
        return None
    y = np.zeros(gs.size)
    with np.errstate(over="ignore", invalid="ignore"):
        y[nonzero] = dpotrs(L, gs[nonzero], lower=1)[0]
        dxnorm = math.sqrt(float(y @ y))
    if not math.isfinite(dxnorm):  # a factor singular to round-off in all but name
        return None
    ww = None
    if full_rank and dxnorm > 0:
        w = dtrtrs(L, y / dxnorm, lower=1)[0]
        with np.errstate(over="ignore", invalid="ignore"):
            ww = float(w @ w)
        if not (math.isfinite(ww) and ww > 0):
            ww = None
    return y, dxnorm, ww


def _lm_parameter(As, gs, delta, par, gn):
    """MINPACK's ``lmpar`` in the scaled variables: ``par`` and the step ``y = (As + par I)^-1 gs``
    with ``||y||`` within 10% of ``delta`` (or ``par = 0`` and the Gauss-Newton step inside it).

    ``As`` is the scaled normal matrix ``D^-1 J^T J D^-1``, ``gs = D^-1 J^T f``, ``gn``
    their :func:`_gauss_newton` (the same for every trial step of one iteration).
    """
    from scipy.linalg.lapack import dpotrf, dpotrs, dtrtrs

    dwarf = np.finfo(float).tiny
    n = gs.size
    fp = math.inf
    parl = 0.0
    if gn is not None:
        y, dxnorm, ww = gn
        fp = dxnorm - delta
        if fp <= 0.1 * delta:
            return 0.0, y
        if ww is not None:
            parl = fp / delta / ww
    else:  # singular to round-off: no Gauss-Newton step, no lower bound
        dxnorm = math.inf
    gnorm = math.sqrt(float(gs @ gs))
    paru = gnorm / delta
    if paru == 0:
        paru = dwarf / min(delta, 0.1)
    par = min(max(par, parl), paru)
    if par == 0:
        par = gnorm / dxnorm
    for it in range(1, 11):
        if par == 0:
            par = max(dwarf, 0.001 * paru)
        M = As.copy()
        M.flat[::n + 1] += par
        L, info = dpotrf(M, lower=1, clean=1, overwrite_a=1)
        while info != 0:  # positive definite but for round-off: a little more damping
            par = max(2.0 * par, np.finfo(float).eps * float(np.abs(As).max()))
            M = As.copy()
            M.flat[::n + 1] += par
            L, info = dpotrf(M, lower=1, clean=1, overwrite_a=1)
        y = dpotrs(L, gs, lower=1)[0]
        dxnorm = math.sqrt(float(y @ y))
        temp, fp = fp, dxnorm - delta
        if abs(fp) <= 0.1 * delta or (parl == 0 and fp <= temp and temp < 0) or it == 10 or dxnorm == 0:
            break
        w = dtrtrs(L, y / dxnorm, lower=1)[0]
        with np.errstate(over="ignore"):
            ww = float(w @ w)
        parc = fp / delta / ww if ww > 0 else 0.0
        if fp > 0:
            parl = max(parl, par)
        elif fp < 0:
            paru = min(paru, par)
        par = max(parl, par + parc)
    return par, y


def _levenberg_marquardt(fun, jac, x0, *, ftol=1e-8, xtol=1e-8, gtol=1e-8, max_nfev=400, factor=100.0):
    """Least squares by MINPACK's ``lmder`` (More 1978), the algorithm of scipy's ``method="lm"``.

    The same trust region, damping parameter, scaling (``x_scale="jac"``: the
    Jacobian's largest column norms so far), step-bound ``factor`` and stopping
    tests (``ftol``, ``xtol``, ``gtol``, ``max_nfev`` evaluations of ``fun``), on
    LAPACK's Cholesky factor of the scaled normal equations instead of MINPACK's
    unblocked pivoted QR of the Jacobian, at a tenth of its cost for the gesture
    fits' Jacobians (300 x 100). The steps agree with MINPACK's to round-off
    amplified by the Jacobian's condition, so where the cost is flat (below
    contact) the fit may stop elsewhere, as with another BLAS kernel
    (docs/design/gesture-fit.md#speed).
    """
    eps = np.finfo(float).eps
    x = np.array(x0, dtype=float)
    f = fun(x)
    nfev, njev = 1, 0
    fnorm = math.sqrt(float(f @ f))
    par, delta, xnorm, diag = 0.0, 0.0, 0.0, None
    first = True
    while True:
        J = jac(x)
        njev += 1
        acnorm = np.sqrt(np.einsum("ij,ij->j", J, J))
        if diag is None:
            diag = np.where(acnorm == 0, 1.0, acnorm)
            xnorm = math.sqrt(float((diag * x) @ (diag * x)))
            delta = factor * xnorm if xnorm else factor
        g = J.T @ f
        nonzero = acnorm != 0
        gnorm = 0.0
        if fnorm != 0 and nonzero.any():
            gnorm = float(np.max(np.abs(g[nonzero]) / acnorm[nonzero])) / fnorm
        if gnorm <= gtol:
            return _LMResult(x, f, nfev, njev, 4)
        diag = np.maximum(diag, acnorm)
        As = (J.T @ J) / np.outer(diag, diag)
        gs = g / diag
        gn = _gauss_newton(As, gs, nonzero)
        while True:
            par, y = _lm_parameter(As, gs, delta, par, gn)
            p = -y / diag
            pnorm = math.sqrt(float(y @ y))
            if first:
                delta = min(delta, pnorm)
            x_new = x + p
            f_new = fun(x_new)
            nfev += 1
            fnorm1 = math.sqrt(float(f_new @ f_new))
            actred = 1.0 - (fnorm1 / fnorm) ** 2 if 0.1 * fnorm1 < fnorm else -1.0
            jp = J @ p
            temp1 = math.sqrt(float(jp @ jp)) / fnorm
            temp2 = math.sqrt(par) * pnorm / fnorm
            prered = temp1 ** 2 + temp2 ** 2 / 0.5
            dirder = -(temp1 ** 2 + temp2 ** 2)
            ratio = actred / prered if prered != 0 else 0.0
            if ratio <= 0.25:
                temp = 0.5 if actred >= 0 else 0.5 * dirder / (dirder + 0.5 * actred)
                if 0.1 * fnorm1 >= fnorm or temp < 0.1:
                    temp = 0.1
                delta = temp * min(delta, pnorm / 0.1)
                par = par / temp
            elif par == 0 or ratio >= 0.75:
                delta = pnorm / 0.5
                par = 0.5 * par
            if ratio >= 1e-4:
                x, f, fnorm = x_new, f_new, fnorm1
                xnorm = math.sqrt(float((diag * x) @ (diag * x)))
                first = False
            small_f = abs(actred) <= ftol and prered <= ftol and 0.5 * ratio <= 1
            if small_f or delta <= xtol * xnorm:
                return _LMResult(x, f, nfev, njev, 1 if small_f else 2)
            if nfev >= max_nfev:
                return _LMResult(x, f, nfev, njev, 0)
            if (abs(actred) <= eps and prered <= eps and 0.5 * ratio <= 1) or delta <= eps * xnorm or gnorm <= eps:
                return _LMResult(x, f, nfev, njev, 3)
            if ratio >= 1e-4:
                break


def _greedy_changes(prob, wn, xi, *, t_hi, dt, min_amp):
    """Change times found one at a time at fixed dynamics ``(wn, xi)`` (orthogonal matching pursuit).

    The candidates are the step responses of changes every half frame. Each round
    adds the candidate most correlated with the residual and re-solves all the steps
    (:func:`_solve_linear`: frames in contact count only where the model rises above
    them), up to a change every three frames; the number kept is the one of least BIC
    (two parameters a change, the residual variance unknown but at least
    :data:`_PRIOR_NOISE_MM` squared). Picks within a frame of each other with steps of
    one sign are one change (at their step-weighted time); steps below ``min_amp / 4``
    are dropped.

    Unlike the turning points, this places a change where the motion's curvature says
    the target moved: after an overshoot has settled onto a plateau, say, or a whole
    rise time before the turning point of a stiff lip at a fast rate
    (docs/design/gesture-fit.md#changes-found-at-the-dynamics).
    """
    n = prob.t.size
    grid = np.arange(prob.t0 + 0.25 * dt, t_hi - 0.25 * dt, 0.5 * dt)
    if n < 8 or grid.size == 0:
        return np.zeros(0)
    Phi = _basis(prob.t, prob.t0, grid, wn, xi)
    C = Phi[:, 3:]
    norms = np.linalg.norm(C, axis=0)
    usable = norms > 1e-6 * max(float(norms.max()), 1e-300)
    norms = np.where(usable, norms, 1.0)
    chosen = []
    beta, r = _solve_linear(Phi[:, :3], prob.x, prob.contact, prob.ridge(0))
    path = [(float(r[:n] @ r[:n]), beta)]
    # BIC over the path (residual variance unknown, at least _PRIOR_NOISE_MM squared): generous,
    # the candidates' refits are judged more strictly (_greedy_refits)
    floor = n * _PRIOR_NOISE_MM ** 2
    bic = [n * math.log((path[0][0] + floor) / n)]
    per_change = 2.0 * math.log(n)
    while len(chosen) < n // 3:
        score = np.abs(C.T @ r[:n]) / norms
        score[~usable] = 0.0
        score[chosen] = 0.0
        j = int(np.argmax(score))
        if score[j] <= 0.0:
            break
        chosen.append(j)
        beta, r = _solve_linear(Phi[:, np.r_[0, 1, 2, 3 + np.array(chosen)]], prob.x, prob.contact,
                                prob.ridge(len(chosen)))
        path.append((float(r[:n] @ r[:n]), beta))
        bic.append(n * math.log((path[-1][0] + floor) / n) + len(chosen) * per_change)
    k_best = int(np.argmin(bic))
    if k_best == 0:
        return np.zeros(0)
    chosen, steps = np.array(chosen[:k_best]), path[k_best][1][3:]
    order = np.argsort(chosen)
    times, steps = grid[chosen[order]], steps[order]
    out_t, out_s = [], []
    for ti, si in zip(times, steps):
        if out_t and ti - out_t[-1][-1] <= 1.01 * dt and si * out_s[-1][-1] > 0:
            out_t[-1].append(ti)
            out_s[-1].append(si)
        else:
            out_t.append([ti])
            out_s.append([si])
    merged = [(float(np.average(ts, weights=np.abs(ss) + 1e-12)), float(np.sum(ss))) for ts, ss in zip(out_t, out_s)]
    return np.array([ti for ti, si in merged if abs(si) >= 0.25 * min_amp])


def _fit_run(prob, changes, wn0, xi0, *, fix_wn, fix_xi, t_lo, t_hi, start=None, fix_changes=False, seed=None):
    """Fit (wn, xi, change times, amplitudes) of one run; returns (wn, xi, changes, beta, r, cov).

    Without ``start`` the dynamics are searched for: a grid of ``(wn, xi)`` and of
    leads of the changes over the turning points is scored by the projected cost
    (amplitudes solved linearly); short Levenberg-Marquardt runs start from the
    best grid points of distinct dynamics, and the lowest-cost one is run on to
    convergence. With ``seed = (wn, xi)`` the grid holds only those dynamics (the
    leads are still searched). With ``start = (wn, xi)`` (a refit) only the last
    step is done, from ``changes`` as they are.
    """
    changes = np.asarray(changes, float)
    K = changes.size
    full = _FullProblem(prob, K, wn0=wn0, xi0=xi0, fix_wn=fix_wn, fix_xi=fix_xi,
                        fixed_changes=changes if fix_changes else None)
    if start is None:
        wn_grid = [wn0] if fix_wn else [seed[0]] if seed else [8.0, 14.0, 24.0, 40.0, 65.0, 100.0]
        xi_grid = [xi0] if fix_xi else [seed[1]] if seed else [0.12, 0.25, 0.4, 0.6, 0.8]
        # The target changes before the turning point, by up to half a period of the
        # response (the lip moves on until its momentum is spent): try leads of up to
        # 80% of the typical spacing of the turning points.
        spacing = float(np.median(np.diff(changes))) if K > 1 else 0.1
        starts = []
        for lead in [0.0] if fix_changes else spacing * np.array([0.0, 0.2, 0.4, 0.6, 0.8]):
            c = np.clip(changes - lead, t_lo + 1e-4, t_hi - 1e-4)
            off = prob.offsets(c)
            for wn in wn_grid:
                for xi in xi_grid:
                    starts.append((prob.cost(wn, xi, c, off), wn, xi, c))
        starts.sort(key=lambda s: s[0])
        best, tried = None, []
        for _, wn, xi, c in starts:
            if len(tried) == _N_STARTS:
                break
            if any(abs(math.log(wn / w)) < 0.1 and abs(xi - z) < 0.05 for w, z in tried):
                continue
            tried.append((wn, xi))
            beta, _ = prob.residual(wn, xi, c)
            res = _levenberg_marquardt(full.fun, full.jac, full.pack(wn, xi, c, beta), max_nfev=_SHORT_NFEV,
                                       ftol=1e-5, xtol=1e-5)
            if best is None or res.cost < best.cost:
                best = res
        q0 = best.x
    else:
        wn, xi = start
        beta, _ = prob.residual(wn, xi, changes)
        q0 = full.pack(wn, xi, changes, beta)
    res = _levenberg_marquardt(full.fun, full.jac, q0, max_nfev=400)
    wn, xi, ch, beta = full.unpack(res.x)
    r, _ = full.evaluate(res.x)
    return wn, xi, ch, beta, r[:prob.t.size], full.covariance(res.x)


class _FullProblem:
    """All parameters ``[log wn, z, changes, u0, x0, v0, steps]`` with an analytic Jacobian.

    ``xi`` is a logistic function of ``z`` inside ``XI_BOUNDS`` (unconstrained
    Levenberg-Marquardt); ``wn`` or ``xi`` held fixed are left out. The model is
    linear in the amplitudes (columns of :func:`_basis`); the derivative in a
    change time is minus its step times the impulse response
    ``(wn / sqrt(1 - xi^2)) exp(-xi wn tau) sin(wd tau)``; in ``log wn`` and ``xi``
    it is in closed form too (:class:`_Responses`).
    """

    def __init__(self, prob, K, *, wn0, xi0, fix_wn, fix_xi, fixed_changes=None):
        self.prob, self.K = prob, K
        self.wn0, self.xi0 = wn0, xi0
        self.fix_wn, self.fix_xi = fix_wn, fix_xi
        self.fixed_changes = None if fixed_changes is None else np.asarray(fixed_changes, float)
        self.n_dyn = int(not fix_wn) + int(not fix_xi)
        self.n_c = 0 if fixed_changes is not None else K
        self.ridge = prob.ridge(K)
        self._key, self._val = None, None

    def pack(self, wn, xi, c, beta):
        lo, hi = ve.XI_BOUNDS
        u = min(max((xi - lo) / (hi - lo), 1e-6), 1 - 1e-6)
        dyn = ([] if self.fix_wn else [math.log(wn)]) + ([] if self.fix_xi else [math.log(u / (1 - u))])
        return np.r_[dyn, [] if self.fixed_changes is not None else c, beta]

    def unpack(self, q):
        i = 0
        wn, xi = self.wn0, self.xi0
        if not self.fix_wn:
            wn = math.exp(q[i])
            i += 1
        if not self.fix_xi:
            lo, hi = ve.XI_BOUNDS
            xi = lo + (hi - lo) / (1.0 + math.exp(-min(max(q[i], -50.0), 50.0)))
            i += 1
        if self.fixed_changes is not None:
            return wn, xi, self.fixed_changes, q[i:]
        K = self.K
        return wn, xi, q[i:i + K], q[i + K:]

    def _model(self, q):
        """The responses and the model at ``q`` (kept for the last ``q``: the Jacobian follows the residuals)."""
        key = q.tobytes()
        if key != self._key:
            prob = self.prob
            wn, xi, c, beta = self.unpack(q)
            resp = _Responses(prob.offsets(c), wn, xi)
            Phi = resp.basis()
            m = Phi @ beta
            r = m - prob.x
            dead = None if prob.contact is None else prob.contact & (r < 0)
            self._key = key
            self._val = dict(wn=wn, xi=xi, beta=beta, resp=resp, Phi=Phi, r=r, dead=dead, fun=None, jac=None)
        return self._val

    def _residuals(self, ev, censor=True):
        r = ev["r"]
        if censor and ev["dead"] is not None:
            r = np.where(ev["dead"], 0.0, r)
        return np.r_[r, self.ridge * ev["beta"]]

    def _jacobian(self, q, ev, censor=True):
        prob, K, nd = self.prob, self.K, self.n_dyn
        xi, beta, resp, dead = ev["xi"], ev["beta"], ev["resp"], ev["dead"]
        n = prob.t.size
        J = np.zeros((n + K + 3, q.size))
        cols = resp.dynamics_jacobian(beta, not self.fix_wn, not self.fix_xi)
        if not self.fix_xi:  # from xi to the logistic z
            lo, hi = ve.XI_BOUNDS
            cols[-1] = cols[-1] * ((xi - lo) * (hi - xi) / (hi - lo))
        for i, col in enumerate(cols):
            J[:n, i] = col
        nc = self.n_c
        if nc:
            g = J[:n, nd:nd + K]
            g[resp.off.on] = resp.impulse()
            g *= -beta[3:][None, :]
        J[:n, nd + nc:] = ev["Phi"]
        if censor and dead is not None:
            J[:n][dead] = 0.0
        J[n:, nd + nc:] = np.diag(self.ridge)
        return J

    def evaluate(self, q):
        """Residuals and Jacobian at ``q``, as the fit sees them (censored frames zeroed)."""
        return self.fun(q), self.jac(q)

    def _evaluate(self, q, censor=True):
        """Residuals, Jacobian and the censored frames (contact, model below): those rows
        zeroed with ``censor``, as the fit sees them; as they are without."""
        ev = self._model(q)
        return self._residuals(ev, censor), self._jacobian(q, ev, censor), ev["dead"]

    def fun(self, q):
        ev = self._model(q)
        if ev["fun"] is None:
            ev["fun"] = self._residuals(ev)
        return ev["fun"]

    def jac(self, q):
        ev = self._model(q)
        if ev.get("jac") is None:
            ev["jac"] = self._jacobian(q, ev)
        return ev["jac"]

    def covariance(self, q):
        """Covariance of ``[log wn, xi, changes, u0, x0, v0, steps]`` (zeros for fixed ones): ``s^2 (J^T J)^+``.

        A censored frame (lips in contact) where the model lies below what is seen
        has no residual in the fit, but it still tells where the lip is: the model
        at the observation is likely, far below it less so. It enters here with the
        Fisher information of a censored normal observation, ``phi(z)^2 / (Phi(z)
        (1 - Phi(z)))`` at ``z`` = its depth below the observation in residual sds
        (0.64 at the observation, falling off within a few sds). Zeroed instead, a
        step's standard error jumps as the model crosses the observation, and an
        ever so slightly different track made the step "undetermined" or not
        (docs/design/gesture-fit.md#contact-frames-in-the-standard-error).
        """
        from scipy.special import ndtr  # scipy.stats.norm's cdf and sf, without importing scipy.stats

        r, J, dead = self._evaluate(q, censor=False)
        n, K, nd = self.prob.t.size, self.K, self.n_dyn
        depth = None
        if dead is not None:
            depth = r[:n][dead]
            r = r.copy()
            r[:n][dead] = 0.0
        wn, xi, _, _ = self.unpack(q)
        # from the free (log wn, z) to (log wn, xi)
        jd = np.ones(q.size)
        if not self.fix_xi:
            lo, hi = ve.XI_BOUNDS
            jd[nd - 1] = (xi - lo) * (hi - xi) / (hi - lo)
        P = 2 + 2 * K + 3
        idx = ([] if self.fix_wn else [0]) + ([] if self.fix_xi else [1])
        idx += list(range(2, P)) if self.n_c else list(range(2 + K, P))
        cov = np.zeros((P, P))
        dof = n - q.size
        if dof <= 0:
            cov[np.ix_(idx, idx)] = np.inf
            return cov
        s2 = float(r[:n] @ r[:n]) / dof
        if dead is not None and dead.any():
            if s2 > 0:
                z = -depth / math.sqrt(s2)
                pdf = np.exp(-z ** 2 / 2.0) / math.sqrt(2.0 * math.pi)
                w = pdf ** 2 / np.maximum(ndtr(z) * ndtr(-z), 1e-300)
                J[:n][dead] *= np.sqrt(w)[:, None]
            else:
                J[:n][dead] = 0.0
        c = s2 * np.linalg.pinv(J.T @ J)
        cov[np.ix_(idx, idx)] = c * np.outer(jd, jd)
        return cov


def _local_fit(t_obs, x_obs, c_obs, t_k, final, a0, b0, wn0, xi0):
    """Five-parameter fit of one gesture's window: x_f, A, B, wn, xi."""
    from scipy.optimize import least_squares

    def fun(p):
        xf, a, b, lwn, xi = p
        wn = math.exp(lwn)
        sig, wd = xi * wn, wn * math.sqrt(1 - xi * xi)
        tau = t_obs - t_k
        m = xf + np.exp(-sig * tau) * (a * np.cos(wd * tau) + b * np.sin(wd * tau))
        return _residuals(m, x_obs, c_obs)

    lo = [-np.inf, -np.inf, -np.inf, math.log(_WN_BOUNDS[0]), ve.XI_BOUNDS[0]]
    hi = [np.inf, np.inf, np.inf, math.log(_WN_BOUNDS[1]), ve.XI_BOUNDS[1]]
    p0 = np.clip([final, a0, b0, math.log(wn0), xi0], np.array(lo) + 1e-9, np.array(hi) - 1e-9)
    res = least_squares(fun, p0, bounds=(lo, hi), method="trf", max_nfev=400)
    return res.x, res.fun


def _validate(t, x, contact):
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1 or x.shape != t.shape:
        raise ParameterError(f"t and x must be 1-D arrays of one length, got shapes {t.shape} and {x.shape}")
    if not np.all(np.isfinite(t)):
        raise ParameterError("t (frame times) must be finite; mark unknown displacements with NaN in x instead")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ParameterError("t (frame times) must increase strictly")
    if np.any(np.isinf(x)):
        raise ParameterError("x holds infinite values; use NaN for unknown frames")
    if contact is not None:
        contact = np.asarray(contact)
        if contact.shape != t.shape or contact.dtype != bool:
            raise ParameterError(f"contact must be a boolean array of shape {t.shape}")
    return t, x, contact


def fit_gestures(t, x, *, region, min_amplitude_mm=0.5, min_frames=2, local_min_frames=10,
                 max_gap_s=0.25, contact=None, wn=None, xi=None, changes=None, wn0=30.0, xi0=0.35):
    """Find the gestures of one lip region and fit the model's step response to each.

    Parameters
    ----------
    t : array_like, shape (n,)
        Frame times (s), strictly increasing.
    x : array_like, shape (n,)
        Displacement from rest (mm, positive = opening); NaN for frames that are
        unknown or of low confidence.
    region : str
        Name of the region (recorded in the results), e.g. ``"lower_lip"``.
    min_amplitude_mm : float
        Smallest ``|s|`` kept (mm); also sets the turning-point threshold.
    min_frames : int
        Fewest observed frames between a gesture's change and the next.
    local_min_frames : int
        Frames needed to fit a gesture's own ``wn`` and ``xi``.
    max_gap_s : float
        Missing stretches longer than this (s) split the series into runs.
    contact : array_like of bool, shape (n,), optional
        Frames where the lips touch (e.g. aperture within noise of 0): censored.
    wn, xi : float, optional
        Known natural frequency (rad/s) and damping ratio, held fixed (e.g. ``xi``
        from a slower recording of the same speaker: the model's ``xi`` does not
        change with rate). See Notes.
    changes : array_like, optional
        Known times of the target changes (s), held fixed: e.g. ``fit.changes`` of
        the lower lip's fit for the upper lip (the two lips move for the same
        syllables), which removes the trade-off between ``wn`` and the change
        times that the upper lip's small, contact-clipped gestures cannot settle
        alone (see Notes).
    wn0, xi0 : float
        Starting values of the fit where ``wn``/``xi`` are free.

    Returns
    -------
    GestureFit

    Raises
    ------
    NotEnoughDataError
        Fewer than 8 observed frames in every run.

    Notes
    -----
    **What the frames can tell.** With free change times, ``wn`` and ``xi`` are
    determined by how each gesture's response bends between its frames. At 30 fps
    and 280 syllables/min a gesture lasts three frames; where the syllables are
    also regular the motion is nearly periodic and its frames fix little more
    than the gain and phase of the response at the syllable rate, so a stiffer
    lip with smaller steps and a softer one with larger steps fit almost equally
    well. The lower lip's large gestures still settle it (tests: 0.1 s targets at
    30 fps, and the synthesizer's lower lip at 190 and 286 syllables/min), the
    upper lip's small, contact-clipped ones do not
    (docs/design/gesture-fit.md#the-upper-lip-takes-the-lower-lips-change-times).
    Hence :func:`fit_lips`, which gives the upper lip
    the lower lip's change times (``changes=``); known ``xi``/``wn`` can also be
    given. The standard errors ``wn_sd``, ``xi_sd`` and ``Gesture.s_sd`` (the
    fit's covariance) show how well the frames fix each number.
    """
    t, x, contact = _validate(t, x, contact)
    if not isinstance(region, str) or not region:
        raise ParameterError("region must be a non-empty name, e.g. 'lower_lip'")
    min_amp = positive_number("min_amplitude_mm", min_amplitude_mm)
    max_gap = positive_number("max_gap_s", max_gap_s)
    fix_wn, fix_xi = wn is not None, xi is not None
    wn0 = float(np.clip(positive_number("wn", wn) if fix_wn else positive_number("wn0", wn0), *_WN_BOUNDS))
    xi0 = float(np.clip(positive_number("xi", xi) if fix_xi else positive_number("xi0", xi0), *ve.XI_BOUNDS))
    if fix_xi and not 0 < float(xi) < 1:
        raise ParameterError(f"xi must lie in (0, 1) (underdamped), got {xi!r}")
    if int(min_frames) < 1 or int(local_min_frames) < 6:
        raise ParameterError("min_frames must be >= 1 and local_min_frames >= 6 (five parameters per gesture)")
    finite = np.isfinite(x)
    obs = np.flatnonzero(finite)
    if obs.size < 8:
        raise NotEnoughDataError(f"{region}: {obs.size} observed frames; at least 8 are needed to find gestures",
                                 found=int(obs.size), needed=8)
    if changes is not None:
        changes = np.sort(np.asarray(changes, dtype=float).ravel())
        if not np.all(np.isfinite(changes)):
            raise ParameterError("changes must be finite times (s)")
    with one_blas_thread():
        return _fit_gestures(t, x, contact, obs, region=region, min_amp=min_amp, max_gap=max_gap,
                             min_frames=int(min_frames), local_min_frames=int(local_min_frames), wn0=wn0,
                             xi0=xi0, fix_wn=fix_wn, fix_xi=fix_xi, known_changes=changes)


def _split_at_rest(t, x, i0, i1, min_amp):
    """Split a run in the middle of each stretch of at least ``_REST_S`` where the lip holds still.

    A lip that has held still (within ``min_amp / 2``) for that long has settled:
    the fit on either side loses nothing, and each piece is a much smaller
    problem (the cost of a fit grows with the square of its number of changes).
    """
    idx = np.arange(i0, i1 + 1)
    ok = np.isfinite(x[idx])
    idx = idx[ok]
    if idx.size < 16:
        return [(i0, i1)]
    dt = float(np.median(np.diff(t[idx])))
    w = max(int(round(_REST_S / dt)), 4)
    if idx.size < 3 * w:
        return [(i0, i1)]
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    v = x[idx]
    spread = maximum_filter1d(v, w) - minimum_filter1d(v, w)
    still = spread < 0.5 * min_amp
    edges = np.diff(np.r_[0, still.astype(np.int8), 0])
    cuts = []
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        mid = (a + b) // 2
        left, right = v[(cuts[-1] if cuts else 0):mid], v[mid:]
        # cut only between movements: each side must hold a movement of min_amp
        if left.size >= 8 and right.size >= 8 and np.ptp(left) >= min_amp and np.ptp(right) >= min_amp:
            cuts.append(mid)
    starts = [0] + cuts
    ends = [c - 1 for c in cuts] + [idx.size - 1]
    return [(int(idx[a]), int(idx[b])) for a, b in zip(starts, ends)]


def _fit_gestures(t, x, contact, obs, *, region, min_amp, max_gap, min_frames, local_min_frames, wn0, xi0,
                  fix_wn, fix_xi, known_changes):
    gaps = np.flatnonzero(np.diff(t[obs]) > max_gap)
    run_bounds = [(obs[a], obs[b]) for a, b in zip(np.r_[0, gaps + 1], np.r_[gaps, obs.size - 1])]
    run_bounds = [piece for i0, i1 in run_bounds for piece in _split_at_rest(t, x, i0, i1, min_amp)]
    pieces = []
    for i0, i1 in run_bounds:
        sl = slice(i0, i1 + 1)
        tt, xx = t[sl], x[sl]
        cc = None if contact is None else contact[sl]
        if np.isfinite(xx).sum() < 8:
            continue
        known = None
        if known_changes is not None:
            known = known_changes[(known_changes > tt[0]) & (known_changes < tt[-1])]
        kw = dict(region=region, min_amp=min_amp, min_frames=min_frames, local_min_frames=local_min_frames,
                  wn0=wn0, xi0=xi0, fix_wn=fix_wn, fix_xi=fix_xi, known=known)
        pieces.append((tt, xx, cc, kw, _fit_one_run(tt, xx, cc, **kw)))
    # A run that settled on dynamics far from another's (a local minimum of a short run) is
    # refitted seeded with that run's dynamics; the lower cost wins.
    if len(pieces) > 1 and not (fix_wn and fix_xi):
        found = [(p[4][2], p[4][3]) for p in pieces]
        for i, (tt, xx, cc, kw, out) in enumerate(pieces):
            for j, (wn_j, xi_j) in enumerate(found[:_MAX_SEEDS + 1]):
                if j == i or (abs(math.log(out[2] / wn_j)) < 0.15 and abs(out[3] - xi_j) < 0.05):
                    continue
                alt = _fit_one_run(tt, xx, cc, **kw, start=(wn_j, xi_j))
                if float(alt[4] @ alt[4]) < float(out[4] @ out[4]):
                    out = alt
            pieces[i] = (tt, xx, cc, kw, out)
    gestures, rejected, wns, xis, runs, resid, sds, all_changes, states = [], [], [], [], [], [], [], [], []
    for tt, xx, cc, kw, out in pieces:
        states.append(out[7])
        gestures += out[0]
        rejected += out[1]
        wns.append(out[2])
        xis.append(out[3])
        resid.append(out[4])
        sds.append(out[5])
        all_changes.append(out[6])
        runs.append((float(tt[0]), float(tt[-1])))
    if not runs:
        raise NotEnoughDataError(f"{region}: no run of at least 8 observed frames without a gap over "
                                 f"{max_gap:g} s", found=0, needed=8)
    r = np.concatenate(resid)
    sds = np.array(sds)
    return GestureFit(region=region, gestures=tuple(gestures), rejected=tuple(rejected), wn=np.array(wns),
                      xi=np.array(xis), wn_sd=sds[:, 0], xi_sd=sds[:, 1], runs=tuple(runs),
                      changes=np.sort(np.concatenate(all_changes)),
                      rmse=float(np.sqrt(np.mean(r ** 2))), n_frames=int(r.size), states=tuple(states))


def _tidy_changes(changes, steps, *, dt, t0, t1, min_step):
    """Merge changes less than 1.5 frames apart (the frames cannot separate them), drop tiny
    steps and changes outside the run."""
    order = np.argsort(changes)
    c, d = list(changes[order]), list(steps[order])
    out_c, out_d = [], []
    for ci, di in zip(c, d):
        if out_c and ci - out_c[-1] < 1.5 * dt:
            if abs(di) > abs(out_d[-1]):
                out_c[-1] = ci
            out_d[-1] += di
        else:
            out_c.append(ci)
            out_d.append(di)
    out_c, out_d = np.array(out_c), np.array(out_d)
    keep = (np.abs(out_d) >= min_step) & (out_c > t0 - 0.5 * dt) & (out_c < t1)
    return out_c[keep]


def _bic_penalty(n, n_changes, r):
    """Cost of one more change (a time and a step): BIC's ``2 ln n`` residual variances; None
    when the run has no more frames than parameters."""
    P = 2 + 2 * n_changes + 3
    if n <= P:
        return None
    return 2.0 * math.log(n) * float(r @ r) / (n - P)


def _prune(prob, wn, xi, changes, steps, r, *, min_amp):
    """Drop small changes that do not pay for themselves (BIC: 2 log n residual variances each).

    Candidates are the changes with a step below ``min_amp``: ringing or noise
    taken for a movement. Each is removed in turn, cheapest first, while the cost
    (amplitudes re-solved, the rest held) rises by less than the penalty.
    """
    pen = _bic_penalty(prob.t.size, changes.size, r)
    if pen is None:
        return changes
    cur = list(changes)
    cand = [c for c, d in zip(changes, steps) if abs(d) < min_amp]
    base = prob.cost(wn, xi, np.array(cur))
    while cand:
        incs = [(prob.cost(wn, xi, np.array([c for c in cur if c != k])) - base, k) for k in cand]
        inc, k = min(incs)
        if inc >= pen:
            break
        cur.remove(k)
        cand.remove(k)
        base += inc
    return np.array(cur)


def _spread_doublets(changes, steps, *, dt):
    """Changes with each pair closer than 1.5 frames and of opposite steps moved a frame apart, or None.

    Such a pair is a short bump (the lips part a little and close again within a
    frame or two) that the fit has squeezed into one instant: merged into one
    change it is lost, and the refit then takes the missing motion from its
    neighbours. Moved apart, the refit can resolve it.
    """
    order = np.argsort(changes)
    c, d = changes[order].copy(), steps[order]
    moved = False
    k = 0
    while k < c.size - 1:
        if c[k + 1] - c[k] < 1.5 * dt and d[k] * d[k + 1] < 0:
            m = 0.5 * (c[k] + c[k + 1])
            c[k], c[k + 1] = m - 0.5 * dt, m + 0.5 * dt
            moved = True
            k += 2
        else:
            k += 1
    return c if moved else None


def _tidy_refits(prob, fit, wn0, xi0, *, fix_wn, fix_xi, t_lo, t_hi, dt, min_amp, rounds=3):
    """Tidy the changes of a run's fit and refit, searching the refit's dynamics again.

    Near-coincident changes are merged, tiny steps and changes outside the run
    dropped (:func:`_tidy_changes`), or else small changes that do not pay for
    themselves removed (:func:`_prune`). The tidied changes are refitted three
    ways: from the current dynamics as they are; with the search of
    :func:`_fit_run` (leads of the changes, short runs) at the current dynamics;
    and with its whole grid of dynamics. An opposite near-coincident pair moved a
    frame apart (:func:`_spread_doublets`) is a fourth candidate. The lowest cost
    plus ``2 ln n`` residual variances per change wins.

    A refit from the current dynamics alone is fragile: merging a pair that stood for a
    short bump loses the bump, and the refit can converge far away, and the dynamics
    the first fit settled on would stay where they are
    (docs/design/gesture-fit.md#refits-after-tidying-the-changes).
    """
    n = prob.t.size
    kw = dict(fix_wn=fix_wn, fix_xi=fix_xi, t_lo=t_lo, t_hi=t_hi)
    for _ in range(rounds):
        wn, xi, ch, beta, r, _ = fit
        steps = beta[3:]
        tidy = _tidy_changes(ch, steps, dt=dt, t0=t_lo, t1=t_hi, min_step=0.25 * min_amp)
        if tidy.size == ch.size:
            tidy = _prune(prob, wn, xi, ch, steps, r, min_amp=min_amp)
        if tidy.size == ch.size:
            break
        cands = [_fit_run(prob, tidy, wn0, xi0, start=(wn, xi), **kw),
                 _fit_run(prob, tidy, wn0, xi0, seed=(wn, xi), **kw),
                 _fit_run(prob, tidy, wn0, xi0, **kw)]
        spread = _spread_doublets(ch, steps, dt=dt)
        if spread is not None:
            cands.append(_fit_run(prob, spread, wn0, xi0, start=(wn, xi), **kw))
        pen = _bic_penalty(n, ch.size, r) or 0.0
        fit = min(cands, key=lambda f: float(f[4] @ f[4]) + pen * f[2].size)
    return fit


def _greedy_refits(prob, fit, wn0, xi0, *, fix_wn, fix_xi, t_lo, t_hi, dt, min_amp, others=True):
    """The run's fit, or a refit from changes found at fixed dynamics, whichever is better.

    The changes are found by :func:`_greedy_changes` at the fit's dynamics and (with
    ``others``) at each of :data:`_GREEDY_DYNAMICS`, and refitted from there. The fit and
    the refits are compared by ``n ln(rss / n)`` (with the residual variance at least
    :data:`_PRIOR_NOISE_MM` squared) plus ``ln n + 2 ln G`` a change (BIC for its step, the
    risk inflation criterion for its time, picked among ``G`` candidates); the least wins.

    The turning points place a change where the lip turns; after an
    overshoot has settled onto a plateau, or for a stiff lip that turns a whole rise
    time after its target changed, that start leads the fit to slow dynamics with
    large steps that it cannot leave (docs/design/gesture-fit.md#changes-found-at-the-dynamics).
    """
    n = prob.t.size
    kw = dict(fix_wn=fix_wn, fix_xi=fix_xi, t_lo=t_lo, t_hi=t_hi)
    dyn = [(fit[0], fit[1])]
    if others:
        dyn += [(wn0 if fix_wn else w, xi0 if fix_xi else z) for w, z in _GREEDY_DYNAMICS]
    cands = [fit]
    for wn, xi in dyn:
        c = _greedy_changes(prob, wn, xi, t_hi=t_hi, dt=dt, min_amp=min_amp)
        if c.size:
            cands.append(_fit_run(prob, c, wn0, xi0, start=(wn, xi), **kw))
    # residual variance unknown (at least _PRIOR_NOISE_MM squared); a change costs BIC's ln n
    # for its step and the risk inflation criterion's 2 ln G for its time, picked among the
    # pursuit's G candidates: tracking errors are smooth, and a change placed at will fits them
    floor = n * _PRIOR_NOISE_MM ** 2
    per_change = math.log(n) + 2.0 * math.log(max(2.0 * (t_hi - t_lo) / dt, 2.0))
    return min(cands, key=lambda f: n * math.log((float(f[4] @ f[4]) + floor) / n) + per_change * f[2].size)


def _state_at_start(t0, changes, steps, wn, xi, x0, v0):
    """The state at the run's start with the changes that the fit moved before it (``changes < t0``).

    In the fit such a change's step response has run since its time, so at ``t0`` it adds
    its position and velocity to ``(x0, v0)``; :func:`lipcal.model.response.response_with_states`
    takes a switch before the start as acting from the start, so the state given it must
    hold them for its response to be the fitted one.
    """
    pre = changes < t0
    if not pre.any():
        return x0, v0
    resp = _Responses(_Offsets(np.array([t0]), t0, changes[pre]), wn, xi)
    return x0 + float(resp.basis()[0, 3:] @ steps[pre]), v0 + float(resp.impulse() @ steps[pre])


def _fit_one_run(tt, xx, cc, *, region, min_amp, min_frames, local_min_frames, wn0, xi0, fix_wn, fix_xi,
                 known=None, start=None):
    from scipy.ndimage import gaussian_filter1d

    finite = np.isfinite(xx)
    t_obs, x_obs = tt[finite], xx[finite]
    c_obs = None if cc is None else cc[finite]
    free = np.ones(t_obs.size, bool) if c_obs is None else ~c_obs
    if free.sum() < 2:
        free[:] = True
    # a frame in contact says only that the lip would be at or below what is seen (the other lip
    # pushes it): for finding turning points take the lower of it and the free frames' interpolation
    seg = np.minimum(x_obs, np.interp(t_obs, t_obs[free], x_obs[free]))
    filled = np.interp(tt, t_obs, seg)
    xs = gaussian_filter1d(filled, 0.7)
    changes, _ = _initial_changes(tt, xs, 0.5 * min_amp)
    prob = _RunProblem(t_obs, x_obs, c_obs, tt[0])
    dt = float(np.median(np.diff(t_obs)))
    if known is not None:
        changes = known
    # a given start seeds the search (the refits after tidying start from the last fit)
    fit = _fit_run(prob, changes, wn0, xi0, fix_wn=fix_wn, fix_xi=fix_xi, t_lo=tt[0], t_hi=tt[-1],
                   fix_changes=known is not None, seed=start)
    if known is None:
        fit = _greedy_refits(prob, fit, wn0, xi0, fix_wn=fix_wn, fix_xi=fix_xi, t_lo=tt[0], t_hi=tt[-1],
                             dt=dt, min_amp=min_amp, others=start is None)
        fit = _tidy_refits(prob, fit, wn0, xi0, fix_wn=fix_wn, fix_xi=fix_xi, t_lo=tt[0], t_hi=tt[-1],
                           dt=dt, min_amp=min_amp)
    wn, xi, ch, beta, r, cov = fit
    K = ch.size
    order = np.argsort(ch)
    ch_sorted = ch[order]
    d = beta[3:][order]
    u0, x0, v0 = beta[0], beta[1], beta[2]
    levels = np.r_[u0, u0 + np.cumsum(d)]
    x0, v0 = _state_at_start(tt[0], ch_sorted, d, wn, xi, x0, v0)
    resp = response_with_states(t_obs, switch_times=np.r_[tt[0], ch_sorted], targets=levels, wn=wn, xi=xi,
                                x0=x0, v0=v0)
    model, pos, vel = resp.x, resp.position, resp.velocity
    r_all = _residuals(model, x_obs, c_obs)
    run_rmse = float(np.sqrt(np.mean(r_all ** 2)))
    ends = np.r_[ch_sorted[1:], tt[-1]] if K else np.zeros(0)
    accepted, rejected = [], []
    for k in range(K):
        onset, offset = float(ch_sorted[k]), float(ends[k])
        if onset > tt[-1]:
            # a change the fit moved past its run's end acts on none of its frames: no gesture (one
            # before the start acts through the start state, and stays)
            continue
        s = float(d[k])
        j = 2 + K + 3 + order[k]  # index of this step in the covariance
        s_sd = math.sqrt(max(cov[j, j], 0.0))
        kind = "opening" if s > 0 else "closing"
        inwin = (t_obs >= onset) & (t_obs < offset if k < K - 1 else t_obs <= offset)
        n = int(inwin.sum())
        reason = None
        if abs(s) < min_amp:
            reason = "too small"
        elif n < min_frames:
            reason = "too short"
        g_rmse = float(np.sqrt(np.mean(r_all[inwin] ** 2))) if n else 0.0
        if reason is None and g_rmse > max(4.0 * run_rmse, 0.1):
            reason = "poor fit"
        if reason is None and not s_sd <= _MAX_REL_SD * abs(s):
            reason = "undetermined"
        if reason is not None:
            rejected.append(RejectedGesture(region=region, kind=kind, onset=onset, offset=offset, s=s,
                                            n_frames=n, reason=reason))
            continue
        g_wn, g_xi, dyn = wn, xi, "shared"
        final = float(levels[k + 1])
        if n >= local_min_frames and not (fix_wn and fix_xi):
            sig, wd = xi * wn, wn * math.sqrt(1 - xi * xi)
            a0 = pos[k + 1] - final
            b0 = (vel[k + 1] + sig * a0) / wd
            lp, lr = _local_fit(t_obs[inwin], x_obs[inwin], None if c_obs is None else c_obs[inwin],
                                onset, final, a0, b0, wn, xi)
            lrmse = float(np.sqrt(np.mean(lr ** 2)))
            if lrmse <= 1.5 * g_rmse + 1e-9:
                g_wn, g_xi, dyn = math.exp(lp[3]), float(lp[4]), "local"
                g_rmse = lrmse
        wd = g_wn * math.sqrt(1 - g_xi * g_xi)
        T = 2 * math.pi / wd
        rise = (math.pi - math.acos(g_xi)) / wd
        # peak: extremum of the fitted (run) response inside the window
        grid = np.linspace(onset, offset, max(int((offset - onset) / 1e-3), 2))
        gm = piecewise_response(grid, switch_times=np.r_[tt[0], ch_sorted], targets=levels, wn=wn, xi=xi,
                                x0=x0, v0=v0)
        peak = float(grid[int(np.argmax(gm) if s > 0 else np.argmin(gm))])
        accepted.append(Gesture(region=region, kind=kind, onset=onset, peak=peak, offset=offset, s=s,
                                v=s / (T / 4.0), wn=float(g_wn), xi=float(g_xi), rmse=g_rmse, n_frames=n,
                                start_level=float(levels[k]), final=final, dynamics=dyn,
                                cut_off=bool(offset - onset < rise), s_sd=s_sd))
    sd = (wn * math.sqrt(max(cov[0, 0], 0.0)), math.sqrt(max(cov[1, 1], 0.0)))
    return accepted, rejected, wn, xi, r_all, sd, ch_sorted, (float(u0), float(x0), float(v0))


def fit_lips(t, upper_mm, lower_mm, *, contact_mm=0.3, **options):
    """Fit both lips of one recording: the lower lip first, the upper lip with its change times.

    The two lips move for the same syllables; the lower lip's gestures are large
    and its turning points clear, the upper lip's small and clipped when the lips
    meet. So the lower lip is fitted alone and the upper lip with the lower lip's
    change times held (``changes=``), which fixes the upper lip's ``wn`` (alone,
    at 30 fps and habitual or fast rates, it trades off against the change times).
    Frames with an aperture ``upper + lower <= contact_mm`` are censored in both.

    Parameters
    ----------
    t : array_like, shape (n,)
        Frame times (s).
    upper_mm, lower_mm : array_like, shape (n,)
        Upper and lower lip displacement from rest (mm, positive = opening); NaN where unknown.
    contact_mm : float
        Aperture (mm) at or below which the lips touch (about the tracking noise).
    **options
        Passed to :func:`fit_gestures` for both lips.

    Returns
    -------
    dict
        ``{"lower_lip": GestureFit, "upper_lip": GestureFit}``.

    Examples
    --------
    >>> import numpy as np
    >>> from lipcal.model import viscoelastic as ve
    >>> t = np.arange(0, 2.0, 1 / 60)
    >>> def lip(s, wn, xi):
    ...     return s * (ve.step_response(t - 0.3, xi=xi, wn=wn) - ve.step_response(t - 1.1, xi=xi, wn=wn))
    >>> fits = fit_lips(t, lip(2.0, 40.0, 0.4), lip(6.0, 30.0, 0.35))
    >>> [(round(g.s, 2), round(g.wn, 1)) for g in fits["upper_lip"].gestures]
    [(2.0, 40.0), (-2.0, 40.0)]
    """
    t = np.asarray(t, dtype=float)
    up = np.asarray(upper_mm, dtype=float)
    lo = np.asarray(lower_mm, dtype=float)
    if up.shape != lo.shape:
        raise ParameterError(f"upper_mm and lower_mm must have one shape, got {up.shape} and {lo.shape}")
    contact_mm = float(contact_mm)
    if not (math.isfinite(contact_mm) and contact_mm >= 0):
        raise ParameterError(f"contact_mm must be >= 0, got {contact_mm!r}")
    with np.errstate(invalid="ignore"):
        contact = np.nan_to_num(up + lo, nan=np.inf) <= contact_mm
    lower = fit_gestures(t, lo, region="lower_lip", contact=contact, **options)
    upper = fit_gestures(t, up, region="upper_lip", contact=contact, changes=lower.changes, **options)
    return {"lower_lip": lower, "upper_lip": upper}


def find_gestures(t, x, *, region, min_amplitude_mm=0.5, **options):
    """The accepted gestures of :func:`fit_gestures`; an error when there are none.

    Parameters
    ----------
    t, x, region, min_amplitude_mm
        As :func:`fit_gestures`.
    **options
        Passed to :func:`fit_gestures` (``min_frames``, ``contact``, ...).

    Returns
    -------
    tuple of Gesture

    Raises
    ------
    NotEnoughDataError
        No gesture was found or every candidate was rejected; the message counts
        them by reason.

    Examples
    --------
    >>> import numpy as np
    >>> find_gestures(np.arange(30) / 30, np.zeros(30), region="upper_lip")
    Traceback (most recent call last):
    ...
    lipcal.errors.NotEnoughDataError: upper_lip: no gestures in 30 frames (0 candidates); ...
    """
    fit = fit_gestures(t, x, region=region, min_amplitude_mm=min_amplitude_mm, **options)
    if not fit.gestures:
        reasons = fit.reasons()
        detail = ", ".join(f"{n} {why}" for why, n in sorted(reasons.items()))
        n_cand = len(fit.rejected)
        raise NotEnoughDataError(
            f"{region}: no gestures in {fit.n_frames} frames ({n_cand} candidate{'s' if n_cand != 1 else ''}"
            f"{': ' + detail if detail else ''}); the lip did not move by {min_amplitude_mm:g} mm or more: "
            "check the tracking or lower min_amplitude_mm", found=0, needed=1)
    return fit.gestures


def assign_utterances(gestures, utterances, *, margin=0.25):
    """Give each gesture the index of the utterance it belongs to, and so a speech rate.

    A gesture belongs to the utterance whose span, widened by ``margin`` seconds
    on both sides, holds its onset (the lips close for a bilabial before its
    sound starts, by about a quarter period); when two widened spans hold it,
    the nearer wins. Others get -1.

    Parameters
    ----------
    gestures : sequence of Gesture
    utterances : sequence of objects with ``start`` and ``end`` (e.g. :class:`lipcal.rate.Utterance`)
    margin : float
        Seconds (>= 0).

    Returns
    -------
    tuple of Gesture

    Examples
    --------
    >>> from lipcal.rate import Utterance
    >>> g = Gesture("lower_lip", "opening", 0.45, 0.5, 0.6, 5.0, 100.0, 30.0, 0.35, 0.05, 5)
    >>> utts = [Utterance(0.5, 2.0, 8, 320.0, "audio"), Utterance(3.0, 4.0, 4, 240.0, "audio")]
    >>> [h.utterance for h in assign_utterances([g, replace(g, onset=2.6), replace(g, onset=3.1)], utts)]
    [0, -1, 1]
    """
    margin = float(margin)
    if not (math.isfinite(margin) and margin >= 0):
        raise ParameterError(f"margin must be >= 0 s, got {margin!r}")
    spans = [(float(u.start), float(u.end)) for u in utterances]
    out = []
    for g in gestures:
        best, dist = -1, math.inf
        for i, (a, b) in enumerate(spans):
            if a - margin <= g.onset <= b + margin:
                d = 0.0 if a <= g.onset <= b else min(abs(g.onset - a), abs(g.onset - b))
                if d < dist:
                    best, dist = i, d
        out.append(replace(g, utterance=best))
    return tuple(out)
