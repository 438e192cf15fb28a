"""Render an :class:`~lipcal.synth.animation.Animation` as video of a real face.

The face is scikit-image's ``astronaut`` photograph (a real frontal face that
scikit-image ships), cropped around the face and scaled to the output size. Its
own mouth (a smile with teeth) is painted out once, and closed lips at the rest
shape of the :mod:`~lipcal.synth.muscles` mesh are painted in. Each frame:

1. the muscle contractions for the frame's region displacements are solved
   (:meth:`~lipcal.synth.muscles.MuscleModel.contractions`);
2. the perioral skin and the lips are warped by the muscle model: the forward
   displacement of a 1 mm grid of mesh nodes (one field for the upper side of the
   mouth line, one for the lower) is inverted by fixed-point iteration and
   applied as a dense ``cv2.remap`` of the mouth region; the two sides meet
   along the deformed mouth line, and the displacement fades to zero over the
   last 8 mm of the region (skin bound to the skull);
3. where the lips part, the oral cavity is drawn between the deformed inner
   contours (anti-aliased by area, :func:`polygon_coverage`, so that its edges
   lie where the inner points say to 1/16 px), with the upper teeth (fixed to the skull, incisal edge 2 mm below
   the rest mouth line) and the lower teeth (2 mm lower, moving with the jaw:
   :data:`~lipcal.synth.muscles.JAW_SHARE` of the lower lip's opening);
4. the head is translated by a smooth random offset of a few pixels and
   Gaussian sensor noise is added; frames are encoded as H.264 with PyAV.

Image coordinates are pixels, ``x`` right and ``y`` down, with the centre of
pixel ``(row i, column j)`` at ``(x, y) = (j, i)`` (OpenCV's convention). The
six named points of :class:`RenderResult` are the mesh's deformed control points
projected exactly as the warp draws them, plus the head offset.

Frames are streamed: neither :func:`render_frames` nor :func:`render_video`
holds more than one frame.

Examples
--------
>>> import numpy as np
>>> from lipcal.synth.render import render_frames, demo_animation
>>> anim = demo_animation(duration=0.2)
>>> frames = list(render_frames(anim, size=(160, 120)))
>>> len(frames), frames[0].image.shape, frames[0].image.dtype
(6, (120, 160, 3), dtype('uint8'))
>>> bool(frames[3].points[4, 1] > frames[3].points[3, 1])       # lips parted: lower inner below upper inner
True
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..atomic import atomic_output
from ..errors import ParameterError, VideoError
from .animation import Animation
from .muscles import POINT_NAMES, FaceGeometry, MuscleModel

__all__ = ["POINT_NAMES", "RenderResult", "Frame", "render_frames", "render_video", "face_layout",
           "head_motion", "demo_animation", "write_gif", "write_png_frames", "polygon_coverage", "FacePhoto",
           "astronaut_photo",
           "polygon_distance", "polyline_distance", "edge_profile"]

# The astronaut photograph: her mouth centre and corner-to-corner width (source px)
_SRC_MOUTH = (224.5, 145.0)
_SRC_MOUTH_WIDTH_PX = 43.0
_SRC_CROP_HEIGHT = 150.0
_SRC_CROP_CENTRE_Y = 115.0
_GRID_TAPER_MM = 8.0
_SEAM_MM = 1.0
_INVERSE_ITERATIONS = 8
_INVERSE_TOL_MM = 0.03
_LIP_RGB = np.array([186.0, 100.0, 102.0])
_CAVITY_RGB = np.array([52.0, 14.0, 18.0])
_TEETH_RGB = np.array([228.0, 224.0, 210.0])


@dataclass(frozen=True, eq=False)
class FacePhoto:
    """The face photograph a video is rendered over (default: scikit-image's astronaut, :func:`astronaut_photo`).

    Attributes
    ----------
    image : ndarray (h, w, 3) uint8 RGB
        The photograph, its mouth level (the corners on one row).
    mouth : (float, float)
        Its mouth's centre (px): midway between the corners, on the lips' contact line.
    mouth_width : float
        Its mouth's corner-to-corner width (px): the painted mouth at rest is scaled to it.
    crop_height : float
        Height (px of the photograph) that fills the output's height.
    crop_centre_y : float
        Row of the photograph at the output's middle (the output is centred on the mouth across).
    own_mouth : ndarray (k, 2) or None
        A polygon (photograph px) around the photograph's own lips, painted out before the rendered
        lips are painted in; None: an ellipse 58 x 25 mm around the rest mouth (the astronaut's smile).

    Examples
    --------
    >>> from lipcal.synth.render import astronaut_photo
    >>> astronaut_photo().mouth_width
    43.0
    """

    image: np.ndarray
    mouth: tuple
    mouth_width: float
    crop_height: float
    crop_centre_y: float
    own_mouth: np.ndarray | None = None


def astronaut_photo():
    """The default :class:`FacePhoto`: scikit-image's astronaut (cached)."""
    return _astronaut()


@lru_cache(maxsize=1)
def _astronaut():
    from skimage import data as skdata

    return FacePhoto(image=skdata.astronaut(), mouth=_SRC_MOUTH, mouth_width=_SRC_MOUTH_WIDTH_PX,
                     crop_height=_SRC_CROP_HEIGHT, crop_centre_y=_SRC_CROP_CENTRE_Y)


@dataclass(frozen=True)
class RenderResult:
    """What :func:`render_video` wrote.

    Attributes
    ----------
    path : Path
    n_frames : int
    fps : float
    size : tuple of int
        ``(width, height)`` px.
    mm_per_px : float
        Scale at the mouth (face frame mm per image px).
    points : ndarray, shape (n, 6, 2)
        Image position (px) of the POINT_NAMES points in every frame.
    head : ndarray, shape (n, 2)
        Head offset (px) of every frame (``dx, dy``); the points include it.
    """

    path: Path
    n_frames: int
    fps: float
    size: tuple
    mm_per_px: float
    points: np.ndarray
    head: np.ndarray


@dataclass(frozen=True)
class Frame:
    """One rendered frame: ``image`` (h, w, 3) uint8 RGB, the 6 points (px), the head offset (px)."""

    index: int
    t: float
    image: np.ndarray
    points: np.ndarray
    head: np.ndarray


# ------------------------------------------------------------------ layout
@dataclass(frozen=True)
class FaceLayout:
    """Where the face frame lies in the output image.

    ``origin`` is the image position (px) of the rest mouth centre, ``px_per_mm``
    the scale; ``roi`` is ``(x0, y0, x1, y1)`` px of the warped mouth region.
    """

    size: tuple
    origin: tuple
    px_per_mm: float
    roi: tuple
    crop: tuple

    @property
    def mm_per_px(self):
        return 1.0 / self.px_per_mm

    def to_px(self, xy_mm):
        xy = np.asarray(xy_mm, dtype=float)
        return np.stack([self.origin[0] + self.px_per_mm * xy[..., 0],
                         self.origin[1] + self.px_per_mm * xy[..., 1]], axis=-1)


def _check_size(size):
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ParameterError(f"size must be (width, height) in px, got {size!r}") from None
    if (w, h) != tuple(size) or w < 96 or h < 72 or w > 3840 or h > 2160:
        raise ParameterError(f"size must be whole px within 96x72 to 3840x2160, got {size!r}")
    if w % 2 or h % 2:
        raise ParameterError(f"size must be even in both directions for H.264 (yuv420p), got {w}x{h}")
    if not 0.6 <= w / h <= 2.5:
        raise ParameterError(f"size's aspect ratio must be within 0.6-2.5 (the face photo's crop), got {w}x{h}")
    return w, h


def face_layout(size=(640, 480), geometry=None, photo=None):
    """The :class:`FaceLayout` of an output size (pure geometry, no image work).

    Examples
    --------
    >>> lay = face_layout((640, 480))
    >>> round(lay.mm_per_px, 4), lay.origin
    (0.3634, (320.0, 336.0))
    """
    w, h = _check_size(size)
    geometry = geometry if geometry is not None else FaceGeometry()
    if photo is None:
        mouth, width, crop_h, crop_cy = _SRC_MOUTH, _SRC_MOUTH_WIDTH_PX, _SRC_CROP_HEIGHT, _SRC_CROP_CENTRE_Y
    else:
        mouth, width, crop_h, crop_cy = photo.mouth, photo.mouth_width, photo.crop_height, photo.crop_centre_y
    scale = h / crop_h
    crop_w = w / scale
    x0 = mouth[0] - crop_w / 2.0
    y0 = crop_cy - crop_h / 2.0
    origin = ((mouth[0] - x0) * scale, (mouth[1] - y0) * scale)
    px_per_mm = width * scale / geometry.mouth_width_mm
    return FaceLayout((w, h), (float(origin[0]), float(origin[1])), float(px_per_mm), None,
                      (float(x0), float(y0), float(crop_w), float(crop_h)))


# --------------------------------------------------------------- the face
def _smooth_noise(rng, shape, sigma, amp):
    import cv2

    n = rng.standard_normal(shape).astype(np.float32)
    n = cv2.GaussianBlur(n, (0, 0), sigma)
    return n / (n.std() + 1e-9) * amp


class _Face:
    """Everything that does not change between frames of one size."""

    def __init__(self, size, geometry, photo=None):
        import cv2

        photo = photo if photo is not None else astronaut_photo()
        self.photo = photo
        self.model = MuscleModel(geometry)
        lay = face_layout(size, geometry, photo)
        w, h = lay.size
        k = lay.px_per_mm
        mesh = self.model.mesh
        gx, gy = mesh.grid_x, mesh.grid_y
        x0 = max(0, int(np.floor(lay.origin[0] + k * gx[0])))
        x1 = min(w, int(np.ceil(lay.origin[0] + k * gx[-1])) + 1)
        y0 = max(0, int(np.floor(lay.origin[1] + k * gy[0])))
        y1 = min(h, int(np.ceil(lay.origin[1] + k * gy[-1])) + 1)
        self.layout = FaceLayout(lay.size, lay.origin, lay.px_per_mm, (x0, y0, x1, y1), lay.crop)
        # the photograph, cropped and scaled (inter-area down, cubic up)
        cx0, cy0, cw, ch = lay.crop
        scale = h / ch
        M = np.array([[scale, 0.0, -cx0 * scale], [0.0, scale, -cy0 * scale]])
        base = cv2.warpAffine(photo.image, M, (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
        rng = np.random.default_rng(1987)
        # paint out the photo's own mouth, then paint closed lips at the mesh's rest shape
        mask = np.zeros((h, w), np.uint8)
        if photo.own_mouth is None:
            cv2.ellipse(mask, (int(round(lay.origin[0])), int(round(lay.origin[1] - 1.0 * k))),
                        (int(round(29 * k)), int(round(12.5 * k))), 0, 0, 360, 255, -1)
        else:
            own = (np.asarray(photo.own_mouth, np.float64) - [cx0, cy0]) * scale
            cv2.fillPoly(mask, [np.round(own).astype(np.int32)], 255)
        base = cv2.inpaint(base, mask, max(3, int(round(3 * k))), cv2.INPAINT_TELEA)
        base = self._paint_lips(base, rng)
        self.base = np.ascontiguousarray(base)
        # grid: index maps from ROI pixels to grid coordinates, taper window
        X, Y = np.meshgrid(np.arange(x0, x1, dtype=np.float64), np.arange(y0, y1, dtype=np.float64))
        self.roi_xmm = ((X - lay.origin[0]) / k).astype(np.float32)
        self.roi_ymm = ((Y - lay.origin[1]) / k).astype(np.float32)
        h_grid = gx[1] - gx[0]
        GX, GY = np.meshgrid(gx, gy)
        self.grid_q = np.stack([GX, GY], axis=-1).astype(np.float32)        # (ny, nx, 2) mm
        self.grid_h = float(h_grid)
        edge = np.minimum.reduce([GX - gx[0], gx[-1] - GX, GY - gy[0], gy[-1] - GY])
        taper = np.clip(edge / _GRID_TAPER_MM, 0.0, 1.0)
        taper = taper * taper * (3 - 2 * taper)                               # smoothstep
        pts = np.column_stack([GX.ravel(), GY.ravel()])
        ny, nx = GX.shape
        self.grid_basis = {}
        self.grid_jacobian = {}
        for side in (1, -1):
            # each side's field continues unchanged across the mouth line (there it is only
            # sampled inside the mouth, which the cavity covers, and by the inversion)
            at = pts.copy()
            at[:, 1] = np.minimum(at[:, 1], -1e-3) if side == 1 else np.maximum(at[:, 1], 1e-3)
            B = self.model.basis(at, np.full(len(pts), side))[:, :2, :]     # (n, 2, g)
            B = B * taper.ravel()[:, None, None]
            self.grid_basis[side] = np.ascontiguousarray(B.reshape(ny * nx * 2, -1), dtype=np.float32)
            # the field is linear in the contractions, and so is its Jacobian (finite differences)
            Bg = B.reshape(ny, nx, 2, -1)
            J = np.empty((ny, nx, 4, Bg.shape[-1]))
            J[:, :, 0], J[:, :, 1] = np.gradient(Bg[:, :, 0], h_grid, axis=(1, 0))
            J[:, :, 2], J[:, :, 3] = np.gradient(Bg[:, :, 1], h_grid, axis=(1, 0))
            self.grid_jacobian[side] = np.ascontiguousarray(J.reshape(ny * nx * 4, -1), dtype=np.float32)
        self.grid_shape = (ny, nx)
        self.canvas = self.base.copy()
        self.grid_x = gx.astype(np.float64)
        self.roi_size = (x1 - x0, y1 - y0)
        a = 1.0 / (k * h_grid)
        self.grid_affine = np.array([[a, 0.0, (x0 - lay.origin[0]) * a - gx[0] / h_grid],
                                     [0.0, a, (y0 - lay.origin[1]) * a - gy[0] / h_grid]])
        self.grid_index_origin = np.array([gx[0], gy[0]], np.float32)
        # teeth shading per ROI column, noise texture for the cavity
        xm = self.roi_xmm[0]
        gaps = np.zeros_like(xm)
        for edge_mm in (0.0, 4.3, 8.4, 12.0, 15.2, 18.0, 20.5):
            gaps = np.maximum(gaps, np.exp(-((np.abs(xm) - edge_mm) / 0.35) ** 2))
        side_dark = np.clip(1.0 - ((np.abs(xm) - 9.0) / 14.0).clip(0) ** 1.5, 0.15, 1.0)
        self.teeth_col = (side_dark * (1.0 - 0.45 * gaps)).astype(np.float32)
        # teeth and cavity colours over the ROI (mm grids); only the lower teeth move, with the jaw
        xm2, ym2 = self.roi_xmm, self.roi_ymm
        kk = 0.8 * k
        arch = 2.4 * (xm2 / 22.0) ** 2
        # upper incisal edge 2 mm below the rest mouth line (fixed to the skull), lower incisal
        # edge 2 mm below it at rest and lowered with the jaw, both curving away toward the
        # sides; edges soft over about a pixel
        self.upper_teeth = np.clip((2.0 - arch - ym2) * kk + 0.5, 0.0, 1.0).astype(np.float32)
        self.lower_teeth0 = ((ym2 - 2.0 - arch) * kk + 0.5).astype(np.float32)
        depth = np.clip(1.0 - np.abs(xm2) / 30.0, 0.3, 1.0)
        self.cavity_rgb = (_CAVITY_RGB[None, None, :] * (1.3 - 0.5 * depth[..., None])).astype(np.float32)
        self.teeth_delta = (_TEETH_RGB[None, None, :] * self.teeth_col[None, :, None]
                            - self.cavity_rgb).astype(np.float32)

    def _paint_lips(self, base, rng):
        h, w = base.shape[:2]
        mesh = self.model.mesh
        layout = face_layout((w, h), self.model.geometry, self.photo)
        k = layout.px_per_mm
        ct = mesh.contours
        # The lips' edge is the outline (the outer contours; closed at rest) with the profile of
        # a step blurred by 0.35 mm, centred on it: half the lip colour lies exactly on the
        # contours, at the corners' tips too (a blurred fill's tips recede), so the truth points
        # are where the painted edges are (docs/design/renderer.md).
        outline = np.vstack([layout.to_px(ct["upper_outer"]), layout.to_px(ct["lower_outer"][::-1])])
        alpha = edge_profile(polygon_distance((h, w), outline, margin=4.0 * 0.35 * k), 0.35 * k)
        Y, X = np.mgrid[0:h, 0:w].astype(np.float32)
        xmm = (X - layout.origin[0]) / k
        ymm = (Y - layout.origin[1]) / k
        phase = _smooth_noise(rng, (h, w), 2.0 * k, 1.2)
        wrinkles = 0.5 + 0.5 * np.sin(2 * np.pi * xmm / 1.7 + phase)
        tex = _smooth_noise(rng, (h, w), 0.6 * k, 7.0)
        hu, hl = self.model.geometry.upper_lip_height_mm, self.model.geometry.lower_lip_height_mm
        shade = np.where(ymm < 0, 0.86 + 0.10 * np.clip(-ymm / hu, 0, 1),
                         0.84 + 0.30 * np.exp(-((ymm - 0.45 * hl) / (0.3 * hl)) ** 2))
        shade = shade * (1.0 - 0.35 * np.exp(-(ymm / 1.3) ** 2))            # darker at the contact line
        shade = shade * (1.0 - 0.10 * wrinkles)
        lips = _LIP_RGB[None, None, :] * shade[..., None] + tex[..., None]
        out = base.astype(np.float32) * (1 - alpha[..., None]) + lips * alpha[..., None]
        # the contact line of the closed lips: a dark line centred on the inner contour (a
        # Gaussian profile as wide at half height as 0.45 mm, at least 1 px), inside the lips only
        width = max(1.0, 0.45 * k)
        dist = polyline_distance((h, w), layout.to_px(ct["upper_inner"]), margin=2.0 * width)
        la = (0.7 * np.exp(-0.5 * (dist / (width / 2.3548)) ** 2) * alpha)[..., None]
        out = out * (1 - la) + np.array([88.0, 36.0, 40.0]) * la
        return np.clip(out, 0, 255).astype(np.uint8)

    # ---------------------------------------------------------- per frame
    def _inverse_source(self, c, side, rows, warm=None):
        """Source px for the output grid nodes of ``rows``: the rest point p with p + d(p) = q.

        Newton's method on the bilinearly interpolated grid field, with the
        Jacobian from the field's finite differences, starting from the last
        frame's solution (``warm``, a dict kept by the caller; frames change
        little) or from ``q - d(q)``; it stops when every residual is below
        0.03 mm (at most ``_INVERSE_ITERATIONS`` steps).
        """
        import cv2

        ny, nx = self.grid_shape
        D = (self.grid_basis[side] @ c.astype(np.float32)).reshape(ny, nx, 2)   # mm
        inv_h = np.float32(1.0 / self.grid_h)
        q = self.grid_q[rows]
        if warm is not None and side in warm:
            p = warm[side][rows].copy()
        else:
            p = q - D[rows]
        G = None
        kw = dict(interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        for _ in range(_INVERSE_ITERATIONS):
            m = (p - self.grid_index_origin) * inv_h
            r = p + cv2.remap(D, m, None, **kw) - q
            if float(np.abs(r).max()) < _INVERSE_TOL_MM:
                break
            if G is None:
                G = (self.grid_jacobian[side] @ c.astype(np.float32)).reshape(ny, nx, 4)
                G[..., 0] += 1.0
                G[..., 3] += 1.0
            g = cv2.remap(G, m, None, **kw)
            a, b, cc, e = g[..., 0], g[..., 1], g[..., 2], g[..., 3]
            det = np.maximum(a * e - b * cc, np.float32(0.05))
            # Newton step, at most 3 mm per coordinate (a safeguard where the field bends)
            p[..., 0] -= np.clip((e * r[..., 0] - b * r[..., 1]) / det, -3.0, 3.0)
            p[..., 1] -= np.clip((a * r[..., 1] - cc * r[..., 0]) / det, -3.0, 3.0)
        if warm is not None:
            if side not in warm:
                warm[side] = self.grid_q - D
            warm[side][rows] = p
        lay = self.layout
        return p * np.float32(lay.px_per_mm) + np.array(lay.origin, np.float32)

    def draw(self, c, jaw_mm, warm=None):
        """The face (h, w, 3) for contraction vector ``c``; returns (image, contours mm).

        ``warm`` (a dict, one per video) carries the warp's inversion from frame to frame.
        """
        import cv2

        contours = self.model.deform_contours(c)
        ui, li = contours["upper_inner"], contours["lower_inner"]
        slit_x = 0.5 * (ui[:, 0] + li[:, 0])
        slit_y = 0.5 * (ui[:, 1] + li[:, 1])
        # the upper field above the deformed mouth line, the lower below, blended across one grid cell
        slit = np.interp(self.grid_x, slit_x, slit_y).astype(np.float32)
        # rows [0, r_up) need the upper field, rows [r_lo, ny) the lower; the band between blends them
        gy = self.grid_q[:, 0, 1]
        ny = len(gy)
        r_up = min(ny, int(np.searchsorted(gy, slit.max() + 0.5 * _SEAM_MM)) + 1)
        r_lo = max(0, int(np.searchsorted(gy, slit.min() - 0.5 * _SEAM_MM)) - 1)
        up = self._inverse_source(c, 1, slice(0, r_up), warm)
        lo = self._inverse_source(c, -1, slice(r_lo, ny), warm)
        src = np.empty(self.grid_q.shape, np.float32)
        src[:r_lo] = up[:r_lo]
        src[r_up:] = lo[r_up - r_lo:]
        wgt = np.clip(0.5 - (gy[r_lo:r_up, None] - slit[None, :]) / _SEAM_MM, 0.0, 1.0)[..., None]
        band = lo[: r_up - r_lo]
        src[r_lo:r_up] = band + (up[r_lo:r_up] - band) * wgt
        roi_w, roi_h = self.roi_size
        mp = cv2.warpAffine(src, self.grid_affine, (roi_w, roi_h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                            borderMode=cv2.BORDER_REPLICATE)
        x0, y0, x1, y1 = self.layout.roi
        m1, m2 = cv2.convertMaps(mp, None, cv2.CV_16SC2)      # fixed point, as remap uses internally
        roi = cv2.remap(self.base, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        self._draw_cavity(roi, ui, li, jaw_mm)
        face = self.canvas
        face[y0:y1, x0:x1] = roi
        return face, contours

    def _draw_cavity(self, roi, ui, li, jaw_mm):
        import cv2

        gap = li[:, 1] - ui[:, 1]
        if gap.max() <= 0.02:
            return
        lay = self.layout
        x0, y0 = lay.roi[0], lay.roi[1]
        pts = np.vstack([lay.to_px(ui), lay.to_px(li[::-1])]) - np.array([x0, y0])
        bx0 = max(0, int(np.floor(pts[:, 0].min())) - 1)
        bx1 = min(roi.shape[1], int(np.ceil(pts[:, 0].max())) + 2)
        by0 = max(0, int(np.floor(pts[:, 1].min())) - 1)
        by1 = min(roi.shape[0], int(np.ceil(pts[:, 1].max())) + 2)
        if bx1 <= bx0 or by1 <= by0:
            return
        a = polygon_coverage((by1 - by0, bx1 - bx0), pts - np.array([bx0, by0]))
        sl = (slice(by0, by1), slice(bx0, bx1))
        k = np.float32(0.8 * lay.px_per_mm)
        lo_t = np.clip(self.lower_teeth0[sl] - np.float32(jaw_mm) * k, 0.0, 1.0)
        teeth = np.clip(self.upper_teeth[sl] + np.float32(0.85) * lo_t, 0.0, 1.0) * self.teeth_col[bx0:bx1][None, :]
        col = self.cavity_rgb[sl] + self.teeth_delta[sl] * teeth[..., None]
        patch = roi[sl]
        roi[sl] = cv2.blendLinear(patch.astype(np.float32), col, 1.0 - a, a).astype(np.uint8)


# Supersampling of :func:`polygon_coverage`: edges placed to 1/16 px.
COVERAGE_SUPERSAMPLE = 16


def polygon_coverage(shape, polygon, *, supersample=COVERAGE_SUPERSAMPLE):
    """Share of each pixel's area inside a polygon (anti-aliasing by area), float32 in [0, 1].

    The polygon is filled on a grid ``supersample`` times finer than the image and
    averaged back over each pixel (``cv2.INTER_AREA``), so an edge lands where its
    vertices say to ``1 / supersample`` px (OpenCV's fill takes the fine pixels
    whose centres round onto an edge, so the right and bottom edges lie up to one
    fine pixel, on average half of one, outward). OpenCV's own anti-aliased fill moves
    an edge by up to about 0.7 px in 0.5 px steps (docs/design/renderer.md).

    Parameters
    ----------
    shape : (int, int)
        ``(height, width)`` of the mask.
    polygon : array_like (n, 2)
        Vertices ``(x, y)`` in px, pixel centres at integers (OpenCV's convention).
    supersample : int
        Fine grid factor (1/supersample px precision).

    Returns
    -------
    ndarray (height, width) float32

    Examples
    --------
    >>> import numpy as np
    >>> m = polygon_coverage((8, 8), [[1.5, 2.0], [5.5, 2.0], [5.5, 4.25], [1.5, 4.25]])
    >>> np.round(m[1:6, 3], 2).tolist()     # rows 2.0-4.25: half of row 2, three quarters of row 4 (+1/16)
    [0.0, 0.5, 1.0, 0.81, 0.0]
    >>> round(float(m.sum()), 2)            # 4 x 2.25 = 9 px; the right and bottom edges 1/16 px outward
    9.4
    """
    import cv2

    h, w = int(shape[0]), int(shape[1])
    ss = int(supersample)
    p = np.asarray(polygon, np.float64).reshape(-1, 2)
    out = np.zeros((h, w), np.float32)
    # only the polygon's bounding box is filled finely
    x0, y0 = max(0, int(np.floor(p[:, 0].min())) - 1), max(0, int(np.floor(p[:, 1].min())) - 1)
    x1, y1 = min(w, int(np.ceil(p[:, 0].max())) + 2), min(h, int(np.ceil(p[:, 1].max())) + 2)
    if x1 <= x0 or y1 <= y0:
        return out
    fine = np.zeros(((y1 - y0) * ss, (x1 - x0) * ss), np.uint8)
    q = (p - [x0, y0] + 0.5) * ss - 0.5
    cv2.fillPoly(fine, [np.round(q * 16).astype(np.int32)], 255, cv2.LINE_8, 4)
    out[y0:y1, x0:x1] = cv2.resize(fine, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA) * np.float32(1.0 / 255.0)
    return out


def _segment_distance(q, a, b):
    """Distance (n,) of points ``q`` (n, 2) to the nearest of the segments ``a[i]``-``b[i]`` (m, 2)."""
    best = np.full(len(q), np.inf)
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
    for i in range(len(a)):       # m is a contour's few dozen segments; q is vectorised
        t = np.clip(((q - a[i]) @ d[i]) / dd[i], 0.0, 1.0)
        e = q - (a[i] + t[:, None] * d[i])
        best = np.minimum(best, np.einsum("ij,ij->i", e, e))
    return np.sqrt(best)


def _box(shape, points, margin):
    h, w = int(shape[0]), int(shape[1])
    x0, y0 = max(0, int(np.floor(points[:, 0].min() - margin))), max(0, int(np.floor(points[:, 1].min() - margin)))
    x1 = min(w, int(np.ceil(points[:, 0].max() + margin)) + 1)
    y1 = min(h, int(np.ceil(points[:, 1].max() + margin)) + 1)
    return x0, y0, x1, y1


def _pixel_centres(shape, points, margin):
    """An ``inf`` float32 image of ``shape``, the box within ``margin`` of ``points`` and its pixel
    centres as (x, y) rows (None where the box is empty)."""
    out = np.full((int(shape[0]), int(shape[1])), np.inf, np.float32)
    x0, y0, x1, y1 = _box(shape, points, margin)
    if x1 <= x0 or y1 <= y0:
        return out, (x0, y0, x1, y1), None
    Y, X = np.mgrid[y0:y1, x0:x1]
    return out, (x0, y0, x1, y1), np.column_stack([X.ravel(), Y.ravel()]).astype(np.float64)


def polyline_distance(shape, polyline, *, margin):
    """Distance (px, float32) of each pixel centre to an open polyline; ``inf`` beyond ``margin`` of its box.

    Examples
    --------
    >>> import numpy as np
    >>> d = polyline_distance((5, 8), [[1.0, 2.0], [6.0, 2.0]], margin=3)
    >>> d[:, 3].tolist(), float(d[2, 7])
    ([2.0, 1.0, 0.0, 1.0, 2.0], 1.0)
    """
    p = np.asarray(polyline, np.float64).reshape(-1, 2)
    out, box, q = _pixel_centres(shape, p, margin)
    if q is not None:
        x0, y0, x1, y1 = box
        out[y0:y1, x0:x1] = _segment_distance(q, p[:-1], p[1:]).reshape(y1 - y0, x1 - x0)
    return out


def polygon_distance(shape, polygon, *, margin):
    """Signed distance (px, float32) of each pixel centre to a closed polygon's boundary: negative inside.

    Computed within ``margin`` px of the polygon's box; ``inf`` (outside) beyond it.
    Pixel centres at integers (OpenCV's convention).

    Examples
    --------
    >>> import numpy as np
    >>> d = polygon_distance((8, 8), [[1.5, 2.0], [5.5, 2.0], [5.5, 4.5], [1.5, 4.5]], margin=2)
    >>> d[1:7, 3].tolist()       # rows 1-6 on column 3: the edges at y = 2 and 4.5
    [1.0, -0.0, -1.0, -0.5, 0.5, 1.5]
    """
    p = np.asarray(polygon, np.float64).reshape(-1, 2)
    out, box, q = _pixel_centres(shape, p, margin)
    if q is None:
        return out
    x0, y0, x1, y1 = box
    a, b = p, np.roll(p, -1, axis=0)
    dist = _segment_distance(q, a, b)
    inside = np.zeros(len(q), bool)
    for i in range(len(a)):       # even-odd rule: crossings of a ray to the right
        (ax, ay), (bx, by) = a[i], b[i]
        if ay == by:
            continue
        cross = (ay > q[:, 1]) != (by > q[:, 1])
        xs = ax + (q[:, 1] - ay) * (bx - ax) / (by - ay)
        inside ^= cross & (q[:, 0] < xs)
    out[y0:y1, x0:x1] = np.where(inside, -dist, dist).reshape(y1 - y0, x1 - x0)
    return out


def edge_profile(signed_distance, sigma):
    """Coverage (float32 in [0, 1]) of a shape with a blurred edge, from its signed distance (negative inside).

    The profile across a straight edge is that of a step blurred by a Gaussian of sd ``sigma`` px,
    and it is 1/2 exactly on the boundary, also at a convex corner's tip (a blurred fill's tip
    recedes inside it).

    Examples
    --------
    >>> import numpy as np
    >>> edge_profile(np.array([-2.0, 0.0, 2.0, np.inf]), 1.0).round(3).tolist()
    [0.977, 0.5, 0.023, 0.0]
    """
    from scipy.special import erfc

    d = np.asarray(signed_distance, np.float64)
    return (0.5 * erfc(np.where(np.isfinite(d), d, 1e9) / (np.sqrt(2.0) * float(sigma)))).astype(np.float32)


@lru_cache(maxsize=4)
def _face(size, geometry, photo=None):
    return _Face(size, geometry, photo)


# ------------------------------------------------------------ head, noise
def head_motion(n, *, fps, amplitude_px, seed=0):
    """Smooth random head offsets (n, 2) px, at most ``amplitude_px`` in each direction.

    Low-pass filtered noise (Gaussian, sd 0.6 s), scaled so that its largest
    excursion per axis is ``amplitude_px``.

    Examples
    --------
    >>> h = head_motion(300, fps=30.0, amplitude_px=3.0, seed=1)
    >>> h.shape, round(float(abs(h).max()), 6)
    ((300, 2), 3.0)
    """
    from scipy.ndimage import gaussian_filter1d

    if not np.isfinite(amplitude_px) or amplitude_px < 0 or amplitude_px > 50:
        raise ParameterError(f"head_motion_px must be within 0-50 px, got {amplitude_px!r}")
    if amplitude_px == 0 or n == 0:
        return np.zeros((n, 2))
    rng = np.random.default_rng([int(seed), 7])
    pad = int(3 * fps)
    raw = rng.standard_normal((n + 2 * pad, 2))
    sm = gaussian_filter1d(raw, sigma=0.6 * fps, axis=0, mode="wrap")[pad:pad + n]
    sm = sm - sm.mean(axis=0)
    peak = np.abs(sm).max(axis=0)
    return sm / np.where(peak > 0, peak, 1.0) * amplitude_px


class _NoiseBank:
    """Gaussian sensor noise: a few noise images larger than the frame, read at random offsets.

    Four padded images with 32 x 32 offsets give 4096 distinct noise frames; every
    pixel's noise is an independent rounded Gaussian of sd ``sd`` (8-bit levels).
    """

    _PAD = 32

    def __init__(self, shape, sd, seed, n=4):
        self.sd = float(sd)
        if self.sd <= 0:
            self.pos = None
            return
        rng = np.random.default_rng([int(seed), 11])
        h, w, ch = shape
        self.shape = (h, w)
        self.pos, self.neg = [], []
        for _ in range(n):
            z = np.rint(rng.standard_normal((h + self._PAD, w + self._PAD, ch), dtype=np.float32) * self.sd)
            self.pos.append(np.clip(z, 0, 255).astype(np.uint8))
            self.neg.append(np.clip(-z, 0, 255).astype(np.uint8))
        self.rng = np.random.default_rng([int(seed), 13])

    def apply(self, img):
        import cv2

        if self.pos is None:
            return img
        i, dy, dx = (int(v) for v in self.rng.integers([len(self.pos), self._PAD, self._PAD]))
        h, w = self.shape
        cv2.add(img, self.pos[i][dy:dy + h, dx:dx + w], dst=img)
        cv2.subtract(img, self.neg[i][dy:dy + h, dx:dx + w], dst=img)
        return img


# ------------------------------------------------------------ the frames
def _resample(animation, fps):
    """Region curves (n, 4) and frame times at ``fps`` (the animation's own when equal)."""
    curves = np.column_stack([animation.upper_lip, animation.lower_lip, animation.width, animation.protrusion])
    if fps is None or abs(fps - animation.fps) < 1e-9:
        return np.asarray(animation.t, dtype=float), curves, float(animation.fps)
    n = max(1, int(round(animation.duration * fps)))
    t = np.arange(n) / fps
    out = np.column_stack([np.interp(t, animation.t, curves[:, j]) for j in range(4)])
    return t, out, float(fps)


def _check_animation(animation):
    if not isinstance(animation, Animation):
        raise ParameterError("animation must be a lipcal.synth.Animation (from lipcal.synth.animate)")
    if animation.n_frames == 0:
        raise ParameterError("the animation has no frames; give text with at least one syllable")
    for name in ("upper_lip", "lower_lip", "width", "protrusion"):
        arr = np.asarray(getattr(animation, name), dtype=float)
        if arr.shape != (animation.n_frames,) or not np.all(np.isfinite(arr)):
            raise ParameterError(f"animation.{name} must be {animation.n_frames} finite numbers (mm)")


def _check_photo(photo):
    if photo is not None and not isinstance(photo, FacePhoto):
        raise ParameterError(f"photo must be a lipcal.synth.render.FacePhoto, got {type(photo).__name__}")
    return photo


def _check_common(fps, noise_sd, seed):
    if fps is not None and (not np.isfinite(fps) or not 1.0 <= fps <= 240.0):
        raise ParameterError(f"fps must be within 1-240, got {fps!r}")
    if not np.isfinite(noise_sd) or noise_sd < 0 or noise_sd > 50:
        raise ParameterError(f"noise_sd must be within 0-50 (8-bit levels), got {noise_sd!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed!r}")


def _frames(animation, size, fps, head_motion_px, noise_sd, seed, geometry, photo=None):
    import cv2

    face = _face(tuple(size), geometry, photo)
    t, curves, fps = _resample(animation, fps)
    model = face.model
    contr = model.contractions(curves[:, 0], curves[:, 1], curves[:, 2], curves[:, 3])
    ctrl = model.control_points(contr)[:, :, :2]
    head = head_motion(len(t), fps=fps, amplitude_px=float(head_motion_px), seed=seed)
    noise = _NoiseBank(face.base.shape, noise_sd, seed)
    w, h = face.layout.size
    points = face.layout.to_px(ctrl) + head[:, None, :]

    def gen():
        warm = {}
        for i in range(len(t)):
            img, _ = face.draw(contr[i], contr[i, -1], warm)
            if head[i, 0] != 0.0 or head[i, 1] != 0.0:
                M = np.array([[1.0, 0.0, head[i, 0]], [0.0, 1.0, head[i, 1]]])
                img = cv2.warpAffine(img, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            else:
                img = img.copy()
            img = noise.apply(img)
            yield Frame(i, float(t[i]), img, points[i], head[i])

    return gen(), points, head, fps, face.layout


def render_frames(animation, *, size=(640, 480), fps=None, head_motion_px=0.0, noise_sd=0.0, seed=0,
                  geometry=None, photo=None):
    """Rendered frames of an animation, one at a time (for GIF/PNG and tests).

    Parameters
    ----------
    animation : Animation
    size : tuple of int
        ``(width, height)`` px, even numbers.
    fps : float, optional
        Output frame rate (default: the animation's); curves are interpolated.
    head_motion_px : float
        Peak head translation per axis (px).
    noise_sd : float
        Sensor noise standard deviation (8-bit levels).
    seed : int
        Seeds head motion and noise.
    geometry : FaceGeometry, optional
        Rest mouth (default 50 mm wide).
    photo : FacePhoto, optional
        The face photograph (default scikit-image's astronaut).

    Yields
    ------
    Frame
    """
    _check_animation(animation)
    _check_common(fps, noise_sd, seed)
    size = _check_size(size)
    geometry = geometry if geometry is not None else FaceGeometry()
    gen, *_ = _frames(animation, size, fps, head_motion_px, noise_sd, seed, geometry, _check_photo(photo))
    return gen


def render_video(animation, path, *, size=(640, 480), fps=None, audio=False, head_motion_px=0.0, noise_sd=0.0,
                 crf=23, seed=0, progress=None, geometry=None, preset="medium", threads=1, photo=None):
    """Render an animation to an H.264 MP4 (atomically: a temp file beside ``path``, renamed at the end).

    Parameters
    ----------
    animation : Animation
    path : str or Path
        Output ``.mp4``.
    size, fps, head_motion_px, noise_sd, seed, geometry, photo
        As :func:`render_frames`.
    audio : bool
        Add the Mandarin speech track (espeak-ng, :mod:`lipcal.synth.audio`) as AAC.
    crf : int
        x264 constant rate factor, 0-51 (lower: better quality, bigger file).
    progress : callable, optional
        ``progress(done, total)`` after each frame.
    preset : str
        x264 preset (``ultrafast`` ... ``veryslow``).
    threads : int
        Encoder threads (default one; 0: x264 decides).

    Returns
    -------
    RenderResult
    """
    import av

    _check_animation(animation)
    _check_common(fps, noise_sd, seed)
    size = _check_size(size)
    if not isinstance(crf, (int, np.integer)) or not 0 <= crf <= 51:
        raise ParameterError(f"crf must be an integer within 0-51, got {crf!r}")
    presets = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow")
    if preset not in presets:
        raise ParameterError(f"preset must be one of {', '.join(presets)}, got {preset!r}")
    path = Path(path)
    if path.suffix.lower() not in (".mp4", ".m4v", ".mov"):
        raise ParameterError(f"output must be an .mp4 (or .mov) file, got {path.name}")
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise ParameterError(f"cannot write {path}: folder {directory} does not exist")
    geometry = geometry if geometry is not None else FaceGeometry()
    speech = None
    if audio:
        from .audio import synthesize_speech

        speech = synthesize_speech(animation)          # raises if espeak-ng is missing
    gen, points, head, fps_out, layout = _frames(animation, size, fps, head_motion_px, noise_sd, seed, geometry,
                                                 _check_photo(photo))
    n = len(points)
    temps = []

    def temp(suffix):
        fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix, dir=directory)
        os.close(fd)
        temps.append(name)
        return name

    try:
        video_tmp = temp(".mp4")
        _encode_video(gen, video_tmp, size=size, fps=fps_out, crf=crf, preset=preset, threads=threads,
                      progress=(None if progress is None else (lambda i: progress(i, n))))
        out_tmp = video_tmp
        if speech is not None:
            # the two streams are encoded apart and muxed by stream copy, interleaved by time
            audio_tmp = temp(".m4a")
            _encode_audio(*speech, audio_tmp)
            out_tmp = temp(".mp4")
            _mux(video_tmp, audio_tmp, out_tmp)
        os.chmod(out_tmp, 0o644)
        os.replace(out_tmp, path)
    except av.error.FFmpegError as exc:
        raise VideoError(f"cannot encode {path}: {exc}") from None
    finally:
        for name in temps:
            try:
                os.unlink(name)
            except FileNotFoundError:
                pass
    return RenderResult(path, n, fps_out, tuple(size), layout.mm_per_px, points, head)


def _encode_video(frames, path, *, size, fps, crf, preset, threads, progress):
    import av
    import cv2

    rate = Fraction(fps).limit_denominator(1001)
    frame_tb = Fraction(1, 1) / rate
    with av.open(path, "w", format="mp4") as container:
        vs = container.add_stream("libx264", rate=rate)
        vs.width, vs.height = size
        vs.pix_fmt = "yuv420p"
        vs.time_base = frame_tb
        vs.options = {"crf": str(int(crf)), "preset": preset}
        vs.codec_context.thread_count = int(threads)
        for frame in frames:
            # BT.601 limited range, as swscale would, but faster
            vf = av.VideoFrame.from_ndarray(cv2.cvtColor(frame.image, cv2.COLOR_RGB2YUV_I420), format="yuv420p")
            vf.pts = frame.index
            vf.time_base = frame_tb
            container.mux(vs.encode(vf))
            if progress is not None:
                progress(frame.index + 1)
        container.mux(vs.encode(None))


def _encode_audio(samples, sr, path):
    import av

    with av.open(path, "w", format="mp4") as container:
        ast = container.add_stream("aac", rate=sr)
        ast.layout = "mono"
        for af in _audio_frames(samples, sr):
            container.mux(ast.encode(af))
        container.mux(ast.encode(None))


def _mux(video_path, audio_path, path):
    """Copy the packets of a video-only and an audio-only file into one MP4, interleaved by time."""
    import av

    with av.open(video_path) as vin, av.open(audio_path) as ain, av.open(path, "w", format="mp4") as out:
        vs_in, as_in = vin.streams.video[0], ain.streams.audio[0]
        vs_out = out.add_stream_from_template(vs_in)
        as_out = out.add_stream_from_template(as_in)
        packets = []
        for src, dst in ((vin.demux(vs_in), vs_out), (ain.demux(as_in), as_out)):
            for pkt in src:
                if pkt.dts is None:
                    continue
                packets.append((float(pkt.dts * pkt.time_base), 0 if dst is vs_out else 1, pkt, dst))
        packets.sort(key=lambda item: (item[0], item[1]))
        for _, _, pkt, dst in packets:
            pkt.stream = dst
            out.mux(pkt)


def _audio_frames(samples, sr, chunk=1024):
    import av

    x = np.asarray(samples, dtype=np.float32)
    for start in range(0, len(x), chunk):
        block = x[start:start + chunk]
        if len(block) < chunk:
            block = np.concatenate([block, np.zeros(chunk - len(block), np.float32)])
        af = av.AudioFrame.from_ndarray(block[None, :], format="fltp", layout="mono")
        af.sample_rate = sr
        af.pts = start
        af.time_base = Fraction(1, sr)
        yield af


def write_gif(frames, path, *, fps=15.0, every=2, width=320):
    """Write frames (an iterable of :class:`Frame`) as an animated GIF via PyAV, atomically.

    Every ``every``-th frame is kept and scaled to ``width`` px.
    """
    import av
    import cv2

    path = Path(path)
    if not isinstance(every, int) or every < 1:
        raise ParameterError(f"every must be an integer >= 1, got {every!r}")
    with atomic_output(path, suffix=".gif") as tmp:
        with av.open(tmp, "w", format="gif") as container:
            st = None
            k = 0
            for fr in frames:
                if fr.index % every:
                    continue
                h0, w0 = fr.image.shape[:2]
                hh = int(round(h0 * width / w0)) // 2 * 2
                img = cv2.resize(fr.image, (width, hh), interpolation=cv2.INTER_AREA)
                if st is None:
                    st = container.add_stream("gif", rate=Fraction(fps).limit_denominator(1001))
                    st.width, st.height = width, hh
                    st.pix_fmt = "rgb8"
                vf = av.VideoFrame.from_ndarray(img, format="rgb24").reformat(format="rgb8")
                vf.pts = k
                k += 1
                container.mux(st.encode(vf))
            if st is None:
                raise ParameterError("no frames to write")
            container.mux(st.encode(None))


def write_png_frames(frames, folder, *, every=1, prefix="frame"):
    """Write frames (an iterable of :class:`Frame`) as ``<prefix>_<index>.png`` files, each atomically.

    Returns the number of files written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> write_png_frames(render_frames(demo_animation(0.1), size=(160, 120)), d)
    3
    >>> sorted(p.name for p in d.iterdir())
    ['frame_00000.png', 'frame_00001.png', 'frame_00002.png']
    """
    import cv2

    from ..profile import atomic_write_bytes

    folder = Path(folder)
    if not folder.is_dir():
        raise ParameterError(f"cannot write PNG frames: folder {folder} does not exist")
    if not isinstance(every, int) or every < 1:
        raise ParameterError(f"every must be an integer >= 1, got {every!r}")
    n = 0
    for fr in frames:
        if fr.index % every:
            continue
        ok, buf = cv2.imencode(".png", np.ascontiguousarray(fr.image[:, :, ::-1]))
        if not ok:
            raise VideoError(f"cannot encode frame {fr.index} as PNG")
        atomic_write_bytes(folder / f"{prefix}_{fr.index:05d}.png", buf.tobytes())
        n += 1
    return n


def demo_animation(duration=1.0, *, fps=30.0, rate=190.0):
    """A small hand-made :class:`Animation` (sinusoidal opening and rounding) for examples and tests.

    Not speech: the real front end is :func:`lipcal.synth.animate`.

    Examples
    --------
    >>> a = demo_animation(0.5)
    >>> a.n_frames, bool(a.aperture.min() >= 0)
    (15, True)
    """
    n = max(1, int(round(duration * fps)))
    t = np.arange(n) / fps
    ph = 2 * np.pi * 2.5 * t
    open_ = 0.5 - 0.5 * np.cos(ph)
    upper = 3.0 * open_
    lower = 7.0 * open_
    width = -6.0 * np.sin(0.5 * ph) ** 2 + 2.0 * open_
    prot = 3.0 * np.sin(0.5 * ph) ** 2
    return Animation(fps=float(fps), t=t, upper_lip=upper, lower_lip=lower, width=width, protrusion=prot,
                     upper_raw=upper, lower_raw=lower, viseme=np.zeros(n, dtype=int), rate=float(rate),
                     text="demo")
