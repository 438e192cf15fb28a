"""Finding the face and the lips in a frame, with nothing to download.

The face box comes from OpenCV's bundled Haar frontal-face cascade
(``cv2.data.haarcascades``). Inside the lower part of the box the lips are
segmented by colour: the pseudo-hue ``R / (R + G)`` is higher on the lips than
on the skin around them (Hulbert & Poggio 1998), so an Otsu threshold of it,
the connected component nearest the mouth's expected place, and the dark
mouth opening inside that component give the lip contour. Six points are read
off the contour (:data:`POINT_NAMES`): the two corners (the component's
extreme columns), and on the column midway between the corners the outer edge
of the upper lip, the inner edges of the upper and lower lip (the top and
bottom of the dark opening, or the dark seam between closed lips) and the outer
edge of the lower lip.

Before lips found by colour are trusted, the exposure of the region they were
searched in is checked (:func:`measure_exposure`, :func:`check_exposure`): a
picture so dark that the face spans only a few grey levels (the pseudo-hue is
then quantisation noise, and H.264 codes the dim colour in blocks) or so blown
out that most of the mouth region is clipped to white (the lips' edges are gone)
is refused with an :class:`~lipcal.errors.ExposureError` that says by how much.

Detection gives the points to a pixel or so; the tracker
(:mod:`lipcal.tracking.flow`, :mod:`lipcal.tracking.track`) refines and follows them. Where
detection fails -- a face in profile, a beard, unusual lighting -- the six
points of frame 0 can be given by hand (:func:`load_points`).

The ``--init`` JSON format
--------------------------
An object with the frame the points belong to (only 0 is accepted for now) and
the six points in image pixels (x right, y down, as displayed)::

    {"frame": 0,
     "points": {"left_corner": [261.0, 300.5], "right_corner": [379.0, 300.0],
                "upper_outer": [320.0, 285.0], "upper_inner": [320.0, 299.0],
                "lower_inner": [320.0, 301.0], "lower_outer": [320.0, 318.0]}}

A list of six ``[x, y]`` pairs in :data:`POINT_NAMES` order is accepted for
``"points"`` too. ``left_corner`` is the corner on the image's left.

Examples
--------
>>> import numpy as np
>>> from lipcal.tracking.face import lip_points_from_mask
>>> mask = np.zeros((60, 100), bool)
>>> mask[20:27, 20:81] = True          # upper lip
>>> mask[29:38, 20:81] = True          # lower lip, a 2-pixel opening between
>>> opening = np.zeros_like(mask)
>>> opening[27:29, 22:79] = True
>>> pts = lip_points_from_mask(mask | opening, opening)
>>> [tuple(round(float(v), 1) for v in p) for p in pts]
[(20.0, 28.6), (80.0, 28.6), (50.0, 19.5), (50.0, 26.5), (50.0, 28.5), (50.0, 37.5)]
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ExposureError, NoFaceFoundError, ParameterError
from .points import POINT_NAMES

__all__ = [
    "POINT_NAMES",
    "Exposure",
    "FaceBox",
    "LipDetection",
    "check_exposure",
    "detect_faces",
    "exposure_ok",
    "match_level",
    "find_lips",
    "lip_points_from_mask",
    "load_points",
    "measure_exposure",
    "mouth_exposure",
    "mouth_roi",
    "save_points",
    "validate_points",
]



@dataclass(frozen=True)
class FaceBox:
    """A face's bounding box in image pixels (x, y: top-left corner)."""

    x: float
    y: float
    w: float
    h: float

    @property
    def center(self):
        return np.array([self.x + self.w / 2.0, self.y + self.h / 2.0])


@dataclass(frozen=True)
class LipDetection:
    """The lips found in one frame.

    Attributes
    ----------
    points : ndarray, shape (6, 2)
        The six lip points in :data:`POINT_NAMES` order (image px).
    face : FaceBox
        The face box the lips were searched in.
    score : float
        In [0, 1]: how clearly the lips stand out from the skin (Fisher
        separation of the pseudo-hue, squashed to [0, 1]) times a shape plausibility.
    mask : ndarray of bool
        The lip+opening mask in the coordinates of ``roi``.
    roi : tuple of int
        ``(x0, y0, x1, y1)`` of the searched region.
    """

    points: np.ndarray
    face: FaceBox
    score: float
    mask: np.ndarray
    roi: tuple


