r"""Identify a lip region's second-order dynamics from its gesture trajectories.

Each lip region obeys (docs/model.md#eq-4-6)

.. math:: \ddot x = -\omega_n^2 x - 2\xi\omega_n \dot x + \omega_n^2 u(t)

with ``u`` a piecewise-constant target. System identification reads
``(xi, wn)`` off the trajectories, which the endpoints ``(s, v)`` alone cannot
give (docs/model.md#identifiability). Trajectories are pooled as a **list** (one
per gesture, or one per stretch of speech with its target switch times), never
stitched into one series: one decaying trajectory identifies only the
linearisation, and stitching invents jumps.

Four estimators are offered (``method``):

``"step"`` (the default)
    Direct least squares on the analytic solution. On each trajectory the
    response is the general solution for a constant target plus one step
    response (eq. 5) per target switch inside it,
    ``x = u0 + e^{-sigma t}(a cos wd t + b sin wd t) + sum_k d_k g(t - tau_k)``,
    which is linear in ``(u0, a, b, d_k)`` given ``(xi, wn)``; the linear part is
    solved exactly and ``(xi, wn)`` (and, if asked, small shifts of the switch
    times) by nonlinear least squares over the pooled residuals (variable
    projection). The target steps ``d_k`` come out too: they are the gestures'
    ``s``. Standard errors from the Gauss-Newton covariance of all parameters.
``"discrete"``
    :class:`pysindy.DiscreteSINDy` on the exact zero-order-hold map
    ``x[k+1] = a1 x[k] + a2 x[k-1] + c_j``, mapped to continuous time by the
    matrix logarithm of the companion matrix.
``"weak"``
    Weak-form SINDy: the equation integrated against compactly supported test
    functions (``int phi'' x = c_x int phi x - c_v int phi' x + c_j int phi``, by
    parts, so no derivative of the data is taken), solved with pysindy's STLSQ.
``"finite_difference"``
    Continuous-time :class:`pysindy.SINDy` with ``x'`` and ``x''`` from finite
    differences.

Every SINDy variant gets one constant per constant-target window (the target
differs from gesture to gesture). The discrete and finite-difference variants
absorb them by fitting each window's deviations from its own means: by the
Frisch-Waugh-Lovell theorem least squares then gives the same dynamics
coefficients and residuals as with one indicator column per window, at the cost
of a library of two or three terms instead of hundreds.

Why the step response
---------------------
At 30 fps a gesture has about five frames per period: finite differences lose
``wn`` there, least squares on the discrete map's noisy regressors is biased as the
noise grows, and the weak form's test functions need more samples than a gesture
holds. The analytic step response is unbiased, has the smallest spread, and alone
handles target switches inside a trajectory (fast speech, where gestures overlap).
``"step"`` is therefore the default and what ``lipcal fit`` uses; the SINDy
equations are still reported, and the library comparison (:func:`compare_libraries`)
uses the discrete map. The comparison (``python tools/bench_fit.py --methods``) is in
docs/quality.md#identification and docs/design/identification-methods.md.

Linear against cubic stiffness
------------------------------
:func:`compare_libraries` fits the discrete map with and without a cubic
stiffness term ``x^3`` (displacement from rest: the nonlinearity of eq. 10;
Kirkham 2025 found about a third of real gestures need one) and compares them
by BIC and by held-out one-step error over folds of whole trajectories. The
cubic library is chosen only when both say so.

Examples
--------
>>> import numpy as np
>>> from lipcal.model.response import piecewise_response
>>> t = np.arange(0, 0.4, 1 / 30)
>>> x = piecewise_response(t, xi=0.3, wn=40.0, switch_times=[0.0, 0.2], targets=[5.0, 1.0])
>>> ident = LipDynamicsIdentifier().fit([Trajectory(t, x, switches=(0.2,))])
>>> round(ident.wn_, 3), round(ident.xi_, 3)
(40.0, 0.3)
>>> [round(float(d), 3) for d in ident.steps_[0]]
[-4.0]
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, optimize

from .blas import one_blas_thread
from .errors import NotEnoughDataError, NotFittedError, ParameterError

__all__ = [
    "METHODS",
    "Trajectory",
    "LipDynamicsIdentifier",
    "LibraryComparison",
    "compare_libraries",
]

METHODS = ("step", "discrete", "weak", "finite_difference")
_LIBRARIES = ("linear", "cubic")


# ----------------------------------------------------------------- data
@dataclass(frozen=True)
class Trajectory:
    """One trajectory of one lip region.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times (s), increasing.
    x : ndarray, shape (n,)
        Displacement from rest (mm).
    switches : tuple of float
        Times inside ``(t[0], t[-1])`` where the target changes (s). Empty for
        one gesture whose target is constant over the window.
    mask : ndarray of bool, shape (n,), optional
        Samples to use (e.g. False where the lips are pressed together and the
        visible position is not the dynamics' state).
    label : object
        Anything that identifies the trajectory (a gesture index).
    """

    t: np.ndarray
    x: np.ndarray
    switches: tuple = ()
    mask: np.ndarray | None = None
    label: object = None

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float)
        x = np.asarray(self.x, dtype=float)
        if t.ndim != 1 or x.shape != t.shape:
            raise ParameterError(f"a trajectory needs t and x of the same 1-D shape, got {t.shape} and {x.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
            raise ParameterError("a trajectory's t and x must be finite numbers")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise ParameterError("a trajectory's times must be strictly increasing")
        sw = tuple(float(s) for s in self.switches)
        if any(not np.isfinite(s) for s in sw) or list(sw) != sorted(sw):
            raise ParameterError(f"switch times must be finite and increasing, got {self.switches!r}")
        mask = None
        if self.mask is not None:
            mask = np.asarray(self.mask, dtype=bool)
            if mask.shape != t.shape:
                raise ParameterError("a trajectory's mask must have the shape of t")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "switches", sw)
        object.__setattr__(self, "mask", mask)

    @property
    def used(self):
        """Boolean array of the samples that enter the fit."""
        return np.ones(self.t.size, bool) if self.mask is None else self.mask

    def windows(self):
        """Index slices of the constant-target windows between switches."""
        edges = np.searchsorted(self.t, self.switches, side="left")
        bounds = [0, *edges.tolist(), self.t.size]
        return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def _as_trajectories(trajectories):
    if isinstance(trajectories, Trajectory):
        trajectories = [trajectories]
    out = []
    for item in trajectories:
        if isinstance(item, Trajectory):
            out.append(item)
        else:
            try:
                t, x = item
            except (TypeError, ValueError):
                raise ParameterError("trajectories must be Trajectory objects or (t, x) pairs") from None
            out.append(Trajectory(t, x))
    if not out:
        raise NotEnoughDataError("no trajectories to identify from; give at least one gesture",
                                 found=0, needed=1)
    return out


# ----------------------------------------------------------- step (VarPro)
def _unit_step(tau, sigma, wd):
    """Unit step response at times ``tau`` (0 for tau <= 0), from sigma = xi wn and wd."""
    tt = np.maximum(tau, 0.0)
    e = np.exp(-sigma * tt)
    return np.where(tau > 0, 1.0 - e * (np.cos(wd * tt) + sigma / wd * np.sin(wd * tt)), 0.0)


def _design(traj, sigma, wd, switches):
    tau = traj.t - traj.t[0]
    e = np.exp(-sigma * tau)
    free = np.column_stack([np.ones_like(tau), e * np.cos(wd * tau), e * np.sin(wd * tau)])
    sw = np.asarray(switches, dtype=float)
    if sw.size == 0:
        return free
    return np.hstack([free, _unit_step(traj.t[:, None] - sw[None, :], sigma, wd)])


def _design_derivatives(t, t0, sw, sigma, wd):
    """The design matrix and its derivatives by sigma, by wd and (switch columns) by the switch times.

    Columns ``1, e cos, e sin, g(t - s_k)`` with ``e = exp(-sigma (t - t0))`` and ``g`` the
    unit step response; ``d g(t - s) / d s = -(wn^2 / wd) exp(-sigma u) sin(wd u)`` (u = t - s > 0).
    """
    tau = t - t0
    e = np.exp(-sigma * tau)
    c, s = np.cos(wd * tau), np.sin(wd * tau)
    n, k = t.size, sw.size
    A = np.empty((n, 3 + k))
    dA_s = np.zeros((n, 3 + k))
    dA_w = np.zeros((n, 3 + k))
    A[:, 0], A[:, 1], A[:, 2] = 1.0, e * c, e * s
    dA_s[:, 1], dA_s[:, 2] = -tau * e * c, -tau * e * s
    dA_w[:, 1], dA_w[:, 2] = -tau * e * s, tau * e * c
    d_shift = np.zeros((n, k))
    if k:
        u = t[:, None] - sw[None, :]
        on = u > 0
        uu = np.where(on, u, 0.0)
        eu = np.exp(-sigma * uu)
        cu, su = np.cos(wd * uu), np.sin(wd * uu)
        r = sigma / wd
        A[:, 3:] = np.where(on, 1.0 - eu * (cu + r * su), 0.0)
        dA_s[:, 3:] = np.where(on, uu * eu * (cu + r * su) - eu * su / wd, 0.0)
        dA_w[:, 3:] = np.where(on, eu * (uu * su - r * uu * cu + r / wd * su), 0.0)
        d_shift = np.where(on, -(sigma**2 + wd**2) / wd * eu * su, 0.0)
    return A, dA_s, dA_w, d_shift


@dataclass
class _StepProblem:
    """Variable projection: residuals of the pooled trajectories and their exact Jacobian.

    Given the nonlinear parameters ``p`` (``log sigma, log wd`` or, with ``xi``
    held, ``log wn``; then one shift per switch if refined) the linear
    coefficients of each trajectory are the least-squares solution (pseudo-inverse
    by SVD, like ``numpy.linalg.lstsq``). The Jacobian of the residuals
    ``r = A c - x`` is Golub and Pereyra's, ``dr/dp = P (dA/dp) c - (A^+)' (dA/dp)' r``
    (``P`` the projector off the columns of ``A``), from the analytic derivatives
    of the design (:func:`_design_derivatives`): one pass per evaluation instead
    of one residual evaluation per parameter.
    """

    trajs: list
    max_shift: float
    refine: bool
    xi_fixed: float | None = None

    def __post_init__(self):
        self.n_shift = sum(len(tr.switches) for tr in self.trajs) if self.refine else 0
        self.n_dyn = 1 if self.xi_fixed is not None else 2
        self._data = [(tr.t[tr.used], tr.x[tr.used], float(tr.t[0]), np.asarray(tr.switches, dtype=float))
                      for tr in self.trajs]
        self._key = None

    def split(self, p):
        if self.xi_fixed is not None:
            wn = np.exp(p[0])
            sigma, wd = self.xi_fixed * wn, wn * np.sqrt(1.0 - self.xi_fixed**2)
        else:
            sigma, wd = np.exp(p[0]), np.exp(p[1])
        shifts = p[self.n_dyn:]
        out, i = [], 0
        for tr in self.trajs:
            k = len(tr.switches)
            if self.refine:
                out.append(np.asarray(tr.switches) + shifts[i:i + k])
                i += k
            else:
                out.append(np.asarray(tr.switches))
        return sigma, wd, out

    def _evaluate(self, p):
        key = np.asarray(p, dtype=float).tobytes()
        if self._key == key:
            return self._cache
        sigma, wd, switches = self.split(p)
        coefs, resid, jac_dyn, jac_shift, pred_dyn, pred_shift = [], [], [], [], [], []
        for (t, x, t0, _), sw in zip(self._data, switches):
            A, dA_s, dA_w, d_shift = _design_derivatives(t, t0, sw, sigma, wd)
            U, S, Vt = np.linalg.svd(A, full_matrices=False)
            keep = S > np.finfo(float).eps * max(A.shape) * S[0]
            U, S, Vt = U[:, keep], S[keep], Vt[keep]
            c = Vt.T @ ((U.T @ x) / S)
            r = A @ c - x
            coefs.append(c)
            resid.append(r)

            def proj(z):
                return z - U @ (U.T @ z)

            def pinv_t(y):
                return U @ ((Vt @ y) / S[:, None] if y.ndim == 2 else (Vt @ y) / S)

            # dynamics: chain rule to log sigma, log wd (or log wn with xi held)
            if self.xi_fixed is not None:
                dA = [sigma * dA_s + wd * dA_w]
            else:
                dA = [sigma * dA_s, wd * dA_w]
            cols, pcols = [], []
            for D in dA:
                Dc = D @ c
                pcols.append(Dc)
                cols.append(proj(Dc) - pinv_t(D.T @ r))
            jac_dyn.append(np.column_stack(cols))
            pred_dyn.append(np.column_stack(pcols))
            k = sw.size
            if self.refine and k:
                Dc = d_shift * c[3:][None, :]
                E = np.zeros((3 + k, k))
                E[3 + np.arange(k), np.arange(k)] = d_shift.T @ r
                jac_shift.append(proj(Dc) - pinv_t(E))
                pred_shift.append(Dc)
            else:
                jac_shift.append(np.zeros((t.size, 0)))
                pred_shift.append(np.zeros((t.size, 0)))
        # the residual is r = A c - x: d r / d p = P (dA/dp) c - (A^+)' (dA/dp)' r
        self._key = key
        self._cache = (coefs, resid, jac_dyn, jac_shift, pred_dyn, pred_shift)
        return self._cache

    def solve_linear(self, p):
        coefs, resid, *_ = self._evaluate(p)
        return coefs, np.concatenate(resid)

    def residuals(self, p):
        return self.solve_linear(p)[1]

    def jacobian(self, p):
        _, resid, jac_dyn, jac_shift, _, _ = self._evaluate(p)
        n = sum(r.size for r in resid)
        J = np.zeros((n, self.n_dyn + self.n_shift))
        row, col = 0, self.n_dyn
        for r, jd, js in zip(resid, jac_dyn, jac_shift):
            J[row:row + r.size, :self.n_dyn] = jd
            if self.refine:
                J[row:row + r.size, col:col + js.shape[1]] = js
                col += js.shape[1]
            row += r.size
        return J

    def prediction_jacobian(self, p):
        """Jacobian of the used samples' prediction by (nonlinear, every linear) parameter, exact."""
        coefs, resid, _, _, pred_dyn, pred_shift = self._evaluate(p)
        sigma, wd, switches = self.split(p)
        n = sum(r.size for r in resid)
        n_lin = sum(c.size for c in coefs)
        J = np.zeros((n, self.n_dyn + self.n_shift + n_lin))
        row, col_s, col_l = 0, self.n_dyn, self.n_dyn + self.n_shift
        for (t, _, t0, _), sw, r, pd, ps in zip(self._data, switches, resid, pred_dyn, pred_shift):
            A = _design_derivatives(t, t0, sw, sigma, wd)[0]
            J[row:row + r.size, :self.n_dyn] = pd
            if self.refine:
                J[row:row + r.size, col_s:col_s + ps.shape[1]] = ps
                col_s += ps.shape[1]
            J[row:row + r.size, col_l:col_l + A.shape[1]] = A
            col_l += A.shape[1]
            row += r.size
        return J

    def clusters(self, p):
        """Cluster label of each used sample: its trajectory and the target window it lies in."""
        _, _, switches = self.split(p)
        out, base = [], 0
        for (t, _, _, _), sw in zip(self._data, switches):
            w = np.searchsorted(sw, t, side="right")
            out.append(base + w)
            base += sw.size + 1
        return np.concatenate(out)


def _cluster_robust(cov, J, resid, clusters, n_dyn, s2):
    """The dynamics block of ``cov`` replaced by a cluster-robust (sandwich) estimate if larger.

    The Gauss-Newton covariance assumes independent frames with one error
    variance. Tracking errors are neither: they are correlated over neighbouring
    frames and differ from gesture to gesture (the flow follows one gesture's
    texture better than another's). Taking each target window (one gesture's
    frames) as a cluster, the score of the dynamics parameters after the local
    ones (steps, levels, switch shifts) are projected out is summed per cluster;
    ``cov_dyn = B^-1 (G/(G-1) sum_c g_c g_c') B^-1`` with ``B`` the dynamics
    block of the projected information (Liang and Zeger 1986; Cameron and Miller
    2015). The larger of it and the model-based variance is kept per parameter
    (the sandwich estimate is itself noisy and should not make a fit look better
    than white noise would). Returns the covariance with its dynamics block
    replaced.
    """
    G = int(np.unique(clusters).size)
    if G < 3:
        return cov
    Jd, Jl = J[:, :n_dyn], J[:, n_dyn:]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        coef, *_ = np.linalg.lstsq(Jl, Jd, rcond=None)
    Je = Jd - Jl @ coef
    B = Je.T @ Je
    try:
        Binv = np.linalg.inv(B)
    except np.linalg.LinAlgError:
        return cov
    scores = np.zeros((G, n_dyn))
    _, idx = np.unique(clusters, return_inverse=True)
    np.add.at(scores, idx, Je * resid[:, None])
    meat = G / (G - 1.0) * scores.T @ scores
    robust = Binv @ meat @ Binv
    model = cov[:n_dyn, :n_dyn]
    sd_m, sd_r = np.sqrt(np.maximum(np.diag(model), 0)), np.sqrt(np.maximum(np.diag(robust), 0))
    scale = np.where(sd_r > sd_m, sd_r / np.where(sd_m > 0, sd_m, 1.0), 1.0)
    out = cov.copy()
    out[:n_dyn, :n_dyn] = model * np.outer(scale, scale)
    return out


def _fit_step(trajs, *, refine_switches, max_shift, wn_bounds, xi_fixed=None):
    n_used = sum(int(tr.used.sum()) for tr in trajs)
    n_lin = [3 + len(tr.switches) for tr in trajs]
    n_shifts = sum(len(tr.switches) for tr in trajs) if refine_switches else 0
    n_par = (2 if xi_fixed is None else 1) + sum(n_lin) + n_shifts
    if n_used <= n_par:
        raise NotEnoughDataError(
            f"{n_used} samples cannot identify {n_par} parameters; give more or longer gesture trajectories",
            found=n_used, needed=n_par + 1)
    prob = _StepProblem(trajs, max_shift, refine_switches, xi_fixed)
    lo_wn, hi_wn = wn_bounds
    # Sampled at interval dt, a damped frequency wd and its alias 2 pi / dt - wd fit equally
    # well; only wd below the Nyquist frequency pi / dt is identifiable.
    dt = max(float(np.median(np.diff(tr.t))) for tr in trajs if tr.t.size > 1)
    hi_wd = min(hi_wn, 0.98 * np.pi / dt)
    # coarse grid over (wn, xi), then refine
    best = None
    xis = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9) if xi_fixed is None else (xi_fixed,)
    for wn in np.geomspace(lo_wn, hi_wn, 28 if xi_fixed is None else 60):
        for xi in xis:
            if wn * np.sqrt(1 - xi**2) >= hi_wd:
                continue
            dyn = [np.log(wn)] if xi_fixed is not None else [np.log(xi * wn), np.log(wn * np.sqrt(1 - xi**2))]
            p = np.r_[dyn, np.zeros(prob.n_shift)]
            cost = float(np.sum(prob.residuals(p) ** 2))
            if best is None or cost < best[0]:
                best = (cost, p)
    p0 = best[1]
    if xi_fixed is None:
        lb = np.r_[np.log(0.01 * lo_wn), np.log(0.1 * lo_wn), -max_shift * np.ones(prob.n_shift)]
        ub = np.r_[np.log(hi_wn), np.log(hi_wd), max_shift * np.ones(prob.n_shift)]
    else:
        lb = np.r_[np.log(lo_wn), -max_shift * np.ones(prob.n_shift)]
        ub = np.r_[np.log(min(hi_wn, hi_wd / np.sqrt(1 - xi_fixed**2))), max_shift * np.ones(prob.n_shift)]
    p0 = np.clip(p0, lb + 1e-9, ub - 1e-9)
    sol = optimize.least_squares(prob.residuals, p0, jac=prob.jacobian, bounds=(lb, ub), x_scale="jac",
                                 method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=400)
    p = sol.x
    coefs, resid = prob.solve_linear(p)
    sigma, wd, switches = prob.split(p)
    # covariance of all parameters (nonlinear + linear) by Gauss-Newton, the Jacobian exact
    n_q = p.size + sum(c.size for c in coefs)
    dof = max(n_used - n_q, 1)
    s2 = float(np.sum(resid**2)) / dof
    J = prob.prediction_jacobian(p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cov = s2 * np.linalg.pinv(J.T @ J)
    cov = _cluster_robust(cov, J, resid, prob.clusters(p), prob.n_dyn, s2)
    # (log sigma, log wd) -> (wn, xi)
    wn = float(np.hypot(sigma, wd))
    xi = float(sigma / wn)
    if xi_fixed is None:
        G = np.array([[sigma**2 / wn, wd**2 / wn],                      # d wn / d log(sigma), d log(wd)
                      [sigma * wd**2 / wn**3, -sigma * wd**2 / wn**3]])  # d xi / ...
        cov_wx = G @ cov[:2, :2] @ G.T
    else:
        xi = float(xi_fixed)
        cov_wx = np.array([[wn**2 * cov[0, 0], 0.0], [0.0, 0.0]])
    steps, steps_sd, initial = [], [], []
    var = np.diag(cov)
    i = p.size
    for c in coefs:
        steps.append(np.asarray(c[3:], dtype=float))
        steps_sd.append(np.sqrt(np.maximum(var[i + 3:i + c.size], 0.0)))
        initial.append(float(c[0]))
        i += c.size
    return dict(wn=wn, xi=xi, wn_sd=float(np.sqrt(max(cov_wx[0, 0], 0.0))),
                xi_sd=float(np.sqrt(max(cov_wx[1, 1], 0.0))), cov=cov_wx,
                steps=steps, steps_sd=steps_sd, initial_targets=initial,
                switches=[tuple(map(float, s)) for s in switches],
                rmse=float(np.sqrt(np.mean(resid**2))), coefs=coefs, n_used=n_used, converged=bool(sol.success))


# ----------------------------------------------------------- SINDy variants
def _windows(trajs, min_len):
    out = []
    for tr in trajs:
        for sl in tr.windows():
            t, x, m = tr.t[sl], tr.x[sl], tr.used[sl]
            if t.size >= min_len and m.all():
                out.append((t, x))
    return out


def _within(rows):
    """Each window's rows less their mean: its own constant absorbed (Frisch-Waugh-Lovell)."""
    return [r - r.mean(axis=0) for r in rows]


def _stlsq(threshold=1e-10):
    import pysindy as ps

    return ps.STLSQ(threshold=threshold, alpha=0.0)


def _continuous_from_discrete(a1, a2, dt):
    """(wn, xi) of the continuous system whose ZOH map has ARX(2) coefficients a1, a2."""
    A = np.array([[a1, a2], [1.0, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        Ac = linalg.logm(A) / dt
    if np.max(np.abs(np.imag(Ac))) > 1e-6 * max(1.0, np.max(np.abs(Ac))):
        return np.nan, np.nan
    Ac = np.real(Ac)
    det, tr = np.linalg.det(Ac), np.trace(Ac)
    if det <= 0:
        return np.nan, np.nan
    wn = float(np.sqrt(det))
    return wn, float(-tr / (2 * wn))


def _fit_discrete(trajs, *, cubic):
    import pysindy as ps

    wins = _windows(trajs, 4)
    if len(wins) < 1:
        raise NotEnoughDataError("no constant-target window of 4 samples or more for the discrete map",
                                 found=0, needed=1)
    dts = np.concatenate([np.diff(t) for t, _ in wins])
    dt = float(np.median(dts))
    if np.max(np.abs(dts - dt)) > 1e-3 * dt:
        raise ParameterError("the discrete map needs a constant frame interval")
    X = _within([np.c_[x[1:-1], x[:-2]] for _, x in wins])
    Xn = _within([np.c_[x[2:], x[1:-1]] for _, x in wins])
    U = _within([x[1:-1, None] ** 3 for _, x in wins]) if cubic else None
    nw = len(wins)
    model = ps.DiscreteSINDy(feature_library=ps.PolynomialLibrary(degree=1, include_bias=False),
                             optimizer=_stlsq())
    names = ["x", "x_prev"] + (["x^3"] if cubic else [])
    model.fit(X, t=dt, x_next=Xn, u=U, feature_names=names)
    a = model.coefficients()[0]
    wn, xi = _continuous_from_discrete(a[0], a[1], dt)
    pred = np.concatenate([np.hstack([x, u]) for x, u in zip(X, U)] if cubic else X) @ a
    resid = np.concatenate(Xn)[:, 0] - pred
    eq = f"x[k+1] = {a[0]:.4g} x[k] + {a[1]:.4g} x[k-1]" + (f" + {a[2]:.4g} x[k]^3" if cubic else "") + " + c_j"
    c3 = None
    if cubic:
        # continuous-time coefficient of x^3: the ZOH map's x^3 term divided by the map's input gain
        gain = 1.0 - a[0] - a[1]
        c3 = float(a[2] / gain * wn**2) if np.isfinite(wn) and gain != 0 else np.nan
    return dict(wn=wn, xi=xi, model=model, equation=eq, resid=resid, a=a, dt=dt, n_windows=nw, c3=c3)


def _fit_finite_difference(trajs, *, cubic):
    import pysindy as ps

    wins = _windows(trajs, 5)
    if not wins:
        raise NotEnoughDataError("no constant-target window of 5 samples or more for finite differences",
                                 found=0, needed=1)
    fd = ps.FiniteDifference()
    X, XD, U, T = [], [], [], []
    for t, x in wins:
        xd = fd(x[:, None], t)[:, 0]
        xdd = fd(xd[:, None], t)[:, 0]
        X.append(np.c_[x, xd])
        XD.append(np.c_[xd, xdd])
        U.append(x[:, None] ** 3)
        T.append(t)
    model = ps.SINDy(feature_library=ps.PolynomialLibrary(degree=1, include_bias=False), optimizer=_stlsq())
    names = ["x", "x'"] + (["x^3"] if cubic else [])
    model.fit(_within(X), t=T, x_dot=_within(XD), u=_within(U) if cubic else None, feature_names=names)
    c = model.coefficients()[1]
    wn = float(np.sqrt(-c[0])) if c[0] < 0 else np.nan
    xi = float(-c[1] / (2 * wn)) if np.isfinite(wn) else np.nan
    eq = f"x'' = {c[0]:.4g} x + {c[1]:.4g} x'" + (f" + {c[2]:.4g} x^3" if cubic else "") + " + c_j"
    return dict(wn=wn, xi=xi, model=model, equation=eq, c3=float(c[2]) if cubic else None)


def _fit_weak(trajs, *, cubic, order=4):
    wins = _windows(trajs, 6)
    if not wins:
        raise NotEnoughDataError("no constant-target window of 6 samples or more for the weak form",
                                 found=0, needed=1)
    rows_lhs, rows = [], []
    nw = len(wins)
    for j, (t, x) in enumerate(wins):
        n = t.size
        width = max(6, min(n, int(round(0.6 * n))))
        starts = sorted({int(round(s)) for s in np.linspace(0, n - width, max(1, min(6, n - width + 1)))})
        for s0 in starts:
            tt, xx = t[s0:s0 + width], x[s0:s0 + width]
            a, b = tt[0], tt[-1]
            h = (b - a) / 2
            z = (tt - (a + b) / 2) / h                        # in [-1, 1]
            p = order
            phi = (1 - z**2) ** p
            dphi = -2 * p * z * (1 - z**2) ** (p - 1) / h
            d2phi = (-2 * p * (1 - z**2) ** (p - 1) + 4 * p * (p - 1) * z**2 * (1 - z**2) ** (p - 2)) / h**2
            integ = lambda f: np.trapezoid(f, tt)  # noqa: E731
            lhs = integ(d2phi * xx)
            feats = [integ(phi * xx), -integ(dphi * xx)]
            if cubic:
                feats.append(integ(phi * xx**3))
            const = np.zeros(nw)
            const[j] = integ(phi)
            rows_lhs.append(lhs)
            rows.append(np.r_[feats, const])
    Theta = np.asarray(rows)
    y = np.asarray(rows_lhs)[:, None]
    if Theta.shape[0] <= Theta.shape[1]:
        raise NotEnoughDataError("too few test functions for the weak form; give longer trajectories",
                                 found=Theta.shape[0], needed=Theta.shape[1] + 1)
    opt = _stlsq()
    opt.fit(Theta, y)
    c = np.asarray(opt.coef_)[0]
    wn = float(np.sqrt(-c[0])) if c[0] < 0 else np.nan
    xi = float(-c[1] / (2 * wn)) if np.isfinite(wn) else np.nan
    eq = f"x'' = {c[0]:.4g} x + {c[1]:.4g} x'" + (f" + {c[2]:.4g} x^3" if cubic else "") + " + c_j"
    return dict(wn=wn, xi=xi, model=opt, equation=eq, c3=float(c[2]) if cubic else None)


# --------------------------------------------------------------- estimator
class LipDynamicsIdentifier:
    """Identify ``x'' = -wn^2 x - 2 xi wn x' + wn^2 u`` from a list of trajectories.

    Parameters
    ----------
    method : {"step", "discrete", "weak", "finite_difference"}
        See the module docstring; ``"step"`` was chosen by measurement.
    library : {"linear", "cubic"}
        For the SINDy methods: add a cubic stiffness term ``x^3``. ``"step"``
        is linear only (the analytic solution); use :func:`compare_libraries`
        to ask whether the data need the cubic term.
    refine_switches : bool
        ``"step"`` only: also fit small shifts of the given switch times (up to
        ``max_shift`` seconds each), for switch times known only roughly.
    max_shift : float
        Largest shift of a switch time (s).
    wn_bounds : (float, float)
        Natural frequencies searched (rad/s).
    xi : float, optional
        ``"step"`` only: hold the damping ratio at this value and fit ``wn`` (the
        model's ``xi`` does not change with rate: identify it where gestures are
        long, then hold it where they are too short to separate it from ``wn``
        and the step sizes). ``xi_sd_`` is then 0.

    Attributes
    ----------
    wn_, xi_ : float
        Natural frequency (rad/s) and damping ratio.
    wn_sd_, xi_sd_ : float
        Their standard errors (``"step"``: Gauss-Newton; NaN for the others).
    equation_ : str
        The identified equation, in the units of the data.
    coef_ : dict
        ``{"x": -wn^2, "x'": -2 xi wn}`` (and ``"x^3"`` for a cubic library).
    steps_ : list of ndarray
        ``"step"``: the fitted target step at each switch of each trajectory (mm).
    initial_targets_ : list of float
        ``"step"``: the target in force at the start of each trajectory (mm).
    switches_ : list of tuple
        ``"step"``: switch times used (refined if asked).
    rmse_ : float
        Root-mean-square residual (mm) of the ``"step"`` fit (NaN otherwise).
    model_ : object
        The fitted pysindy model (None for ``"step"``).
    n_trajectories_, n_samples_ : int

    Examples
    --------
    >>> LipDynamicsIdentifier().wn_
    Traceback (most recent call last):
    ...
    lipcal.errors.NotFittedError: this LipDynamicsIdentifier is not fitted yet; call fit(trajectories) first
    """

    def __init__(self, *, method="step", library="linear", refine_switches=False, max_shift=0.02,
                 wn_bounds=(5.0, 200.0), xi=None):
        self.xi = xi
        self.method = method
        self.library = library
        self.refine_switches = refine_switches
        self.max_shift = max_shift
        self.wn_bounds = wn_bounds

    def __getattr__(self, name):
        if name.endswith("_") and not name.startswith("_"):
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet; call fit(trajectories) first")
        raise AttributeError(name)

    def _validate(self):
        if self.method not in METHODS:
            raise ParameterError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.library not in _LIBRARIES:
            raise ParameterError(f"library must be 'linear' or 'cubic', got {self.library!r}")
        if self.method == "step" and self.library != "linear":
            raise ParameterError("the 'step' method fits the linear model only; use compare_libraries "
                                 "or a SINDy method for the cubic library")
        lo, hi = (float(b) for b in self.wn_bounds)
        if not 0 < lo < hi:
            raise ParameterError(f"wn_bounds must satisfy 0 < low < high, got {self.wn_bounds!r}")
        if self.xi is not None and not (isinstance(self.xi, (int, float)) and 0 < self.xi < 1):
            raise ParameterError(f"xi must be in (0, 1) to be held fixed, got {self.xi!r}")
        if self.xi is not None and self.method != "step":
            raise ParameterError("a fixed xi is available for the 'step' method only")
        if not self.max_shift >= 0:
            raise ParameterError(f"max_shift must be >= 0 s, got {self.max_shift!r}")

    def fit(self, trajectories):
        """Fit to a list of :class:`Trajectory` (or ``(t, x)`` pairs); returns ``self``.

        Raises
        ------
        NotEnoughDataError
            Too few samples for the parameters.
        """
        self._validate()
        trajs = _as_trajectories(trajectories)
        with one_blas_thread():
            return self._fit(trajs)

    def _fit(self, trajs):
        nan = float("nan")
        self.n_trajectories_ = len(trajs)
        self.n_samples_ = int(sum(tr.used.sum() for tr in trajs))
        cubic = self.library == "cubic"
        if self.method == "step":
            r = _fit_step(trajs, refine_switches=self.refine_switches, max_shift=float(self.max_shift),
                          wn_bounds=tuple(float(b) for b in self.wn_bounds),
                          xi_fixed=None if self.xi is None else float(self.xi))
            self.wn_, self.xi_ = r["wn"], r["xi"]
            self.wn_sd_, self.xi_sd_ = r["wn_sd"], r["xi_sd"]
            self.cov_ = r["cov"]
            self.steps_ = r["steps"]
            self.steps_sd_ = r["steps_sd"]
            self.initial_targets_ = r["initial_targets"]
            self.switches_ = r["switches"]
            self.rmse_ = r["rmse"]
            self.converged_ = r["converged"]
            self.model_ = None
        else:
            fitter = {"discrete": _fit_discrete, "weak": _fit_weak,
                      "finite_difference": _fit_finite_difference}[self.method]
            r = fitter(trajs, cubic=cubic)
            self.wn_, self.xi_ = r["wn"], r["xi"]
            self.wn_sd_ = self.xi_sd_ = nan
            self.cov_ = np.full((2, 2), nan)
            self.steps_, self.initial_targets_, self.switches_ = [], [], []
            self.steps_sd_ = []
            self.rmse_ = nan
            self.converged_ = bool(np.isfinite(r["wn"]) and np.isfinite(r["xi"]))
            self.model_ = r["model"]
        wn, xi = self.wn_, self.xi_
        self.coef_ = {"x": -wn**2, "x'": -2 * xi * wn}
        if cubic:
            self.coef_["x^3"] = r.get("c3")
        self.equation_ = (f"x'' = {-wn**2:.4g} x {-2 * xi * wn:+.4g} x' + {wn**2:.4g} u"
                          f"   (wn = {wn:.4g} rad/s, xi = {xi:.3g})")
        if self.method != "step":
            self.equation_ = r["equation"] + f"   (wn = {wn:.4g} rad/s, xi = {xi:.3g})"
        return self

    def predict(self, trajectories):
        """``"step"``: the fitted response on each of the trajectories passed to ``fit``."""
        if self.method != "step":
            raise ParameterError("predict is available for the 'step' method only")
        trajs = _as_trajectories(trajectories)
        if len(trajs) != len(self.steps_):
            raise ParameterError("predict takes the trajectories that were fitted (their targets are fitted)")
        sigma = self.xi_ * self.wn_
        wd = self.wn_ * np.sqrt(1 - self.xi_**2)
        out = []
        for tr, sw in zip(trajs, self.switches_):
            A = _design(tr, sigma, wd, sw)
            m = tr.used
            c, *_ = np.linalg.lstsq(A[m], tr.x[m], rcond=None)
            out.append(A @ c)
        return out


# -------------------------------------------------------- library choice
@dataclass(frozen=True)
class LibraryComparison:
    """Linear against cubic stiffness, by BIC and held-out one-step error.

    Attributes
    ----------
    chosen : str
        ``"linear"`` or ``"cubic"``.
    bic_linear, bic_cubic : float
        Bayesian information criteria of the discrete map's one-step residuals.
    heldout_linear, heldout_cubic : float
        Root-mean-square held-out one-step error (mm), folds of the constant-target windows.
    cubic_coefficient : float
        Coefficient of ``x^3`` in the continuous equation for ``x''`` (1/(mm^2 s^2));
        negative when the tissue stiffens with displacement.
    equations : dict
        The identified equation of each library.
    """

    chosen: str
    bic_linear: float
    bic_cubic: float
    heldout_linear: float
    heldout_cubic: float
    cubic_coefficient: float
    equations: dict = field(default_factory=dict)


def _map_rows(wins, gid, n_groups, cubic):
    """Regressors and targets of the discrete map, each window less its means (its constant absorbed):
    ``x[k]`` and ``x[k-1]`` once per rate group (each group its own linear dynamics), ``x[k]^3`` shared."""
    rows, ys = [], []
    for (_, x), g in zip(wins, gid):
        cols = np.zeros((x.size - 2, 2 * n_groups + (1 if cubic else 0)))
        cols[:, 2 * g], cols[:, 2 * g + 1] = x[1:-1], x[:-2]
        if cubic:
            cols[:, -1] = x[1:-1] ** 3
        rows.append(cols - cols.mean(axis=0))
        ys.append(x[2:] - x[2:].mean())
    return rows, ys


def _map_fit(rows, ys):
    opt = _stlsq()
    opt.fit(np.vstack(rows), np.concatenate(ys)[:, None])
    return np.asarray(opt.coef_)[0]


def _compare(trajs, folds, groups):
    wins, gid = [], []
    for tr, g in zip(trajs, groups):
        w = _windows([tr], 4)
        wins += w
        gid += [g] * len(w)
    if len(wins) < 2 * folds:
        raise NotEnoughDataError(f"{len(wins)} constant-target windows cannot be split into {folds} folds for "
                                 "the library comparison; give more gestures", found=len(wins), needed=2 * folds)
    dts = np.concatenate([np.diff(t) for t, _ in wins])
    dt = float(np.median(dts))
    if np.max(np.abs(dts - dt)) > 1e-3 * dt:
        raise ParameterError("the discrete map needs a constant frame interval")
    labels = sorted(set(gid), key=str)
    gid = np.array([labels.index(g) for g in gid])
    G = len(labels)
    fits = {}
    idx = np.arange(len(wins))
    for cubic in (False, True):
        rows, ys = _map_rows(wins, gid, G, cubic)
        a = _map_fit(rows, ys)
        resid = np.concatenate(ys) - np.vstack(rows) @ a
        # held out: folds of windows (gestures), so that every group is in every fold's training set;
        # a test window's own constant is fitted (it is the unknown target), the dynamics are not
        errs = []
        for k in range(folds):
            train = idx % folds != k
            a_k = _map_fit([rows[i] for i in idx[train]], [ys[i] for i in idx[train]])
            errs += [ys[i] - rows[i] @ a_k for i in idx[~train]]
        e = np.concatenate(errs)
        fits[cubic] = dict(a=a, resid=resid, heldout=float(np.sqrt(np.mean(e ** 2))))
    n = fits[False]["resid"].size

    def bic(resid, k):
        return float(n * np.log(np.mean(resid**2) + 1e-300) + k * np.log(n))

    k_lin = 2 * G + len(wins)        # each group's dynamics, each window's constant
    b_lin, b_cub = bic(fits[False]["resid"], k_lin), bic(fits[True]["resid"], k_lin + 1)
    h_lin, h_cub = fits[False]["heldout"], fits[True]["heldout"]
    chosen = "cubic" if (b_lin - b_cub > 10.0 and h_cub < h_lin) else "linear"
    # the continuous x^3 coefficient: the map's x^3 term over each group's input gain, times the
    # group's wn^2 (the ZOH map's), averaged over the groups by their samples
    a = fits[True]["a"]
    c3s, weights = [], []
    for j in range(G):
        a1, a2 = a[2 * j], a[2 * j + 1]
        wn, _ = _continuous_from_discrete(a1, a2, dt)
        gain = 1.0 - a1 - a2
        if np.isfinite(wn) and gain != 0:
            c3s.append(a[-1] / gain * wn**2)
            weights.append(sum(wins[i][1].size - 2 for i in np.flatnonzero(gid == j)))
    c3 = float(np.average(c3s, weights=weights)) if c3s else float("nan")

    def equation(cubic):
        c = fits[cubic]["a"]
        per = [f"{c[2 * j]:.4g} x[k] + {c[2 * j + 1]:.4g} x[k-1]" for j in range(G)]
        body = per[0] if G == 1 else "; ".join(f"{lab}: {p}" for lab, p in zip(labels, per))
        return f"x[k+1] = {body}" + (f" + {c[-1]:.4g} x[k]^3" if cubic else "") + " + c_j"

    return LibraryComparison(chosen=chosen, bic_linear=b_lin, bic_cubic=b_cub, heldout_linear=h_lin,
                             heldout_cubic=h_cub, cubic_coefficient=c3,
                             equations={"linear": equation(False), "cubic": equation(True)})


def compare_libraries(trajectories, *, folds=5, groups=None):
    """Whether the data support a cubic stiffness term ``x^3`` beyond the linear model.

    Parameters
    ----------
    trajectories : list of Trajectory
        Constant frame interval (the discrete map is used).
    folds : int
        Folds of the constant-target windows (the gestures) for the held-out error.
    groups : sequence, optional
        A rate group per trajectory. Both libraries then give each group its own linear
        dynamics (the model's ``wn`` changes with rate) and the cubic one adds one shared
        ``x^3`` term: pooled over rates with one ``wn``, a cubic term would stand in for
        the rate's effect on stiffness, larger displacements going with slower rates.

    Returns
    -------
    LibraryComparison
        ``chosen = "cubic"`` only if BIC is lower by more than 10 (very strong
        evidence on Kass & Raftery's scale) and the held-out error is lower too.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> t = np.arange(0, 0.4, 1 / 60)
    >>> from lipcal.model.response import piecewise_response
    >>> trajs = [Trajectory(t, piecewise_response(t, xi=0.3, wn=35, switch_times=[0], targets=[u], x0=1.0)
    ...          + rng.normal(0, 0.02, t.size)) for u in rng.uniform(2, 8, 20)]
    >>> compare_libraries(trajs).chosen
    'linear'
    """
    trajs = _as_trajectories(trajectories)
    folds = int(folds)
    if folds < 2:
        raise ParameterError(f"folds must be >= 2, got {folds}")
    groups = [0] * len(trajs) if groups is None else list(groups)
    if len(groups) != len(trajs):
        raise ParameterError(f"{len(groups)} groups for {len(trajs)} trajectories; give one per trajectory")
    with one_blas_thread():
        return _compare(trajs, folds, groups)
