"""The six lip points moved from the landmark model's places onto the lip edges of one frame.

A learned landmark model (:mod:`lipcal.tracking.landmarks`) finds the lips on any face, but
its points lie a pixel or a few from the edges the improved flow follows (on the sample
videos 1.5-3 px RMS, and not by a constant: by up to 0.06 mouth widths on some frames). Its
lip contours say where to look, and the image where the edges are:

- **corners**: on the rows within 0.03 mouth widths of the corner line, walking outward from
  0.15 mouth widths inside, where the colour is half-way from the lips' to the skin's (the
  projection of its RGB onto the line from the skin's median colour, a ring 0.06-0.12 mouth
  widths outside the mesh's outer lip contour, to the lips' median colour: a blend of lip and
  skin reads its share of lip there), then half-way between its own values 0.02 mouth widths
  either side of that crossing; the corner is the tip of the lips' wedge, the rows that reach
  out furthest (their crossings within 0.01 mouth widths of the furthest, weighted by reach),
  and on closed mouths at least :data:`SEAM_MIN_WIDTH` px wide on the seam's row across the
  corner line (the darkest row just inside the corner);
- **outer points**: on the middle column (midway between the corners), walking outward from
  the middle of each lip, two guesses of the edge: where the pseudo-hue ``R / (R + G)`` (blind
  to the lips' shading) is half-way from the lips' to the skin's, and where the colour is
  half-way from the lip's middle to the skin's 0.06-0.12 mouth widths out. Each is moved to
  where the colour is half-way between its own values 0.02 mouth widths either side (the
  pseudo-hue of a blend leans to the darker side: 0.3 px inside the lower lip of the sample
  videos), and the one across which the pseudo-hue steps more is taken (the other can be the
  lip's own shading);
- **inner points**: lips nearly closed (the mesh's inner gap under 0.04 mouth widths): both on
  the seam, the darkest row of the middle column within 0.05 mouth widths (parabolic
  sub-pixel); open: the inner edges of :func:`lipcal.tracking.flow.refine_inner_edges`,
  searched within 0.05 mouth widths.

A point that would move more than ``gate`` mouth widths from the mesh's keeps the mesh's
(the image said something else: a moustache, teeth, a shadow).

Examples
--------
>>> import numpy as np
>>> from lipcal.tracking.refine import half_crossing
>>> half_crossing(np.array([1.0, 1.0, 0.8, 0.4, 0.0]), 0, +1)      # 0.8 -> 0.4 crosses 0.5 at 2.75
2.75
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Refined", "refine_points", "half_crossing", "mouth_frame", "REFINE_GATE"]

REFINE_GATE = 0.06
"""Largest move (mouth widths) from a landmark point to a refined one: about twice the
landmark model's own disagreement with another model on real faces (0.02-0.035 mouth widths
median, MediaPipe against dlib on the GRID clips), and under its worst on the sample videos."""


SEAM_MIN_WIDTH = 60.0
"""Mouth width (px) from which a corner's row across the corner line is the seam's (:func:`_seam_row`).

A blurred wedge's tip can lie below the corner, and the flow's corner then follows the lower lip's
edge as the mouth opens; the seam is never below it. On smaller mouths the seam is a row or two of
pixels, too few to find it by, so the wedge's row is kept there (the measurements:
docs/design/anchoring.md#the-corners-row)."""


SEAM_MAX_OPENING = 0.05
"""Inner opening (mouth widths, the landmark model's) above which there is no seam to take: on an
open mouth the darkest row inside a corner is the opening (a restart while the mouth is open would
take it for the seam; docs/design/anchoring.md#the-corners-row)."""