# ------------------------------------------------------------------ points
def validate_points(points, *, shape=None, name="points"):
    """Check six finite lip points (and that they lie inside an image of ``shape``).

    Returns the points as a float64 ``(6, 2)`` array.

    Raises
    ------
    ParameterError
        Wrong shape, non-finite values, points outside the image, or corners not
        left/right of each other.
    """
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be six [x, y] pairs of numbers") from None
    if p.shape != (6, 2):
        raise ParameterError(f"{name} must be six [x, y] pairs ({', '.join(POINT_NAMES)}), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ParameterError(f"{name} must be finite numbers")
    if shape is not None:
        h, w = shape[:2]
        if np.any(p < 0) or np.any(p[:, 0] > w - 1) or np.any(p[:, 1] > h - 1):
            raise ParameterError(f"{name} lie outside the {w}x{h} frame; give image pixels (x right, y down)")
    if p[0, 0] >= p[1, 0]:
        raise ParameterError(f"{name}: left_corner (x={p[0, 0]:g}) must be left of right_corner (x={p[1, 0]:g})")
    return p


def load_points(path):
    """Read six lip points of frame 0 from a JSON file (format in the module docs).

    Raises
    ------
    ParameterError
        Missing file, bad JSON, a frame other than 0, or bad points.
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"{path}: no such points file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ParameterError(f"{path}: not a JSON points file ({exc})") from None
    if isinstance(data, dict):
        frame = data.get("frame", 0)
        if frame != 0:
            raise ParameterError(f"{path}: points must be for frame 0, got frame {frame!r}")
        pts = data.get("points")
    else:
        pts = data
    if isinstance(pts, dict):
        missing = [n for n in POINT_NAMES if n not in pts]
        if missing:
            raise ParameterError(f"{path}: points lack {', '.join(missing)}")
        pts = [pts[n] for n in POINT_NAMES]
    if pts is None:
        raise ParameterError(f'{path}: no "points" in the file')
    return validate_points(pts, name=f"{path}: points")


def save_points(points, path):
    """Write six lip points as an ``--init`` JSON file (atomically)."""
    from ..atomic import atomic_write_bytes

    p = validate_points(points)
    data = {"frame": 0, "points": {n: [float(x), float(y)] for n, (x, y) in zip(POINT_NAMES, p)}}
    atomic_write_bytes(path, (json.dumps(data, indent=2) + "\n").encode("utf-8"))


# -------------------------------------------------------------------- face
_CASCADES = threading.local()
"""This thread's face cascade (``.cascade``). OpenCV's ``CascadeClassifier`` keeps its working
buffers in the object, so two threads detecting with one classifier at once get each other's
faces and lips (measured on the sample videos' faces at half size: 3 threads at once got other
boxes in 10 of 10 rounds, lip points up to 1 px off, 7 px with 4 threads). So each thread loads
its own from the bundled file (~40 ms, once per thread)."""


def _cascade():
    """The calling thread's Haar frontal-face cascade, loaded from OpenCV's bundled file on first use."""
    cascade = getattr(_CASCADES, "cascade", None)
    if cascade is None:
        import cv2

        path = Path(cv2.data.haarcascades) / "haarcascade_frontalface_default.xml"
        cascade = cv2.CascadeClassifier(str(path))
        if cascade.empty():  # pragma: no cover - a broken OpenCV install
            raise NoFaceFoundError(f"OpenCV's face cascade {path} could not be loaded; reinstall "
                                   "opencv-contrib-python-headless or give --init points.json")
        _CASCADES.cascade = cascade
    return cascade


def detect_faces(image, *, min_size=24):
    """Frontal faces in an image, largest first (OpenCV's Haar cascade).

    Parameters
    ----------
    image : ndarray, (h, w, 3) BGR or (h, w) gray, uint8
    min_size : int, optional
        Smallest face side searched (px).

    Returns
    -------
    list of FaceBox
    """
    import cv2

    img = np.asarray(image)
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
    gray = cv2.equalizeHist(np.ascontiguousarray(gray, dtype=np.uint8))
    found = _cascade().detectMultiScale(gray, scaleFactor=1.1, minNeighbors=4,
                                        minSize=(int(min_size), int(min_size)))
    boxes = [FaceBox(float(x), float(y), float(w), float(h)) for x, y, w, h in found]
    return sorted(boxes, key=lambda b: -b.w * b.h)


# -------------------------------------------------------------------- lips
def _opening_run(flags, max_gap):
    """The longest run of True in a 1-D bool array once runs apart by at most ``max_gap`` False
    values are joined: (start, stop), or None."""
    runs, start = [], None
    for i, f in enumerate(list(flags) + [False]):
        if f and start is None:
            start = i
        elif not f and start is not None:
            if runs and start - runs[-1][1] <= max_gap:
                runs[-1] = (runs[-1][0], i)
            else:
                runs.append((start, i))
            start = None
    return max(runs, key=lambda r: r[1] - r[0]) if runs else None


MAX_OPENING_GAP = 0.08
"""Widest band of lip-coloured pixels (in mouth widths) inside the opening that is not a lip.

An open mouth shows upper teeth, the dark cavity, the tongue and the lower teeth; the edge
between two of them can be as red as a lip for a few pixels and would split the opening, the
inner point then landing on a tooth's edge (measured: lower_inner up to 22 px off on the sample
videos' open frames). A lip at the middle of the mouth is 0.14-0.2 mouth widths thick (upper and
lower vermilion ~7-10 mm of a ~50 mm mouth, thinned when stretched open), so a band under 0.08
is a detail of the opening, not a lip.
"""


def lip_points_from_mask(mask, opening, *, gray=None):
    """The six lip points from a lip mask and the mouth opening inside it.

    Parameters
    ----------
    mask : ndarray of bool, (h, w)
        Lips together with the opening between them (one blob).
    opening : ndarray of bool, (h, w)
        The dark opening between the lips (may be empty: lips closed). On the middle column its
        longest run is taken, bands of non-opening pixels thinner than :data:`MAX_OPENING_GAP`
        mouth widths inside it (the edge of a tooth) being counted as opening.
    gray : ndarray, (h, w), optional
        Luma, used to find the seam of closed lips (its darkest row on the middle
        column); without it the seam is the middle of the mouth.

    Returns
    -------
    ndarray, shape (6, 2)
        Points in :data:`POINT_NAMES` order, in the mask's pixel coordinates.
        Edges lie half a pixel outside the last pixel of a region (the boundary
        between pixels), corners at the centre of the extreme column.

    Raises
    ------
    NoFaceFoundError
        The mask is empty.
    """
    mask = np.asarray(mask, bool)
    opening = np.asarray(opening, bool) & mask
    cols = np.nonzero(mask.any(axis=0))[0]
    if cols.size == 0:
        raise NoFaceFoundError("no lip pixels in the mask")
    x0, x1 = int(cols[0]), int(cols[-1])

    def corner(x):
        ys = np.nonzero(mask[:, x])[0]
        return np.array([float(x), float(ys.mean())])

    left, right = corner(x0), corner(x1)
    xm = int(round((x0 + x1) / 2.0))
    band = range(max(0, xm - 1), min(mask.shape[1], xm + 2))
    tops, bottoms, itops, ibots, seams = [], [], [], [], []
    for x in band:
        ys = np.nonzero(mask[:, x])[0]
        if ys.size == 0:
            continue
        tops.append(ys[0] - 0.5)
        bottoms.append(ys[-1] + 0.5)
        run = _opening_run(opening[:, x], MAX_OPENING_GAP * (x1 - x0 + 1))
        if run is not None:
            itops.append(run[0] - 0.5)
            ibots.append(run[1] - 0.5)
        elif gray is not None:
            col = np.asarray(gray, np.float64)[ys[0]:ys[-1] + 1, x]
            inner = col[1:-1] if col.size > 4 else col
            seams.append(ys[0] + (1 if col.size > 4 else 0) + float(np.argmin(inner)))
        else:
            seams.append((ys[0] + ys[-1]) / 2.0)
    if not tops:
        raise NoFaceFoundError("the lip mask has no middle column")
    if itops and len(itops) >= len(seams):
        ui, li = float(np.median(itops)), float(np.median(ibots))
    else:
        ui = li = float(np.median(seams))
    return np.array([left, right,
                     [float(xm), float(np.median(tops))], [float(xm), ui],
                     [float(xm), li], [float(xm), float(np.median(bottoms))]])


TALL_BOTTOM = 1.25
"""Bottom of the search region, in face-box heights below the box's top, when the lips reach the
usual bottom (1.02): the lower lip of a mouth open as wide as speech opens it (~40 mm, on a face
box ~150 mm high ~0.25 h below its rest place, ~0.9 h) lies above 1.2 h."""


def _pseudo_hue(bgr):
    b = bgr.astype(np.float32)
    return b[..., 2] / (b[..., 2] + b[..., 1] + 1.0)


def _lip_roi(face, shape, *, bottom=1.02):
    h, w = shape[:2]
    x0 = int(max(0, face.x + 0.15 * face.w))
    x1 = int(min(w, face.x + 0.85 * face.w))
    y0 = int(max(0, face.y + 0.6 * face.h))
    y1 = int(min(h, face.y + bottom * face.h))
    return x0, y0, x1, y1


def mouth_roi(points, shape):
    """``(x0, y0, x1, y1)`` around six lip points, as :func:`find_lips` would search for that mouth.

    The search region of a face box of width ``w`` is 0.70 w wide and 0.42 w high, and a
    frontal mouth at rest is about 0.39 w wide (66 px in a 168 px box on the synthetic
    face): so 1.8 and 1.08 mouth widths, centred on the mouth.
    """
    p = np.asarray(points, np.float64)
    h, w = shape[:2]
    width = max(4.0, float(np.linalg.norm(p[1] - p[0])))
    cx, cy = p[:, 0].mean(), 0.5 * (p[2, 1] + p[5, 1])
    x0, x1 = int(max(0, np.floor(cx - 0.9 * width))), int(min(w, np.ceil(cx + 0.9 * width)))
    y0, y1 = int(max(0, np.floor(cy - 0.54 * width))), int(min(h, np.ceil(cy + 0.54 * width)))
    return x0, y0, x1, y1


MIN_GREY_SPAN = 24.0
"""Fewest grey levels (2nd to 98th percentile of luma) the mouth's search region must span.

Argument: the lips are found by their pseudo-hue R/(R+G), which exceeds the skin's by
0.034-0.10 on real lips (:data:`MIN_HUE_CONTRAST`). With the skin at channel level c (the
mouth opening being near black, the region's span is about the skin's level), one grey
level of R moves the pseudo-hue by about 1/(4c); a threshold between lips and skin needs
the weakest contrast to cover about three such steps, so c >= 3 / (4 * 0.034) ~ 22.
Measured on the bad-input face dimmed by ffmpeg: x0.16 (span 21-22) still tracks within
2.3 px, x0.12 (span 15-19) is off by 5.7 px and x0.08 (span 10-15) by ~21 px; the clean
sample videos span 134-137 levels, carphone_pristine 104-114 and carphone_distorted 70-93.
24 (the argued 22, rounded up) refuses every frame of x0.12 (15-19 levels; 20 let some of
its frames through) and, conservatively, x0.16, which is near the 3 px bound anyway.
"""

CLIP_LEVEL = 250
"""Luma at or above which a pixel counts as clipped to white (255 less H.264's ripple)."""

MAX_CLIPPED = 0.7
"""Largest fraction of the mouth's search region that may be clipped to white.

Argument: the lips and their opening cover 6.5-15% of the search region on clean frames
(measured: synthetic face median 15%, carphone 9%, so ~12%). A lip's outer edge is found
(by the segmentation) and followed (by the flow's windows) against the skin beside it: a
band of skin about one lip thickness (~11 px on a 66 px wide mouth) around the mouth,
which with the lips makes an ellipse of (66 + 22) x (25 + 22) px, ~2.5 times the lips'
area. So about 2.5 x 12% = 30% of the region must keep its grey levels: at most 70% may be
clipped. Measured on the bad-input face brightened by ffmpeg (gain, then clipped): x2
(59-67% clipped) still tracks within 0.6 px; x2.5 (76%) puts confident points 11 px off,
x3 (the bad-input ``blown_out``, 83-94%) 13 px off; clean videos
clip 0-0.5%.
"""


@dataclass(frozen=True)
class Exposure:
    """How well exposed a region of a picture is.

    Attributes
    ----------
    grey_span : float
        Grey levels spanned by the region's luma (98th minus 2nd percentile).
    clipped : float
        Fraction of the region's pixels at or above :data:`CLIP_LEVEL`.
    roi : tuple of int
        ``(x0, y0, x1, y1)`` of the region.
    level : float
        The region's median grey level.
    """

    grey_span: float
    clipped: float
    roi: tuple
    level: float = float("nan")


def measure_exposure(image, roi):
    """Grey-level span and clipped fraction of a region of an image.

    Parameters
    ----------
    image : ndarray, (h, w, 3) uint8 BGR or (h, w) uint8 gray
    roi : tuple of int
        ``(x0, y0, x1, y1)``, e.g. :func:`mouth_roi`.

    Returns
    -------
    Exposure

    Raises
    ------
    ParameterError
        Not a uint8 image, or an empty region.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.zeros((20, 20), np.uint8)
    >>> img[:, 10:] = 255                       # half black, half white
    >>> e = measure_exposure(img, (0, 0, 20, 20))
    >>> e.grey_span, round(e.clipped, 2)
    (255.0, 0.5)
    """
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3):
        raise ParameterError(f"measure_exposure needs a uint8 gray or BGR image, got {img.shape} {img.dtype}")
    x0, y0, x1, y1 = (int(v) for v in roi)
    patch = img[max(0, y0):max(0, y1), max(0, x0):max(0, x1)]
    if patch.size == 0:
        raise ParameterError(f"measure_exposure: the region {roi} holds no pixels of the {img.shape[1]}x"
                             f"{img.shape[0]} image")
    gray = cv2.cvtColor(np.ascontiguousarray(patch), cv2.COLOR_BGR2GRAY) if patch.ndim == 3 else patch
    # Percentiles from the histogram (as np.percentile's linear interpolation between order
    # statistics, but without a sort: this runs on every tracked frame).
    cum = np.cumsum(np.bincount(np.asarray(gray, np.uint8).ravel(), minlength=256))
    n = int(cum[-1])

    def percentile(q):
        pos = q / 100.0 * (n - 1)
        i = int(np.floor(pos))
        a, b = np.searchsorted(cum, [i, min(i + 1, n - 1)], side="right")
        return float(a + (pos - i) * (b - a))

    lo, mid, hi = percentile(2), percentile(50), percentile(98)
    return Exposure(grey_span=hi - lo, clipped=float(n - cum[CLIP_LEVEL - 1]) / n,
                    roi=(x0, y0, x1, y1), level=mid)


def check_exposure(exposure, *, grey_span=True):
    """Refuse a region too dark (too few grey levels) or too blown out to find the lips in.

    Parameters
    ----------
    exposure : Exposure
    grey_span : bool, optional
        Check the grey-level span (default True). The tracker checks it for given
        ``init`` points too: from the true points, the flow on an 8%-brightness picture
        (10-15 grey levels) still put confident frames 3.1-3.5 px off the clean video's
        lip displacements (a fifth of the lower lip's travel there), so a picture too dark
        to find the lips in is also too dark to follow them.

    Returns
    -------
    Exposure
        The same, when it passes.

    Raises
    ------
    ExposureError
        Span below :data:`MIN_GREY_SPAN`, or clipped fraction above :data:`MAX_CLIPPED`.

    Examples
    --------
    >>> check_exposure(Exposure(grey_span=11.0, clipped=0.0, roi=(0, 0, 10, 10)))
    Traceback (most recent call last):
    ...
    lipcal.errors.ExposureError: the picture is too dark ...
    """
    if exposure.clipped > MAX_CLIPPED:
        raise ExposureError(
            f"the picture is blown out: {exposure.clipped:.0%} of the mouth's region is clipped to white "
            f"(at most {MAX_CLIPPED:.0%} may be, or the lips' edges are lost); record again with less light on "
            "the face or a lower exposure (clipped pixels cannot be recovered)",
            measure="clipped", value=exposure.clipped, limit=MAX_CLIPPED)
    if grey_span and exposure.grey_span < MIN_GREY_SPAN:
        raise ExposureError(
            f"the picture is too dark to find and follow the lips: the mouth's region spans only "
            f"{exposure.grey_span:.0f} grey levels (at least {MIN_GREY_SPAN:g} are needed); light the face "
            "and record again (brightening the file afterwards does not bring back what the encoder dropped)",
            measure="grey_span", value=exposure.grey_span, limit=MIN_GREY_SPAN)
    return exposure


def mouth_exposure(image, points):
    """:func:`measure_exposure` of the region around six lip points (:func:`mouth_roi`).

    Returns None where that region lies outside the picture (nothing to judge).
    """
    img = np.asarray(image)
    x0, y0, x1, y1 = mouth_roi(points, img.shape)
    if x1 <= x0 or y1 <= y0:
        return None
    return measure_exposure(img, (x0, y0, x1, y1))


def exposure_ok(exposure, *, grey_span=True):
    """Whether a region is exposed well enough to trust lip points in it (None: True).

    The per-frame form of :func:`check_exposure`, for a tracker to flag frames where the
    light changed.

    Examples
    --------
    >>> import numpy as np
    >>> pts = [[40, 30], [60, 30], [50, 26], [50, 29], [50, 31], [50, 34]]
    >>> img = np.random.default_rng(0).integers(0, 200, (60, 100)).astype(np.uint8)
    >>> dim = mouth_exposure(img // 20, pts)
    >>> exposure_ok(mouth_exposure(img, pts)), exposure_ok(dim), exposure_ok(dim, grey_span=False)
    (True, False, True)
    """
    if exposure is None:
        return True
    return exposure.clipped <= MAX_CLIPPED and (not grey_span or exposure.grey_span >= MIN_GREY_SPAN)


LEVEL_TOLERANCE = 0.1
"""Relative change of the mouth region's median grey level beyond which :func:`match_level` rescales.

With constant light the median moves by up to 5% on the synthetic videos (the dark mouth
opening grows and shrinks: measured 0.949-1.011 of frame 0's level); a larger change is
the light (auto-exposure, a lamp; carphone's level wanders by up to 13% on its confident
frames). Smaller changes are left alone: rescaling would only add rounding to a clean video.
"""


def match_level(image, exposure, reference, *, tolerance=LEVEL_TOLERANCE):
    """Rescale a gray frame's grey levels so its mouth region's median matches a reference's.

    Optical flow assumes that a point keeps its brightness; a change of the light breaks
    that for every point at once, and the flow of the frames where it happens jumps. A gain
    (the light's own effect on a linear sensor, to within gamma) undoes it.

    Parameters
    ----------
    image : ndarray (h, w) uint8
    exposure, reference : Exposure or None
        The frame's and the reference frame's (:func:`mouth_exposure`).
    tolerance : float, optional
        Relative level change below which the frame is returned as it is.

    Returns
    -------
    ndarray
        ``image`` itself, or a rescaled uint8 copy (saturating).

    Examples
    --------
    >>> import numpy as np
    >>> ref = Exposure(100.0, 0.0, (0, 0, 4, 4), level=120.0)
    >>> img = np.full((4, 4), 60, np.uint8)
    >>> int(match_level(img, Exposure(0.0, 0.0, (0, 0, 4, 4), level=60.0), ref)[0, 0])
    120
    >>> match_level(img, Exposure(0.0, 0.0, (0, 0, 4, 4), level=115.0), ref) is img
    True
    """
    import cv2

    if exposure is None or reference is None or not exposure.level > 0 or not reference.level > 0:
        return image
    gain = reference.level / exposure.level
    if abs(gain - 1.0) <= tolerance:
        return image
    return cv2.convertScaleAbs(np.asarray(image), alpha=float(gain))


MIN_HUE_CONTRAST = 0.01
"""Least pseudo-hue excess of the lips over the skin around them.

Measured: 0.034-0.10 on the sample videos' lips and 0.047-0.053 on carphone's (a real
face), 0.0002 on a grey texture that the face cascade mistook for a face (whose Fisher
ratio alone, being scale-free, passed). 0.01 lies well between.
"""

_CAVITY_LUMA = 0.4
"""Luma, as a fraction of the search region's median (the skin's), below which a pixel is the
mouth's dark opening rather than lip. Measured on the sample videos' open mouths (luma / skin):
cavity 0.12, lips 0.66-0.76, teeth 0.99; 0.4 lies between the cavity and the lips with room for
lips darker than these.
"""

# Thresholds tried on the pseudo-hue (percentiles of the search region): the lips
# cover roughly 5-35% of it, depending on the face box and how open the mouth is.
_PERCENTILES = (65, 70, 75, 80, 85, 90, 93)


def _segment_lips(bgr, face, roi):
    """Lip mask (lips + opening), opening mask, luma and a score inside ``roi``.

    Tries several thresholds of the pseudo-hue; for each, the connected component
    that is wide, central and lies about where a mouth is; keeps the one that is
    most separated from the skin around it (Fisher ratio of the pseudo-hue).
    """
    import cv2

    x0, y0, x1, y1 = roi
    patch = bgr[y0:y1, x0:x1]
    if patch.shape[0] < 8 or patch.shape[1] < 12:
        return None
    hue = cv2.GaussianBlur(_pseudo_hue(patch), (0, 0), max(0.7, face.w / 120.0))
    gray = cv2.cvtColor(patch, cv2.COLOR_BGR2GRAY)
    ph, pw = hue.shape
    cx_face = face.x + face.w / 2.0 - x0
    # The mouth's opening (the oral cavity) is often redder in pseudo-hue than the lips but far
    # darker than the skin: the region's median luma is the skin's (the lips and the opening
    # cover under half of it).
    dark = gray < _CAVITY_LUMA * float(np.median(gray))
    best = None
    for q in _PERCENTILES:
        thr = np.percentile(hue, q)
        lip = (hue > thr).astype(np.uint8)
        n, labels, stats, cents = cv2.connectedComponentsWithStats(lip, connectivity=8)
        for k in range(1, n):
            x, y, bw, bh, area = stats[k]
            if bw < 0.15 * face.w or bw > 0.75 * face.w or area < 12 or bh < 3:
                continue
            off = abs(cents[k][0] - cx_face) / face.w
            if off > 0.15 or bh > 1.2 * bw:
                continue
            comp = labels == k
            lip_px = comp & ~dark
            if lip_px.sum() < 0.5 * area:
                continue  # mostly the dark opening: not a lip (the lips are the blob around it)
            # An open mouth splits the lips into two blobs with the dark opening between:
            # join the blobs above or below this one that share its columns.
            partners = [j for j in range(1, n) if j != k and stats[j][4] >= 0.2 * area
                        and min(x + bw, stats[j][0] + stats[j][2]) - max(x, stats[j][0])
                        >= 0.5 * min(bw, stats[j][2])
                        and max(stats[j][1] - (y + bh), y - (stats[j][1] + stats[j][3])) < 0.35 * bw]
            filled = np.zeros((ph, pw), np.uint8)
            if partners:
                comp = comp | np.isin(labels, partners)
                ys, xs = np.nonzero(comp)
                hull = cv2.convexHull(np.stack([xs, ys], axis=1).astype(np.int32))
                cv2.drawContours(filled, [hull], -1, 1, thickness=-1)
            else:
                kk = max(3, int(round(bh * 0.5)) | 1)
                closed = cv2.morphologyEx(comp.astype(np.uint8), cv2.MORPH_CLOSE,
                                          cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kk, kk)))
                contours, _ = cv2.findContours(closed, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
                contour = max(contours, key=cv2.contourArea)
                cv2.drawContours(filled, [contour], -1, 1, thickness=-1)
            filled = filled.astype(bool) | comp
            ring = cv2.dilate(filled.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool) & ~filled
            if ring.sum() < 8:
                continue
            a, b = hue[comp & ~dark], hue[ring]
            if a.mean() - b.mean() < MIN_HUE_CONTRAST:
                continue
            fisher = (a.mean() - b.mean()) ** 2 / (a.var() + b.var() + 1e-12)
            score = float(1.0 - np.exp(-fisher)) * (1.0 - off)
            if best is None or score > best[0]:
                best = (score, filled, comp)
    if best is None:
        return None
    score, filled, comp = best
    # The opening between the lips: inside the mouth and much darker than the lips (the
    # oral cavity, whose pseudo-hue is often as high as the lips') or much brighter
    # (teeth), or not lip-coloured and darker than the lips.
    med = float(np.median(gray[comp]))
    # Teeth and a pale tongue are not lip-coloured either: a non-lip pixel well inside the mouth
    # (not in the notches of its outline, such as the Cupid's bow, that the fill closed) is opening.
    kk = max(3, int(round(0.08 * int(filled.any(axis=0).sum()))) | 1)
    inside = cv2.erode(filled.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kk, kk))).astype(bool)
    opening = filled & ((gray < 0.6 * med) | (gray > min(250.0, 1.6 * med)) | (~comp & (gray < med))
                        | (inside & ~comp))
    return filled, opening, gray, score, comp & ~dark


