"""The improved optical flow: lip points followed robustly, drift-free and in the face's frame.

Plain pyramidal Lucas-Kanade (LK) on six lip points fails in known ways: a point
on a weak edge slides along it, an occluded point (a hand, the tongue) is
dragged away, errors add up frame after frame (drift), head motion is mixed into
lip motion, and frame-to-frame jitter makes speeds noisy. :class:`LipFlow` fixes
each of these, each in a way that can be measured (``tools/bench_track.py``):

* **forward-backward check** (Kalal, Mikolajczyk & Matas 2010): every tracked
  point is tracked back to the previous frame; points that do not come back to
  within ``fb_max`` pixels are rejected (:func:`track_points`);
* **median flow**: each lip point carries a dense grid of helper points on the
  lip tissue beside it (a corner, a row of them along the corner-to-corner line,
  so that the opening lower lip cannot drag it down); its motion is the median of the helpers' motions that
  pass the check (:func:`robust_displacement`), and the share that passed and
  their spread give the point's confidence;
* **drift correction**: every frame the helpers are also registered directly to
  the reference appearance (frame 0), starting from the frame-to-frame estimate;
  where that registration is consistent (forward-backward) it replaces the
  chained estimate, so errors do not accumulate;
* **head-motion compensation**: rigid skin points away from the mouth (nose and
  upper cheeks) are tracked the same way and a similarity transform (rotation,
  scale, translation; RANSAC) maps the reference face to the current one
  (:func:`fit_similarity`); lip motion is expressed in the reference face's frame;
* **temporal smoothing that keeps peaks**: a constant-velocity Kalman filter with
  a Rauch-Tung-Striebel smoother (:func:`rts_smooth`), weighting each frame by its
  confidence and bridging rejected frames;
* **large motion**: each frame, pyramidal LK first starts from a motion model's
  prediction (the head's motion and the lips' own last motion) and is kept where
  every point's helpers pass the forward-backward check; where one does not (on
  the sample videos about 55% of the frames, mostly the corners), DIS dense flow
  on the mouth's crop predicts the lip motion (the lips of fast speech move tens
  of px per frame) and LK refines it (``dense_fallback``);
* **corners**: a mouth corner is where the lip contours meet, not a point of
  tissue (when the lips spread or part, the tissue the flow follows slides away
  from it), so each frame the corners are re-located by matching the reference
  frame's intensity profiles along and across the corner line (normalised
  cross-correlation, searching a tenth of the mouth width along the line and a
  fiftieth across it around the flow's estimate; the flow itself goes on from its
  own estimate, so a wrong match cannot accumulate);
* **outer points**: the same profile match, across the corner line through each
  outer point (skin to vermilion border), re-locates the outer points each frame
  (output only; mouths at least 40 px wide): after a fast closure their chained
  flow can be confidently wrong by 2-3 px for many frames;
* **shape**: the inner points of closed lips are snapped to the seam on the
  middle column where that moves them by little (:func:`refine_inner_edges`; the
  edges of open lips, ambiguous between the lip's dark inner line, the teeth and
  the dark gap, only with ``edge_refine_open``, see ``edge_refine``), the four
  middle points stay on the face's midline (their reference place moved by the
  head's motion, along the corner-to-corner line; a lagging corner no longer
  pulls them sideways), and the vertical order (outer above inner, inner points
  never crossed) is enforced.

Each plain method (LK alone, DIS, RLOF) drifts or loses the inner points within a
few gestures; DIS follows the large, fast lip motion of speech (tens of px per frame,
teeth appearing) where LK's windows lose it, and LK is more precise where it holds.
So LK with the forward-backward check follows the lips where it holds, DIS on the
mouth's crop predicts the motion where it does not (LK refines it), and the reference
registration removes drift. The tunables are in
:class:`~lipcal.tracking.settings.LipFlowSettings`; the measurements behind the design
are in docs/design/tracker.md, its accuracy and speed in docs/quality.md.

Examples
--------
>>> import numpy as np, cv2
>>> from lipcal.tracking.flow import track_points
>>> rng = np.random.default_rng(0)
>>> a = cv2.GaussianBlur((rng.random((80, 80)) * 255).astype(np.uint8), (0, 0), 1.5)
>>> b = np.roll(a, (1, 2), axis=(0, 1))            # content moves 2 px right, 1 px down
>>> res = track_points(a, b, np.array([[40.0, 40.0], [30.0, 50.0]]))
>>> np.round(res.points - [[40.0, 40.0], [30.0, 50.0]], 1).tolist(), res.ok.tolist()
([[2.0, 1.0], [2.0, 1.0]], [True, True])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .settings import LipFlowSettings

__all__ = [
    "PointTrack",
    "FlowStep",
    "track_points",
    "robust_displacement",
    "fit_similarity",
    "apply_similarity",
    "invert_similarity",
    "rts_smooth",
    "refine_inner_edges",
    "LipFlow",
    "LipFlowSettings",
]


@dataclass(frozen=True)
class PointTrack:
    """Points tracked from one image to another.

    Attributes
    ----------
    points : ndarray, (n, 2)
        Positions in the second image.
    fb_error : ndarray, (n,)
        Forward-backward error (px): distance between the start and the point
        tracked forward and back again (inf where LK failed).
    residual : ndarray, (n,)
        LK's mean absolute intensity difference over the window (grey levels).
    ok : ndarray of bool, (n,)
        Tracked, inside the image, and ``fb_error <= fb_max``.
    """

    points: np.ndarray
    fb_error: np.ndarray
    residual: np.ndarray
    ok: np.ndarray


@dataclass(frozen=True)
class FlowStep:
    """What :meth:`LipFlow.update` found in one frame.

    Attributes
    ----------
    points : ndarray, (6, 2)
        Lip points in image pixels (not smoothed).
    conf : ndarray, (6,)
        Confidence of each point in [0, 1].
    head : ndarray, (2, 3)
        Similarity transform from the reference face to this frame's face.
    head_conf : float
        Share of the skin points that agree with ``head`` (0 when there were too few).
    drift_corrected : ndarray of bool, (6,)
        Whether the point was re-registered to the reference appearance.
    """

    points: np.ndarray
    conf: np.ndarray
    head: np.ndarray
    head_conf: float
    drift_corrected: np.ndarray


def _as_gray(image, name):
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ParameterError(f"{name} must be a 2-D uint8 gray image, got shape {img.shape} {img.dtype}")
    return img


def _lk_params(win, levels):
    import cv2

    return dict(winSize=(int(win), int(win)), maxLevel=int(levels),
                criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))


def track_points(prev, nxt, points, *, init=None, win=15, levels=3, fb_max=1.0, back_init=None):
    """Pyramidal LK from ``prev`` to ``nxt`` with a forward-backward check.

    Parameters
    ----------
    prev, nxt : ndarray (h, w) uint8
        Gray images (or pyramids from ``cv2.buildOpticalFlowPyramid`` as lists).
    points : ndarray, (n, 2)
        Positions in ``prev``.
    init : ndarray, (n, 2), optional
        Initial guess of the positions in ``nxt`` (default: the same positions).
    win : int, optional
        LK window side (px).
    levels : int, optional
        Pyramid levels above the full image.
    fb_max : float, optional
        Largest forward-backward error accepted (px).
    back_init : ndarray, optional
        Initial guess for the backward pass (default ``points``).

    Returns
    -------
    PointTrack
    """
    import cv2

    if not isinstance(prev, (list, tuple)):
        prev = _as_gray(prev, "prev")
        nxt = _as_gray(nxt, "nxt")
        shape = prev.shape
    else:
        shape = prev[0].shape[:2]
    p0 = np.ascontiguousarray(np.asarray(points, np.float32).reshape(-1, 1, 2))
    n = p0.shape[0]
    if n == 0:
        empty = np.zeros((0, 2))
        return PointTrack(empty, np.zeros(0), np.zeros(0), np.zeros(0, bool))
    params = _lk_params(win, levels)
    flags = 0
    p1 = None
    if init is not None:
        p1 = np.ascontiguousarray(np.asarray(init, np.float32).reshape(-1, 1, 2))
        flags = cv2.OPTFLOW_USE_INITIAL_FLOW
    p1, st1, err1 = cv2.calcOpticalFlowPyrLK(prev, nxt, p0, p1, flags=flags, **params)
    pb = np.ascontiguousarray(np.asarray(back_init, np.float32).reshape(-1, 1, 2)
                               if back_init is not None else p0.copy())
    pb, st2, _ = cv2.calcOpticalFlowPyrLK(nxt, prev, p1, pb, flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **params)
    p1 = p1.reshape(-1, 2).astype(np.float64)
    fb = np.linalg.norm(pb.reshape(-1, 2) - p0.reshape(-1, 2), axis=1).astype(np.float64)
    good = (st1.ravel() == 1) & (st2.ravel() == 1) & np.all(np.isfinite(p1), axis=1)
    fb = np.where(good, fb, np.inf)
    h, w = shape
    inside = (p1[:, 0] >= 0) & (p1[:, 1] >= 0) & (p1[:, 0] <= w - 1) & (p1[:, 1] <= h - 1)
    ok = good & inside & (fb <= fb_max)
    # LK leaves the error of a point it lost unset (any bits, a signalling NaN among them,
    # whose cast would raise a floating-point warning): inf there.
    res = err1.ravel().copy()
    res[st1.ravel() != 1] = np.inf
    return PointTrack(points=p1, fb_error=fb, residual=res.astype(np.float64), ok=ok)


def robust_displacement(displacements, ok, *, spread_scale=0.5):
    """Median displacement of the accepted helper points, with a confidence.

    Parameters
    ----------
    displacements : ndarray, (m, 2)
    ok : ndarray of bool, (m,)
    spread_scale : float, optional
        Spread (median absolute deviation, px) at which the confidence falls to 1/e.

    Returns
    -------
    median : ndarray, (2,)
        NaN when no helper was accepted.
    conf : float
        ``share accepted * exp(-(spread / spread_scale)^2)``.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.array([[1.0, 0.0], [1.1, 0.0], [0.9, 0.1], [9.0, 9.0]])
    >>> med, conf = robust_displacement(d, np.array([True, True, True, False]))
    >>> np.round(med, 2).tolist(), round(conf, 2)
    ([1.0, 0.0], 0.72)
    """
    d = np.asarray(displacements, np.float64).reshape(-1, 2)
    ok = np.asarray(ok, bool).ravel()
    if d.shape[0] == 0 or not ok.any():
        return np.full(2, np.nan), 0.0
    good = d[ok]
    med = np.median(good, axis=0)
    spread = float(np.median(np.linalg.norm(good - med, axis=1)))
    conf = ok.mean() * np.exp(-(spread / spread_scale) ** 2)
    return med, float(conf)


def robust_groups(displacements, ok, cuts, *, spread_scale=0.5):
    """:func:`robust_displacement` of each group ``cuts[k]:cuts[k + 1]`` at once (the same numbers).

    Returns medians ``(G, 2)`` (NaN where a group has no accepted helper; the dtype of
    ``displacements``) and confidences ``(G,)``. The medians are taken by sorting
    the groups padded with inf, so one call replaces a Python loop over the points.
    """
    d = np.asarray(displacements)
    cuts = np.asarray(cuts)
    sizes = np.diff(cuts)
    m = int(sizes.max()) if sizes.size else 0
    col = np.arange(m)
    valid = col[None, :] < sizes[:, None]
    idx = np.minimum(cuts[:-1, None] + col[None, :], max(d.shape[0] - 1, 0))
    okg = np.asarray(ok, bool)[idx] & valid
    cnt = okg.sum(axis=1)
    rows = np.arange(sizes.size)
    lo, hi = np.maximum((cnt - 1) // 2, 0), np.maximum(cnt // 2, 0)

    def median(values):  # (G, m[, 2]) -> (G[, 2]); rows without a value give garbage (masked below)
        v = np.sort(np.where(okg[(...,) + (None,) * (values.ndim - 2)], values, np.inf), axis=1)
        return (v[rows, lo] + v[rows, hi]) / 2

    dg = d[idx]
    with np.errstate(invalid="ignore", over="ignore"):
        med = median(dg)
        spread = median(np.sqrt(((dg - med[:, None, :]) ** 2).sum(axis=-1)))
    have = cnt > 0
    med = np.where(have[:, None], med, np.nan)
    # (scalar exp, as robust_displacement takes it: numpy's vector exp may differ in the last bit)
    conf = np.array([float(c) / float(n) * np.exp(-(float(sp) / spread_scale) ** 2) if c else 0.0
                     for c, n, sp in zip(cnt, sizes, spread)])
    return med, conf


def fit_similarity(src, dst, *, threshold=1.0):
    """Similarity transform (rotation, uniform scale, translation) from ``src`` to ``dst``, RANSAC.

    Returns
    -------
    M : ndarray, (2, 3)
        ``dst ~ M @ [x, y, 1]``; the identity when fewer than 3 point pairs are given
        or no transform is found.
    inliers : ndarray of bool, (n,)

    Examples
    --------
    >>> import numpy as np
    >>> src = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0], [5.0, 3.0]])
    >>> M, inl = fit_similarity(src, src + [2.0, -1.0])
    >>> np.round(M, 3).tolist()
    [[1.0, 0.0, 2.0], [0.0, 1.0, -1.0]]
    """
    import cv2

    src = np.asarray(src, np.float64).reshape(-1, 2)
    dst = np.asarray(dst, np.float64).reshape(-1, 2)
    eye = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    if src.shape[0] < 3:
        return eye, np.zeros(src.shape[0], bool)
    M, inl = cv2.estimateAffinePartial2D(src.astype(np.float32), dst.astype(np.float32), method=cv2.RANSAC,
                                         ransacReprojThreshold=float(threshold), maxIters=200,
                                         confidence=0.995, refineIters=10)
    if M is None:
        return eye, np.zeros(src.shape[0], bool)
    inl = inl.ravel().astype(bool)
    if inl.sum() >= 3:  # least-squares refit on the inliers (float64)
        M = _similarity_lsq(src[inl], dst[inl])
    return M, inl


def _similarity_lsq(src, dst):
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - ms, dst - md
    den = (a ** 2).sum()
    if den <= 1e-12:
        return np.array([[1.0, 0.0, md[0] - ms[0]], [0.0, 1.0, md[1] - ms[1]]])
    p = (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]).sum() / den
    q = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum() / den
    R = np.array([[p, -q], [q, p]])
    t = md - R @ ms
    return np.hstack([R, t[:, None]])


def apply_similarity(M, points):
    """Map ``(n, 2)`` points by a ``(2, 3)`` transform."""
    p = np.asarray(points, np.float64).reshape(-1, 2)
    return p @ np.asarray(M)[:, :2].T + np.asarray(M)[:, 2]


def invert_similarity(M):
    """Inverse of a ``(2, 3)`` similarity (or affine) transform."""
    M = np.asarray(M, np.float64)
    A = np.linalg.inv(M[:, :2])
    return np.hstack([A, (-A @ M[:, 2])[:, None]])


# ------------------------------------------------------------- smoothing
def rts_smooth(z, *, dt=1.0, meas_sd=0.15, accel_sd=None, weights=None):
    """Constant-velocity Kalman filter and Rauch-Tung-Striebel smoother, column by column.

    The state of each column is (position, velocity), driven by white acceleration
    noise of spectral density ``accel_sd**2``; a measurement's standard deviation is
    ``meas_sd / sqrt(weight)``, and a frame of weight 0 (or NaN) is bridged.

    Parameters
    ----------
    z : ndarray, (n,) or (n, k)
        Measurements.
    dt : float, optional
        Time step (s, or 1 for frames).
    meas_sd : float, optional
        Standard deviation of a full-weight measurement.
    accel_sd : float, optional
        Acceleration noise, in units of ``z`` per ``dt**1.5``. The default,
        ``20 * meas_sd / dt**1.5``, is set by the lip model: a gesture of s = 10 px
        at wn = 31 rad/s (the default profile) accelerates by s wn^2, about 10 px per
        frame^2 at 30 fps, so the process noise must allow accelerations of that
        order. The smoother then removes jitter and bridges rejected frames but
        leaves the peaks of real gestures (tests: a step response keeps its peak
        within 3%).
    weights : ndarray, (n,) or (n, k), optional
        Per-measurement weights in [0, 1] (confidence); default all 1.

    Returns
    -------
    ndarray, the shape of ``z``
        Smoothed positions (NaN only where a column has no measurement at all).

    Examples
    --------
    >>> import numpy as np
    >>> z = np.r_[np.zeros(10), np.ones(10)] + np.random.default_rng(0).normal(0, 0.05, 20)
    >>> s = rts_smooth(z, meas_sd=0.05)
    >>> round(float(s[:8].mean()), 1), round(float(s[12:].mean()), 1)
    (0.0, 1.0)
    """
    z = np.asarray(z, np.float64)
    one = z.ndim == 1
    if z.ndim == 0 or z.shape[0] == 0 or z.size == 0:
        return z.copy()
    Z = z.reshape(len(z), -1)
    n, k = Z.shape
    if not (np.isfinite(meas_sd) and meas_sd > 0):
        raise ParameterError(f"meas_sd must be positive, got {meas_sd!r}")
    q = (20.0 * meas_sd / dt ** 1.5) if accel_sd is None else float(accel_sd)
    W = np.ones_like(Z) if weights is None else np.broadcast_to(np.asarray(weights, np.float64).reshape(n, -1),
                                                                Z.shape).copy()
    W = np.where(np.isfinite(Z) & np.isfinite(W), np.clip(W, 0.0, 1.0), 0.0)
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = q * q * np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
    out = np.full_like(Z, np.nan)
    has = W > 1e-6
    cols = np.nonzero(has.any(axis=0))[0]
    if cols.size:
        out[:, cols] = _rts_columns(Z[:, cols], W[:, cols], has[:, cols], F, Q, meas_sd, dt)
    return out.reshape(z.shape) if not one else out[:, 0]


def _rts_columns(Z, W, has, F, Q, meas_sd, dt):
    """:func:`rts_smooth` of columns that each have a measurement, all columns at once.

    State (c, 2) and covariance (c, 2, 2); each column starts from its first
    measurement (and is predicted, unmeasured, from the first row on).
    """
    n, c = Z.shape
    Zc = np.where(has, Z, 0.0)
    first = np.argmax(has, axis=0)
    ar = np.arange(c)
    x = np.stack([Zc[first, ar], np.zeros(c)], axis=1)
    P = np.zeros((c, 2, 2))
    P[:, 0, 0] = meas_sd ** 2 / np.maximum(W[first, ar], 1e-6)
    P[:, 1, 1] = (10 * meas_sd / dt) ** 2 + 1e6
    xs_f = np.zeros((n, c, 2))
    Ps_f = np.zeros((n, c, 2, 2))
    xs_p = np.zeros((n, c, 2))
    Ps_p = np.zeros((n, c, 2, 2))
    for i in range(n):
        if i > 0:
            x = x @ F.T
            P = F @ P @ F.T + Q
        xs_p[i], Ps_p[i] = x, P
        upd = has[i]
        if upd.any():
            r = meas_sd ** 2 / W[i, upd]
            K = P[upd, :, 0] / (P[upd, 0, 0] + r)[:, None]
            x[upd] = x[upd] + K * (Zc[i, upd] - x[upd, 0])[:, None]
            P[upd] = P[upd] - K[:, :, None] * P[upd, 0, :][:, None, :]
        xs_f[i], Ps_f[i] = x, P
    xs = xs_f.copy()
    for i in range(n - 2, -1, -1):
        C = Ps_f[i] @ F.T @ np.linalg.inv(Ps_p[i + 1])
        xs[i] = xs_f[i] + (C @ (xs[i + 1] - xs_p[i + 1])[:, :, None])[:, :, 0]
    return xs[:, :, 0]


# ------------------------------------------------------------ inner edges
def refine_inner_edges(gray, points, *, radius=3.0, min_step=6.0, half_width=2, closed_gap=2.5):
    """Inner lip edges on the mouth's middle column, to sub-pixel precision.

    Along the column through the inner points (averaged over ``2 * half_width + 1``
    columns), between the outer points, the intensity profile is searched within
    ``radius`` px of each inner point: the upper inner edge is where the profile
    steps from the lip into the opening, the lower where it steps back (a dark
    opening or bright teeth, whichever is stronger). An edge's position is the
    centroid of the profile's forward differences over the step, which is exact for
    an edge blurred over a pixel (a camera's pixel integrates the light falling on
    it). The search window is small (a few px around the tracked estimate) so that
    teeth and the tongue do not capture the points; of the two readings (dark
    opening, bright teeth) the one nearer the tracked estimate is taken. Edges closer than
    ``closed_gap`` are the two sides of the seam of closed lips: both points go to
    the seam's darkest row.

    Parameters
    ----------
    gray : ndarray (h, w) uint8
    points : ndarray (6, 2)
        Current estimate of the six points.
    radius : float
        Search half-range around each inner point (px).
    min_step : float
        Smallest step (grey levels) taken as an edge.
    closed_gap : float
        Edges closer than this (px) are the two sides of the dark seam of closed
        lips; both points then go to the seam's darkest row (sub-pixel).

    Returns
    -------
    upper_y, lower_y : float
        Refined rows of the inner points (the inputs where not ok).
    ok : bool
        Whether both edges were found.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.full((40, 40), 150, np.uint8)
    >>> img[18:23] = 40                          # a dark opening, rows 18-22
    >>> img[17] = 95                             # the upper edge covers half of row 17
    >>> pts = np.array([[10, 20], [30, 20], [20, 10], [20, 17.0], [20, 24.0], [20, 30]], float)
    >>> [round(v, 2) if isinstance(v, float) else v for v in refine_inner_edges(img, pts)]
    [17.0, 22.5, True]
    """
    img = np.asarray(gray)
    p = np.asarray(points, np.float64)
    xm = int(round(0.5 * (p[3, 0] + p[4, 0])))
    top = int(np.floor(p[2, 1])) + 1
    bot = int(np.ceil(p[5, 1])) - 1
    h, w = img.shape
    x0, x1 = max(0, xm - half_width), min(w, xm + half_width + 1)
    top, bot = max(0, top), min(h - 1, bot)
    if bot - top < 3 or x1 <= x0:
        return p[3, 1], p[4, 1], False
    prof = img[top:bot + 1, x0:x1].astype(np.float64).mean(axis=1)
    d = np.diff(prof)                        # d[j] sits at row top + j + 0.5
    pos = top + np.arange(d.size) + 0.5

    def edge(y, sign):
        """Centroid of the lobe of sign*d (> 0) whose peak is nearest y among the strong ones."""
        idx = np.nonzero(np.abs(pos - y) <= radius)[0]
        if idx.size == 0:
            return None, 0.0
        v = sign * d
        vmax = v[idx].max()
        if vmax < min_step:
            return None, 0.0
        j = idx[int(np.argmax(v[idx]))]
        lo = j
        while lo - 1 >= 0 and v[lo - 1] > 0 and j - lo < 2:
            lo -= 1
        hi = j
        while hi + 1 < v.size and v[hi + 1] > 0 and hi - j < 2:
            hi += 1
        seg = v[lo:hi + 1]
        return float((pos[lo:hi + 1] * seg).sum() / seg.sum()), float(seg.sum())

    best = None
    for sign in (1.0, -1.0):                  # +1: a dark opening, -1: bright teeth
        yu, su = edge(p[3, 1], -sign)
        yl, sl = edge(p[4, 1], sign)
        if yu is None or yl is None:
            continue
        dist = abs(yu - p[3, 1]) + abs(yl - p[4, 1])
        if best is None or dist < best[0]:
            best = (dist, yu, yl, min(su, sl), sign)
    if best is None or best[3] < min_step:
        return p[3, 1], p[4, 1], False
    _, yu, yl, _, sign = best
    # Close edges around a dark band are the two sides of the seam of closed lips: both on
    # the seam. Around a bright band (a rise above a fall) they are a narrow opening showing
    # the teeth, not a seam; the teeth's reading crossed (the fall above the rise) is a dark
    # band again, the seam's two sides taken the other way round.
    if (yl - yu < closed_gap) if sign > 0 else (yl < yu):
        j0 = int(np.clip(np.floor(min(yu, yl) - top), 0, prof.size - 1))
        j1 = int(np.clip(np.ceil(max(yu, yl) - top), j0, prof.size - 1))
        seg = prof[j0:j1 + 1]
        j = int(np.argmin(seg))
        y = top + j0 + j
        if 0 < j0 + j < prof.size - 1:
            c0, c1, c2 = prof[j0 + j - 1], prof[j0 + j], prof[j0 + j + 1]
            den = c0 - 2 * c1 + c2
            if den > 1e-9:
                y += float(np.clip(0.5 * (c0 - c2) / den, -0.5, 0.5))
        return float(y), float(y), True
    return yu, yl, True


# ---------------------------------------------------------------- tracker
# Which side of each lip point its helper grid lies on (vertical offsets allowed):
# +1 only below, -1 only above, 0 both; None: a row along the corner-to-corner line
# (the corners). The inner points take helpers on their own lip only, so the mouth
# opening never drags them; a corner's helpers lie on the corner line only, since a
# square around it has half of them on the lower lip, which drags it down as the mouth opens.
_SIDES = (None, None, 0, -1, 1, 0)


def _helper_offsets(radius, step, side, narrow, line=None):
    r = float(radius)
    if side is None:
        t = np.arange(-r, r + 1e-9, step / 2.0)
        return t[:, None] * np.asarray(line, np.float64)[None, :]
    xs = np.arange(-r, r + 1e-9, step)
    if narrow:
        xs = xs[np.abs(xs) <= r / 2 + 1e-9]
    if side < 0:
        ys = np.arange(-r, -0.99 * step + 1e-9, step)
    elif side > 0:
        ys = np.arange(step, r + 1e-9, step)
    else:
        ys = np.arange(-r, r + 1e-9, step)
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def _line_profile(gray, c, u, s, *, half=1.0, nperp=3):
    """Mean intensity at ``c + s * u`` (bilinear), averaged over ``nperp`` parallel lines ``half`` px either side."""
    import cv2

    offs = np.arange(nperp) * (2.0 * half / max(nperp - 1, 1)) - half
    xs = (c[0] + s[:, None] * u[0] - offs[None, :] * u[1]).astype(np.float32)
    ys = (c[1] + s[:, None] * u[1] + offs[None, :] * u[0]).astype(np.float32)
    v = cv2.remap(gray, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return v.mean(axis=1, dtype=np.float64)


def _profile_shift(profile, template, step, min_ncc):
    """Shift (px) of ``template`` inside the longer ``profile`` by normalised cross-correlation.

    ``profile`` has ``m`` extra samples of ``step`` px on each side; the shift is in
    ``(-m, m) * step``, refined to sub-sample by a parabola. Returns ``(shift, ok)``:
    not ok where the template is flat (under 1 grey level sd), the best correlation is
    below ``min_ncc``, or the best shift is at the end of the range (the match may lie beyond it).
    """
    import cv2

    m = (profile.size - template.size) // 2
    if template.std() < 1.0:   # a flat reference (no corner to see): nothing to match
        return 0.0, False
    # Zero-mean normalised cross-correlation of the template at every shift (OpenCV, one row).
    sc = cv2.matchTemplate(profile.astype(np.float32)[None, :], template.astype(np.float32)[None, :],
                           cv2.TM_CCOEFF_NORMED).ravel().astype(np.float64)
    j = int(np.argmax(sc))
    if sc[j] < min_ncc or j == 0 or j == sc.size - 1:
        return 0.0, False
    d = (j - m) * step
    den = sc[j - 1] - 2 * sc[j] + sc[j + 1]
    if den < -1e-12:
        d += step * 0.5 * (sc[j - 1] - sc[j + 1]) / den
    return float(d), True


def _corner_frame(p):
    """``(u, n)``: unit vectors along the corner line of ``p`` and across it (down for a level mouth), or None."""
    length = float(np.linalg.norm(p[1] - p[0]))
    if length <= 1e-6:
        return None
    u = (p[1] - p[0]) / length
    return u, np.array([-u[1], u[0]])


MIN_DENSE_CROP = 16
"""Smallest side (px) of the crop handed to DIS (OpenCV refuses below 12)."""


def _grow_span(lo, hi, size, limit):
    """Widen ``[lo, hi)`` symmetrically to at least ``size`` inside ``[0, limit)``."""
    if limit <= size:
        return 0, int(limit)
    if hi - lo >= size:
        return int(lo), int(hi)
    need = size - (hi - lo)
    lo = lo - need // 2
    hi = lo + size
    if lo < 0:
        lo, hi = 0, size
    if hi > limit:
        lo, hi = limit - size, limit
    return int(lo), int(hi)


class LipFlow:
    """Frame-by-frame tracker of the six lip points (the improved optical flow; see the module).

    Parameters
    ----------
    settings : LipFlowSettings, optional
        Its tunables (:class:`~lipcal.tracking.settings.LipFlowSettings`); default the measured defaults.
    **changes
        Fields of the settings to change, e.g. ``LipFlow(dense=False)``.

    Attributes
    ----------
    settings : LipFlowSettings
    mouth_width_ : float
        Corner-to-corner distance at :meth:`start` (px): the unit of the settings given in mouth widths.
    n_dense_ : int
        Frames since :meth:`start` in which the dense step ran.
    takes_level_matched_frames : bool
        Class attribute: whether :func:`lipcal.tracking.track.track_video` may hand
        :meth:`update` frames whose grey level it rescaled to the start frame's where
        the light changed (:func:`lipcal.tracking.face.match_level`). True here.

    Notes
    -----
    Call :meth:`start` with the first frame and its six points, then :meth:`update`
    with each following frame. All images are 2-D uint8 gray.

    Examples
    --------
    >>> from lipcal.tracking.flow import LipFlow
    >>> LipFlow(dense=False).settings.dense
    False
    """

    takes_level_matched_frames = True

    def __init__(self, settings=None, **changes):
        if settings is None:
            settings = LipFlowSettings()
        elif not isinstance(settings, LipFlowSettings):
            raise ParameterError(f"settings must be a LipFlowSettings, got {type(settings).__name__}")
        self.settings = settings.replace(**changes) if changes else settings
        self.dis_ = None
        self.dis_settings_ = None   # (neither is reset by start)

    # -- set up
    def start(self, gray, points, *, skin_points=None):
        """Take ``gray`` as the reference frame with lip ``points`` (6, 2); returns self."""
        from .face import validate_points

        gray = _as_gray(gray, "gray")

        p = validate_points(points, shape=gray.shape)
        width = float(np.linalg.norm(p[1] - p[0]))
        self.mouth_width_ = width
        win = self.settings.win if self.settings.win is not None else max(9, min(21, int(round(width / 8.0)) | 1))
        self.win_ = int(win)
        radius = max(2.0, width / 12.0)
        step = max(1.0, radius / 2.0)
        line = (p[1] - p[0]) / max(width, 1e-9)
        sides = _SIDES if width >= self.settings.corner_row_min_width else (0,) * 2 + _SIDES[2:]
        self.offsets_ = [_helper_offsets(radius, step, side, narrow=k in (2, 3, 4, 5), line=line)
                         for k, side in enumerate(sides)]
        # All helpers in one array: helper j belongs to point owner_[j]; point k's are cuts_[k]:cuts_[k + 1].
        self.offsets_all_ = np.vstack(self.offsets_)
        self.owner_ = np.repeat(np.arange(6), [len(o) for o in self.offsets_])
        self.cuts_ = np.cumsum([0] + [len(o) for o in self.offsets_])
        self.ref_ = gray
        self.ref_points_ = p.copy()
        self.prev_ = gray
        self.points_ = p.copy()
        self.helpers0_ = [p[k] + self.offsets_[k] for k in range(6)]
        self.helpers0_all_ = p[self.owner_] + self.offsets_all_
        axis = p[1] - p[0]
        self.rest_gap_ = float(p[5, 1] - p[2, 1])
        self.mid_frac_ = np.array([float((p[k] - p[0]) @ axis) / float(axis @ axis) for k in range(6)])
        # Rigid skin points: nose and upper cheeks, a band above the mouth.
        if skin_points is None and self.settings.head_compensation:
            skin_points = self._find_skin_points(gray, p)
        self.skin0_ = np.zeros((0, 2)) if skin_points is None else np.asarray(skin_points, np.float64)
        self.skin_ = self.skin0_.copy()
        self.head_ = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        self.crop_ = None
        self.n_ = 1
        self.vel_ = np.zeros((6, 2))
        self.n_dense_ = 0
        u = (p[1] - p[0]) / width
        n = np.array([-u[1], u[0]])
        R = max(4.0, self.settings.corner_radius * width)
        self.corner_s_ = np.arange(-R, R + 1e-9, self.settings.corner_step)
        inside = min(R, max(self.settings.corner_inside * R, self.settings.corner_inside_min))
        self.corner_along_s_ = np.arange(-inside, R + 1e-9,
                                         self.settings.corner_step)
        # Reference profiles: left corner outward (-u) and across (n), right corner outward (+u) and across.
        sa, sc = self.corner_along_s_, self.corner_s_
        self.corner_prof_ = [(_line_profile(gray, p[0], -u, sa), _line_profile(gray, p[0], n, sc)),
                             (_line_profile(gray, p[1], u, sa), _line_profile(gray, p[1], n, sc))]
        # Outer points: profiles across the corner line, mostly outward (skin to vermilion border):
        # upper outer from -Ro (above) to outer_inside * Ro, lower outer the mirror image.
        Ro = max(4.0, self.settings.outer_radius * width)
        self.outer_s_ = (np.arange(-Ro, self.settings.outer_inside * Ro + 1e-9, self.settings.corner_step),
                         np.arange(-self.settings.outer_inside * Ro, Ro + 1e-9, self.settings.corner_step))
        self.outer_prof_ = (_line_profile(gray, p[2], n, self.outer_s_[0]),
                            _line_profile(gray, p[5], n, self.outer_s_[1]))
        return self

    def _match_profile(self, gray, p, k, direction, s0, template, gate):
        """Move ``p[k]`` (in place) along ``direction`` to where ``template`` (sampled at ``s0`` px) matches best.

        The search reaches ``gate`` mouth widths (at least 1 px) beyond either end of ``s0``
        (:func:`_profile_shift`; nothing moves where the match is weak or at the range's end).
        """
        st = self.settings.corner_step
        m = int(round(max(1.0, gate * self.mouth_width_) / st))
        s = np.arange(s0[0] - m * st, s0[-1] + m * st + 1e-9, st)
        d, ok = _profile_shift(_line_profile(gray, p[k], direction, s), template, st, self.settings.corner_min_ncc)
        if ok:
            p[k] = p[k] + d * direction

    def _refine_outer(self, gray, p):
        """Move the outer points of ``p`` (in place) across the corner line to where the reference profiles match."""
        frame = _corner_frame(p)
        if frame is None:
            return
        _, n = frame
        for j, k in enumerate((2, 5)):
            self._match_profile(gray, p, k, n, self.outer_s_[j], self.outer_prof_[j], self.settings.outer_gate)

    def _refine_corners(self, gray, p):
        """Move the corners of ``p`` (in place) to where the reference corner profiles match best."""
        frame = _corner_frame(p)
        if frame is None:
            return
        u, n = frame
        for gate, dirs, which in ((self.settings.corner_gate, (-u, u), 0), (self.settings.corner_perp_gate, (n, n), 1)):
            for k in (0, 1):
                self._match_profile(gray, p, k, dirs[k], (self.corner_along_s_, self.corner_s_)[which],
                                    self.corner_prof_[k][which], gate)

    def _dense_crop(self, helpers, shape):
        """``(x0, y0, x1, y1)``: the crop around the mouth that the dense step runs on.

        (Every dense backend uses this crop: DIS on a crop a few px off gives another field.)
        """
        w = self.mouth_width_
        h_img, w_img = shape
        mx, my = self.settings.dense_margin * w, (self.settings.dense_margin + 0.1) * w
        x0 = int(max(0, helpers[:, 0].min() - mx))
        x1 = int(min(w_img, helpers[:, 0].max() + mx + 1))
        y0 = int(max(0, helpers[:, 1].min() - my))
        y1 = int(min(h_img, helpers[:, 1].max() + my + 1))
        # DIS needs a crop of at least 12 px on a side: grow a tiny crop (a collapsed mouth on
        # a mistaken detection, a very small video) to MIN_DENSE_CROP within the image.
        x0, x1 = _grow_span(x0, x1, MIN_DENSE_CROP, w_img)
        y0, y1 = _grow_span(y0, y1, MIN_DENSE_CROP, h_img)
        return x0, y0, x1, y1

    def _dense_area(self, helpers, shape):
        x0, y0, x1, y1 = self._dense_crop(helpers, shape)
        return (x1 - x0) * (y1 - y0)

    def _dense_displacements(self, a, b, helpers, cuts):
        """Median DIS displacement of each point's helpers, on a crop around the mouth."""
        import cv2

        if self.dis_ is None:
            self.dis_ = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
            if self.settings.dense_finest_scale is not None:
                self.dis_.setFinestScale(int(self.settings.dense_finest_scale))
            self.dis_settings_ = (self.dis_.getFinestScale(), self.dis_.getPatchSize())
        x0, y0, x1, y1 = self._dense_crop(helpers, a.shape)
        fl = self.dis_.calc(np.ascontiguousarray(a[y0:y1, x0:x1]), np.ascontiguousarray(b[y0:y1, x0:x1]), None)
        # On a crop too small for its finest scale (longer side under ~46 px at scale 1) OpenCV
        # chooses the scales and patch again and keeps them in the object: every later field,
        # on any crop, would be computed at finest scale 0 (about 4x slower, and another field
        # than the settings give). Set back, each field depends on its own crop only.
        if (self.dis_.getFinestScale(), self.dis_.getPatchSize()) != self.dis_settings_:
            self.dis_.setFinestScale(self.dis_settings_[0])
            self.dis_.setPatchSize(self.dis_settings_[1])
        q = (helpers - [x0, y0]).astype(np.float32)
        v = cv2.remap(fl, q[:, 0].reshape(-1, 1), q[:, 1].reshape(-1, 1), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).reshape(-1, 2)
        return robust_groups(v, np.ones(v.shape[0], bool), cuts)[0]

    def _track(self, a, b, points, *, init=None, **kw):
        """track_points on the smallest crop that holds the points, their guesses and a margin."""
        pts = np.asarray(points, np.float64).reshape(-1, 2)
        if pts.shape[0] == 0:
            return track_points(a, b, pts, **kw)
        allp = pts if init is None else np.vstack([pts, np.asarray(init, np.float64).reshape(-1, 2)])
        margin = 2 * self.win_ + 8
        h, w = a.shape
        x0 = int(max(0, np.floor(allp[:, 0].min()) - margin))
        y0 = int(max(0, np.floor(allp[:, 1].min()) - margin))
        x1 = int(min(w, np.ceil(allp[:, 0].max()) + margin + 1))
        y1 = int(min(h, np.ceil(allp[:, 1].max()) + margin + 1))
        off = np.array([x0, y0], np.float64)
        res = track_points(a[y0:y1, x0:x1], b[y0:y1, x0:x1], pts - off,
                           init=None if init is None else np.asarray(init, np.float64).reshape(-1, 2) - off, **kw)
        return PointTrack(points=res.points + off, fb_error=res.fb_error, residual=res.residual, ok=res.ok)

    def _find_skin_points(self, gray, p):
        import cv2

        w = self.mouth_width_
        cx = 0.5 * (p[0, 0] + p[1, 0])
        top = min(p[2, 1], p[0, 1], p[1, 1])
        x0, x1 = int(max(0, cx - 1.1 * w)), int(min(gray.shape[1], cx + 1.1 * w))
        y0, y1 = int(max(0, top - 1.3 * w)), int(max(0, top - 0.3 * w))
        if x1 - x0 < 8 or y1 - y0 < 8:
            return np.zeros((0, 2))
        mask = np.zeros_like(gray)
        mask[y0:y1, x0:x1] = 255
        pts = cv2.goodFeaturesToTrack(gray, maxCorners=40, qualityLevel=0.01,
                                      minDistance=max(3.0, w / 10.0), mask=mask, blockSize=5)
        return np.zeros((0, 2)) if pts is None else pts.reshape(-1, 2).astype(np.float64)

    # -- per frame
    def update(self, gray):
        """Track into the next frame; returns a :class:`FlowStep`."""
        gray = _as_gray(gray, "gray")
        if gray.shape != self.ref_.shape:
            raise ParameterError(f"frame is {gray.shape}, the reference was {self.ref_.shape}")
        kw = dict(win=self.win_, levels=self.settings.levels, fb_max=self.settings.fb_max)
        prev_img, ref_img = self.prev_, self.ref_
        # Head: chained, then re-registered to the reference.
        head_conf = 0.0
        prev_head = self.head_
        if self.skin0_.shape[0] >= 3:
            # Registered to the reference directly (from the last transform); chained
            # frame to frame only where that fails.
            guess = apply_similarity(self.head_, self.skin0_)
            rf = self._track(ref_img, gray, self.skin0_, init=guess, win=self.win_, levels=self.settings.skin_levels,
                             fb_max=self.settings.fb_max)
            skin, good = rf.points, rf.ok
            if good.mean() < 0.5:
                ch = self._track(prev_img, gray, self.skin_, **kw)
                skin = np.where(good[:, None], rf.points, ch.points)
                good = good | ch.ok
            if good.sum() >= 3:
                M, inl = fit_similarity(self.skin0_[good], skin[good], threshold=max(0.5, self.settings.fb_max))
                head_conf = float(inl.sum()) / max(1, self.skin0_.shape[0])
                if inl.sum() >= 3:
                    self.head_ = M
            self.skin_ = np.where(good[:, None], skin, apply_similarity(self.head_, self.skin0_))
        # Lips: predicted by the head motion, chained LK on helpers, then re-registered to the reference.
        rel = self.head_ @ np.vstack([invert_similarity(prev_head), [0, 0, 1]])
        pred = apply_similarity(rel, self.points_)
        owner, offs, cuts = self.owner_, self.offsets_all_, self.cuts_
        all_prev = self.points_[owner] + offs
        dense_d = None
        all_init = pred[owner] + offs
        ch = None
        cfg = self.settings
        if cfg.dense and cfg.dense_fallback and self._dense_area(all_prev, gray.shape) >= cfg.fallback_min_crop:
            # First pyramidal LK from a motion model's prediction (the head's motion and the
            # lips' own last motion); DIS only where it fails the check below.
            vpred = pred + self.vel_
            ch = self._track(prev_img, gray, all_prev, init=vpred[owner] + offs, win=self.win_,
                             levels=self.settings.fallback_levels, fb_max=self.settings.fb_max)
            meds, confs = robust_groups(ch.points - all_prev, ch.ok, cuts)
            with np.errstate(invalid="ignore"):
                lk_ok = bool(np.all(np.isfinite(meds)) and np.all(confs >= self.settings.fallback_conf))
            if not lk_ok:
                ch = None
        if ch is None and self.settings.dense:
            # DIS on the mouth's crop predicts the motion (it follows tens of px per frame,
            # where LK's windows lose track, e.g. when teeth appear); LK refines it.
            dense_d = self._dense_displacements(prev_img, gray, all_prev, cuts)
            self.n_dense_ += 1
            all_init = (self.points_ + dense_d)[owner] + offs
            ch = self._track(prev_img, gray, all_prev, init=all_init, win=self.win_, levels=1,
                             fb_max=self.settings.fb_max)
            meds, confs = robust_groups(ch.points - all_prev, ch.ok, cuts)
        elif ch is None:
            ch = self._track(prev_img, gray, all_prev, init=all_init, **kw)
            meds, confs = robust_groups(ch.points - all_prev, ch.ok, cuts)
        finite = np.all(np.isfinite(meds), axis=1)
        if dense_d is not None:
            # LK disagrees or lost it: the dense flow, at half confidence.
            with np.errstate(invalid="ignore"):
                off = ~finite | (confs < 0.5) | (np.sqrt(((meds - dense_d) ** 2).sum(axis=1)) > 1.0)
            meds = np.where(off[:, None], dense_d, meds)
            confs = np.where(off, self.settings.dense_conf, confs)
            finite = np.all(np.isfinite(meds), axis=1)
        chain_pos = np.where(finite[:, None], self.points_ + np.where(finite[:, None], meds, 0.0), pred)
        chain_conf = np.where(finite, confs, 0.0)
        new, conf = chain_pos.copy(), chain_conf.copy()
        corrected = np.zeros(6, bool)
        if self.settings.drift_correction:
            ref_h = self.helpers0_all_
            init = chain_pos[owner] + offs
            rf = self._track(ref_img, gray, ref_h, init=init, win=self.win_, levels=min(2, self.settings.levels),
                             fb_max=self.settings.fb_max)
            meds, confs = robust_groups(rf.points - ref_h, rf.ok, cuts)
            pos = self.ref_points_ + meds
            # Accept the drift-free registration when it is at least half as
            # confident as the chained one and lands within a few px of it, or when it is
            # confident on its own (``reregister_conf``: the chained estimate had drifted).
            with np.errstate(invalid="ignore"):
                corrected = (np.all(np.isfinite(meds), axis=1) & (confs >= 0.5 * chain_conf) & (confs > 0.2)
                             & ((np.sqrt(((pos - chain_pos) ** 2).sum(axis=1)) < max(1.5, 0.25 * self.win_))
                                | (confs >= self.settings.reregister_conf)))
            new[corrected] = pos[corrected]
            conf[corrected] = np.maximum(confs, chain_conf)[corrected]
        # The four middle points stay on the face's midline: along the corner-to-corner line,
        # where the head's motion takes their reference place (LK has little horizontal
        # texture to hold on the lips' middle, and drifts there). Without a head estimate,
        # at their rest fraction of the corner-to-corner line.
        axis = new[1] - new[0]
        length = float(np.linalg.norm(axis))
        if length > 1e-6:
            u = axis / length
            along = (new[2:6] - new[0]) @ u
            if (self.settings.midline == "head" and self.skin0_.shape[0] >= 3
                    and head_conf >= self.settings.midline_head_conf):
                target = (apply_similarity(self.head_, self.ref_points_[2:6]) - new[0]) @ u
            else:
                target = self.mid_frac_[2:6] * length
            new[2:6] += ((target - along)[:, None]) * u
        if self.settings.edge_refine:
            ui, li, ok = refine_inner_edges(gray, new, radius=max(2.0, self.settings.edge_radius * self.mouth_width_),
                                            closed_gap=max(2.5, 0.04 * self.mouth_width_))
            # Taken only where it moves a point by little: the flow is right to a pixel or
            # so, and a bigger jump means the search found another edge (teeth, tongue).
            gate = max(1.5, self.settings.edge_gate * self.mouth_width_)
            # Open lips' edges only with ``edge_refine_open`` (see the class docstring): the
            # lower one is often the teeth's, 1-2 px above the lip's.
            ok = ok and (self.settings.edge_refine_open or ui == li)
            if ok and ui == li and self.settings.seam_snap_gate is not None:
                gate = max(gate, self.settings.seam_snap_gate * self.mouth_width_)
            near_u, near_l = abs(ui - new[3, 1]) <= gate, abs(li - new[4, 1]) <= gate
            if ok and ui == li and self.settings.seam_gap is not None and (near_u or near_l):
                # Closed lips (the outer points no further apart than at rest, frame 0) and the
                # seam found next to one inner point: both lie on it. An inner point the flow
                # left inside its lip when the lips closed comes back.
                if new[5, 1] - new[2, 1] <= self.rest_gap_ + self.settings.seam_gap * self.mouth_width_:
                    near_u = near_l = True
            if ok and near_u:
                new[3, 1] = ui
                conf[3] = max(conf[3], 0.8)
            if ok and near_l:
                new[4, 1] = li
                conf[4] = max(conf[4], 0.8)
        # Order along the mouth's vertical: outer above inner on each lip, and the inner
        # points never cross (crossed inner points are closed lips: both on the seam).
        if new[3, 1] > new[4, 1]:
            new[3, 1] = new[4, 1] = 0.5 * (new[3, 1] + new[4, 1])
        new[2, 1] = min(new[2, 1], new[3, 1])
        new[5, 1] = max(new[5, 1], new[4, 1])
        out = new.copy()
        if self.settings.outer_refine and self.mouth_width_ >= self.settings.outer_refine_min_width:
            self._refine_outer(gray, out)
        if self.settings.corner_refine:
            self._refine_corners(gray, out)
            if self.settings.corner_feedback:
                new = out
        self.vel_ = new - pred  # the lips' own motion this frame (head motion is in ``pred``)
        self.points_ = new
        self.prev_ = gray
        self.n_ += 1
        return FlowStep(points=out, conf=np.clip(conf, 0.0, 1.0), head=self.head_.copy(),
                        head_conf=head_conf, drift_corrected=corrected)