def _seam_row(gray, corner, inward, nrm, W):
    """Offset (px, along ``nrm``) of the seam from ``corner``: the median over the columns 1 px to
    0.04 mouth widths inside the corner of the darkest row within 0.04 mouth widths across."""
    import cv2

    g = np.asarray(gray, np.float32)
    rows = np.arange(-0.04 * W, 0.04 * W + 1e-9, 0.25)
    seam = []
    for s in np.arange(1.0, max(2.0, 0.04 * W), 0.5):
        c = corner + s * inward
        xs = (c[0] + rows * nrm[0]).astype(np.float32)[None]
        ys = (c[1] + rows * nrm[1]).astype(np.float32)[None]
        prof = cv2.remap(g, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()
        seam.append(rows[int(np.argmin(prof))])
    return float(np.median(seam))


@dataclass(frozen=True)
class Refined:
    """Six points on the lip edges.

    Attributes
    ----------
    points : ndarray (6, 2)
        Image px, :data:`~lipcal.tracking.points.POINT_NAMES` order.
    refined : ndarray of bool (6,)
        Which points the image moved (the others are the landmark model's).
    """

    points: np.ndarray
    refined: np.ndarray


def half_crossing(profile, start, step):
    """Sub-pixel index where ``profile`` (1 on the lip, 0 on the skin) first falls below 0.5,
    walking from ``start`` by ``step`` (+1 or -1); None if it never does.

    ``profile[start]`` should be at least 0.5.
    """
    i = int(start)
    n = profile.size
    while 0 <= i + step < n:
        a, b = profile[i], profile[i + step]
        if b < 0.5:
            return float(i + step * (a - 0.5) / (a - b))
        i += step
    return None


def mouth_frame(points):
    """The mouth's width (px) and frame ``R`` (2, 2): columns along the corner line and across it (down).

    Examples
    --------
    >>> import numpy as np
    >>> W, R = mouth_frame(np.array([[0.0, 0.0], [40.0, 0.0]] + [[20.0, 0.0]] * 4))
    >>> W, R.tolist()
    (40.0, [[1.0, -0.0], [0.0, 1.0]])
    """
    p = np.asarray(points, np.float64)
    v = p[1] - p[0]
    W = float(np.linalg.norm(v))
    u = v / max(W, 1e-9)
    return W, np.array([[u[0], -u[1]], [u[1], u[0]]])


def _mask(shape, polygon):
    import cv2

    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.round(np.asarray(polygon) * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
    return m.astype(bool)


def _at(col, y):
    """The (n, 3) column's colour at sub-pixel row ``y`` (linear)."""
    i = int(np.clip(np.floor(y), 0, len(col) - 2))
    t = float(np.clip(y - i, 0.0, 1.0))
    return (1 - t) * col[i] + t * col[i + 1]


def _blend_crossing(col, lip, skin, start, step):
    """Where the column's colour, as the blend share of ``lip`` against ``skin``, falls to 1/2 walking
    from ``start`` by ``step``; None where the two colours are within 5 levels or ``start`` is not lip."""
    d = np.asarray(lip, np.float64) - skin
    if float(d @ d) < 25.0:
        return None
    rel = ((col - skin) @ d) / float(d @ d)
    if rel[start] < 0.5:
        return None
    return half_crossing(rel, start, step)


def refine_points(image, gray, lips, *, gate=REFINE_GATE):
    """Move a landmark model's six lip points onto the lip edges of ``image`` (see the module).

    Parameters
    ----------
    image : ndarray (h, w, 3) uint8 BGR
    gray : ndarray (h, w) uint8
        Its luma.
    lips : LandmarkLips
        The landmark model's lips in this frame (:mod:`lipcal.tracking.landmarks`).
    gate : float, optional
        Largest move of a point (mouth widths).

    Returns
    -------
    Refined
    """
    import cv2

    from .flow import refine_inner_edges

    m = np.asarray(lips.points, np.float64)
    W = float(np.linalg.norm(m[1] - m[0]))
    closed = float(np.linalg.norm(m[4] - m[3])) <= SEAM_MAX_OPENING * W    # the lips meet at a seam
    h, w = gray.shape
    none = Refined(points=m.copy(), refined=np.zeros(6, bool))
    if W < 4.0 or not lips.contours:
        return none
    x0 = int(max(0, np.floor(m[:, 0].min() - 0.4 * W)))
    x1 = int(min(w, np.ceil(m[:, 0].max() + 0.4 * W)))
    y0 = int(max(0, np.floor(m[:, 1].min() - 0.4 * W)))
    y1 = int(min(h, np.ceil(m[:, 1].max() + 0.4 * W)))
    if x1 - x0 < 8 or y1 - y0 < 8:
        return none
    patch = np.asarray(image[y0:y1, x0:x1], np.float32)
    hue = cv2.GaussianBlur(patch[..., 2] / (patch[..., 2] + patch[..., 1] + 1.0), (0, 0), 1.0)
    rgb = cv2.GaussianBlur(patch, (0, 0), 0.5)
    off = np.array([x0, y0], np.float64)
    C = {k: np.asarray(v, np.float64) - off for k, v in lips.contours.items()}
    ph, pw = hue.shape
    upper = _mask((ph, pw), np.vstack([C["upper_outer"], C["upper_inner"][::-1]]))
    lower = _mask((ph, pw), np.vstack([C["lower_outer"], C["lower_inner"][::-1]]))
    outer = _mask((ph, pw), np.vstack([C["upper_outer"], C["lower_outer"][::-1]])).astype(np.uint8)
    lip = upper | lower
    eroded = cv2.erode(lip.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    if eroded.sum() >= 12:
        lip = eroded
    if lip.sum() < 12:
        return none
    r1, r2 = max(2, int(round(0.06 * W))), max(4, int(round(0.12 * W)))
    ring = (cv2.dilate(outer, np.ones((2 * r2 + 1,) * 2, np.uint8)).astype(bool)
            & ~cv2.dilate(outer, np.ones((2 * r1 + 1,) * 2, np.uint8)).astype(bool))
    lip_level = float(np.median(hue[lip]))
    skin_level = float(np.median(hue[ring])) if ring.any() else None
    p = m - off
    out = p.copy()
    done = np.zeros(6, bool)
    contrast = skin_level is not None and lip_level - skin_level >= 0.01
    _, R = mouth_frame(p)
    u, nrm = R[:, 0], R[:, 1]
    if contrast:
        # corners: outward along the corner line, the outermost of the rows near it where the
        # colour's blend share of lip against skin falls to 1/2
        lip_rgb = np.median(rgb[lip], axis=0)
        skin_rgb = np.median(rgb[ring], axis=0)
        rows = max(1, int(round(0.03 * W)))
        st = 0.25
        s = np.arange(-0.15 * W, 0.12 * W, st)
        near = max(2.0, 0.02 * W)
        for k, sgn in ((0, -1.0), (1, 1.0)):
            offs, reach = [], []
            rows_o = np.arange(-rows, rows + 1e-9, 0.25)
            xs = p[k, 0] + sgn * s[None, :] * u[0] + rows_o[:, None] * nrm[0]
            ys_ = p[k, 1] + sgn * s[None, :] * u[1] + rows_o[:, None] * nrm[1]
            profs = cv2.remap(rgb, xs.astype(np.float32), ys_.astype(np.float32), cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
            for o, prof in zip(rows_o, profs):
                j = _blend_crossing(prof, lip_rgb, skin_rgb, 0, +1)
                if j is None:
                    continue
                # again with the colours just either side of that crossing, on this row
                j2 = _blend_crossing(prof, _at(prof, j - near / st), _at(prof, j + near / st),
                                     max(0, int(np.floor(j - near / st))), +1)
                if j2 is not None and abs(j2 - j) <= near / st:
                    j = j2
                offs.append(o)
                reach.append(s[0] + st * j)
            if not reach:
                continue
            # the tip of the lips' wedge: the rows that reach out furthest (within half a pixel,
            # or 1% of the mouth width, of the furthest), weighted by how far
            reach, offs = np.array(reach), np.array(offs)
            cap = max(0.5, 0.01 * W)
            wgt = np.clip(reach - (reach.max() - cap), 0.0, None)
            o0 = float((offs * wgt).sum() / wgt.sum())
            along = float((reach * wgt).sum() / wgt.sum())
            out[k] = p[k] + sgn * along * u + o0 * nrm
            if W >= SEAM_MIN_WIDTH and closed:
                out[k] = out[k] + _seam_row(gray[y0:y1, x0:x1], out[k], -sgn * u, nrm, W) * nrm
            done[k] = True
    # outer points on the middle column, in the blend share of lip colour
    xm = 0.5 * (out[0, 0] + out[1, 0])
    ys = np.arange(ph, dtype=np.float64)
    col = cv2.remap(rgb, (xm + np.array([[-1.0], [0.0], [1.0]]) + 0 * ys).astype(np.float32),
                    np.tile(ys, (3, 1)).astype(np.float32), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE).astype(np.float64).mean(axis=0)
    near = max(2.0, 0.02 * W)      # the local colours: this far either side of the edge
    hue_col = cv2.remap(hue, (xm + np.array([[-1.0], [0.0], [1.0]]) + 0 * ys).astype(np.float32),
                        np.tile(ys, (3, 1)).astype(np.float32), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE).mean(axis=0)
    cols_x = np.abs(np.arange(pw)[None, :] - xm) < 0.25 * W
    for k, kin, step in ((2, 3, -1), (5, 4, +1)):
        start = int(round(0.5 * (p[k, 1] + p[kin, 1])))
        if not 0 <= start < ph:
            continue
        # First guesses, walking out from the lip's middle: where the pseudo-hue (blind to the lips'
        # shading) is half-way from the lips' to the skin's (beside the column, 0.06-0.12 mouth widths
        # out), and where the colour is half-way from the lip's middle to that skin's. Each is moved to
        # where the colour is half-way between its own values just either side, and the one across
        # which the pseudo-hue steps more is the lip's edge (the other can be the lip's own shading).
        guesses = []
        side = (np.arange(ph)[:, None] < p[k, 1]) if step < 0 else (np.arange(ph)[:, None] > p[k, 1])
        skin_px = hue[ring & side & cols_x]
        if skin_px.size >= 5 and lip_level - float(np.median(skin_px)) >= 0.01:
            rel = (hue_col - np.median(skin_px)) / (lip_level - np.median(skin_px))
            if rel[start] >= 0.5:
                guesses.append(half_crossing(rel, start, step))
        a_ = int(round(p[k, 1] + step * 0.06 * W)), int(round(p[k, 1] + step * 0.12 * W))
        if 0 <= min(a_) and max(a_) < ph and max(a_) > min(a_):
            half = int(round(0.25 * abs(p[kin, 1] - p[k, 1])))    # the lip's middle half
            body = col[max(0, start - half):start + half + 1].mean(axis=0)
            guesses.append(_blend_crossing(col, body, col[min(a_):max(a_) + 1].mean(axis=0), start, step))
        best = None
        for y in guesses:
            if y is None:
                continue
            inside = int(np.clip(np.round(y - step * near), 0, ph - 1))
            y2 = _blend_crossing(col, _at(col, y - step * near), _at(col, y + step * near), inside, step)
            if y2 is not None and abs(y2 - y) <= near:
                y = y2
            hues = hue_col[:, None]
            step_size = abs(float(_at(hues, y - step * near)[0] - _at(hues, y + step * near)[0]))
            if best is None or step_size > best[0]:
                best = (step_size, y)
        if best is not None:
            out[k] = [xm, best[1]]
            done[k] = True
    # inner points
    xi = int(round(xm))
    if 0 <= xi < pw:
        g = gray[y0:y1, x0:x1]
        if p[4, 1] - p[3, 1] < 0.04 * W:
            yc = 0.5 * (p[3, 1] + p[4, 1])
            ya, yb = int(max(0, np.floor(yc - 0.05 * W))), int(min(ph - 1, np.ceil(yc + 0.05 * W)))
            seg = g[ya:yb + 1, max(0, xi - 2):min(pw, xi + 3)].astype(np.float64).mean(axis=1)
            if seg.size >= 3:
                j = int(np.argmin(seg))
                y = float(ya + j)
                if 0 < j < seg.size - 1:
                    c0, c1, c2 = seg[j - 1], seg[j], seg[j + 1]
                    den = c0 - 2 * c1 + c2
                    if den > 1e-9:
                        y += float(np.clip(0.5 * (c0 - c2) / den, -0.5, 0.5))
                out[3] = out[4] = [xm, y]
                done[3] = done[4] = True
        else:
            q = out.copy()
            q[3, 0] = q[4, 0] = xm
            ui, li, ok = refine_inner_edges(g, q, radius=max(2.0, 0.05 * W), closed_gap=max(2.5, 0.04 * W))
            if ok:
                out[3], out[4] = [xm, ui], [xm, li]
                done[3] = done[4] = True
    out = out + off
    far = np.linalg.norm(out - m, axis=1) > gate * W
    out[far] = m[far]
    done &= ~far
    if out[0, 0] >= out[1, 0]:
        return none
    return Refined(points=out, refined=done)