def _half_crossing(profile, start, step):
    """Where ``profile`` (1-D, >= 0.5 at ``start``, in units of the lip contrast) first falls below
    0.5 walking from ``start`` by ``step`` (+1 or -1): the sub-pixel index, or None."""
    i = start
    while 0 <= i + step < profile.size:
        a, b = profile[i], profile[i + step]
        if b < 0.5:
            return i + step * (a - 0.5) / (a - b)
        i += step
    return None


def _refine_outer(pts, hue, filled, lips):
    """Move the corners and the outer lip edges to where the lip colour is half-way to the skin's.

    The mask's edge is where the blurred pseudo-hue crosses the winning threshold, which is set
    by the region's percentiles, not by this face's lip and skin colours: so it can sit anywhere
    between the lip and the skin. The edge of a blurred step is where the profile crosses half
    its height (the blur is symmetric), so each outer point is put where the pseudo-hue crosses
    half-way from the skin's level just beyond the mask's edge (the skin's colour varies over the
    face: the level is taken on the same profile, 2 to 2 + r px outside, r = 5% of the mouth's
    width) to the lip's (the same profile's median over the middle half of the lip, between the
    outer and the inner point), walking out from the lip's middle: a mask that leaked a few px
    into the skin (a low threshold) is pulled back to the lip's edge. At a corner the
    lips taper to a wedge a few pixels thick whose colour, blurred by the camera, fades before the
    wedge ends: there the strongest lip colour across the lip line (a few rows either side) is
    walked outward to half-way between the skin beyond and the lips' median colour -- the corner of
    a lip outline drawn through the half-contrast edge. A point whose profile does not start above
    half (a lip too pale there), whose contrast is under :data:`MIN_HUE_CONTRAST`, or whose lip is
    thinner than 4 + r px (its level cannot be read 2 px clear of both its edges: a mouth a few px high, as in a
    176x144 video, where 4:2:0 chroma has two samples across a lip) keeps the mask's place.
    """
    import cv2

    if lips.sum() < 12:
        return pts
    ph, pw = hue.shape
    width = float(pts[1, 0] - pts[0, 0])
    hue = cv2.GaussianBlur(hue, (0, 0), 1.0)  # sensor noise only: the half point needs no more
    lip_level = float(np.median(hue[lips]))
    reach = max(3, int(round(0.05 * width)))

    def refine_corner(prof, edge, step):
        """Half-contrast crossing of ``prof`` from just inside the mask's corner column ``edge``
        outward by ``step``: lip level the lips' median, skin level 2 to 2 + r px beyond."""
        n = prof.size
        if not 0 <= edge < n:
            return None
        outside = prof[[i for i in range(edge + 2 * step, edge + (2 + reach) * step, step) if 0 <= i < n]]
        if outside.size == 0:
            return None
        skin = float(np.median(outside))
        if lip_level - skin < MIN_HUE_CONTRAST:
            return None
        rel = (prof - skin) / (lip_level - skin)
        start = min(n - 1, max(0, edge - step))
        if rel[start] < 0.5:
            return None
        return _half_crossing(rel, start, step)

    def refine_edge(prof, outer, inner, step):
        """Half-contrast crossing of ``prof`` from the lip's middle (between ``inner`` and the mask's
        ``outer`` edge) outward by ``step``: lip level the median of the lip's middle half, skin
        level the median 2 to 2 + r px beyond the mask's edge."""
        n = prof.size
        edge = int(round(outer - step * 0.5))
        a, b = sorted((outer, inner))
        if b - a < 2 + reach + 2 or not 0 <= edge < n:
            return None
        body = prof[int(np.ceil(a + 0.25 * (b - a))):int(np.floor(a + 0.75 * (b - a))) + 1]
        outside = prof[[i for i in range(edge + 2 * step, edge + (2 + reach) * step, step) if 0 <= i < n]]
        if body.size == 0 or outside.size == 0:
            return None
        skin, top = float(np.median(outside)), float(np.median(body))
        if top - skin < MIN_HUE_CONTRAST:
            return None
        rel = (prof - skin) / (top - skin)
        start = min(n - 1, max(0, int(round(0.5 * (outer + inner)))))
        if rel[start] < 0.5:
            return None
        return _half_crossing(rel, start, step)

    out = pts.copy()
    rows = max(1, int(round(0.02 * width)))
    for k, step in ((0, -1), (1, +1)):
        x, y = int(round(pts[k, 0])), int(round(pts[k, 1]))
        y0, y1 = max(0, y - rows), min(ph, y + rows + 1)
        if y1 <= y0:
            continue
        xc = refine_corner(hue[y0:y1].max(axis=0), x, step)
        if xc is not None:
            out[k, 0] = xc
    xm = int(round(pts[2, 0]))
    cols = hue[:, max(0, xm - 1):min(pw, xm + 2)].mean(axis=1)
    for k, inner, step in ((2, 3, -1), (5, 4, +1)):
        yc = refine_edge(cols, pts[k, 1], pts[inner, 1], step)
        if yc is not None:
            out[k, 1] = yc
    return out


def find_lips(image, *, face=None, min_score=0.3, exposure=True):
    """Find the six lip points in one frame.

    Parameters
    ----------
    image : ndarray, (h, w, 3) uint8 BGR
    face : FaceBox, optional
        Where the face is; found with :func:`detect_faces` when omitted.
    min_score : float, optional
        Smallest :attr:`LipDetection.score` accepted.
    exposure : bool, optional
        Check the exposure of the region the lips were found in (:func:`check_exposure`;
        default True).

    Returns
    -------
    LipDetection

    Raises
    ------
    NoFaceFoundError
        No face, or no lips inside it that stand out from the skin.
    ExposureError
        Lips found, in a region too dark or too blown out for them to be trusted.
    ParameterError
        Not a colour image.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ParameterError(f"find_lips needs an (h, w, 3) uint8 BGR image, got {img.shape} {img.dtype}")
    faces = [face] if face is not None else detect_faces(img)
    if not faces:
        raise NoFaceFoundError("no frontal face in the frame; give the six lip points with --init points.json")
    best = None
    for box in faces[:3]:
        roi = _lip_roi(box, img.shape)
        seg = _segment_lips(img, box, roi)
        if seg is None:
            continue
        if seg[0][-1].any() and roi[3] < img.shape[0]:
            # The lips reach the region's bottom: a wide-open mouth (its lower lip down to ~1.0 face
            # heights on the sample videos) cut off. Search again with room below it.
            tall = _lip_roi(box, img.shape, bottom=TALL_BOTTOM)
            seg_tall = _segment_lips(img, box, tall)
            if seg_tall is not None:
                roi, seg = tall, seg_tall
        if best is None or seg[3] > best[0]:
            best = (seg[3], box, roi) + seg[:3] + seg[4:]
    if best is None or best[0] < min_score:
        got = "" if best is None else f" (best lip score {best[0]:.2f} < {min_score:g})"
        raise NoFaceFoundError(f"a face but no clear lips in the frame{got}; give the six lip points "
                               "with --init points.json")
    score, box, roi, filled, opening, gray, lips = best
    if exposure:
        # Only once lips were found: a grey texture the cascade took for a face may span few
        # grey levels too, and is refused above as having no lips.
        check_exposure(measure_exposure(img, roi))
    pts = lip_points_from_mask(filled, opening, gray=gray)
    pts = _refine_outer(pts, _pseudo_hue(img[roi[1]:roi[3], roi[0]:roi[2]]), filled, lips)
    pts = pts + np.array([roi[0], roi[1]], dtype=np.float64)
    return LipDetection(points=pts, face=box, score=float(score), mask=filled, roi=tuple(int(v) for v in roi))
