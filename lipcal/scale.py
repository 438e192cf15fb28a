"""Pixels to millimetres: the scale of a video, given or from the speaker's mouth width.

Give ``mm_per_px``, or the mouth width at rest in pixels and an assumed real
mouth width. The default :data:`DEFAULT_MOUTH_WIDTH_MM` = 52 mm is the adult
mean cheilion-cheilion distance: Farkas (1994, *Anthropometry of the Head and
Face*, 2nd ed.) gives 54.5 mm for men and 50.2 mm for women (North American
adults); a Korean adult sample gives 55.9 and 52.0 mm (J. Korean Assoc. Oral
Maxillofac. Surg. 2019, doi:10.1186/s40902-019-0191-7). The spread between
people is 3-4 mm (sd), so an assumed width carries about 7% scale error, which
goes straight into ``s`` and ``v``: give ``mm_per_px`` (a ruler in the frame)
when you can.

Examples
--------
>>> s = pixel_scale(rest_width_px=130.0)
>>> round(s.mm_per_px, 4), s.source
(0.4, 'mouth width')
>>> px_to_mm([0.0, 10.0], s).tolist()
[0.0, 4.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .checks import positive_number
from .errors import NotEnoughDataError, ParameterError

__all__ = ["DEFAULT_MOUTH_WIDTH_MM", "Scale", "pixel_scale", "px_to_mm", "rest_width_px"]

DEFAULT_MOUTH_WIDTH_MM = 52.0
"""Assumed adult mouth width at rest (mm, cheilion-cheilion), see the module."""


@dataclass(frozen=True)
class Scale:
    """Millimetres per pixel and where the number came from.

    Attributes
    ----------
    mm_per_px : float
    source : str
        ``"given"`` or ``"mouth width"`` (from ``rest_width_px`` and ``mouth_width_mm``).
    mouth_width_mm, rest_width_px : float or None
        The assumed real and the measured pixel mouth width (``"mouth width"`` only).
    """

    mm_per_px: float
    source: str
    mouth_width_mm: float | None = None
    rest_width_px: float | None = None

    def to_dict(self):
        return {"mm_per_px": self.mm_per_px, "source": self.source,
                "mouth_width_mm": self.mouth_width_mm, "rest_width_px": self.rest_width_px}


def pixel_scale(*, mm_per_px=None, rest_width_px=None, mouth_width_mm=None):
    """The millimetres per pixel of a video, given or from the mouth width.

    Parameters
    ----------
    mm_per_px : float, optional
        Known scale (e.g. from a ruler in the frame). Takes precedence.
    rest_width_px : float, optional
        Mouth width at rest measured in the video (px), see :func:`rest_width_px`.
    mouth_width_mm : float, optional
        Real mouth width at rest (mm); default :data:`DEFAULT_MOUTH_WIDTH_MM`.

    Returns
    -------
    Scale

    Examples
    --------
    >>> pixel_scale(mm_per_px=0.25).mm_per_px
    0.25
    >>> s = pixel_scale(rest_width_px=130.0)
    >>> round(s.mm_per_px, 4), s.source, s.mouth_width_mm
    (0.4, 'mouth width', 52.0)
    """
    if mm_per_px is not None:
        if mouth_width_mm is not None:
            raise ParameterError("give either mm_per_px or mouth_width_mm, not both")
        return Scale(mm_per_px=positive_number("mm_per_px", mm_per_px), source="given")
    if rest_width_px is None:
        raise ParameterError("give mm_per_px, or the rest mouth width in pixels (with mouth_width_mm, "
                             f"default {DEFAULT_MOUTH_WIDTH_MM:g} mm)")
    w_px = positive_number("rest_width_px", rest_width_px)
    w_mm = DEFAULT_MOUTH_WIDTH_MM if mouth_width_mm is None else positive_number("mouth_width_mm",
                                                                                  mouth_width_mm)
    if not 20.0 <= w_mm <= 90.0:
        raise ParameterError(f"mouth_width_mm {w_mm:g} is not an adult mouth width (20-90 mm); check the unit")
    return Scale(mm_per_px=w_mm / w_px, source="mouth width", mouth_width_mm=w_mm, rest_width_px=w_px)


def px_to_mm(values_px, scale):
    """Convert pixel displacements to millimetres with a :class:`Scale` (NaN stays NaN).

    Examples
    --------
    >>> px_to_mm([0.0, 10.0, float("nan")], pixel_scale(mm_per_px=0.5)).tolist()
    [0.0, 5.0, nan]
    """
    if not isinstance(scale, Scale):
        raise ParameterError(f"scale must be a lipcal.scale.Scale (see pixel_scale), got {type(scale).__name__}")
    return np.asarray(values_px, dtype=float) * scale.mm_per_px


def rest_width_px(width_px, aperture_px, *, closed_px=0.5, still_px=0.3):
    """Mouth width at rest (px): the median width over the frames where the lips are closed and still.

    Closed: the aperture at most ``closed_px`` above the most closed fifth's level (its 20%
    quantile); still: width and aperture each changing by less than ``still_px`` per frame
    (central differences). Lips at rest between utterances are closed and still; lips closed
    in speech (a bilabial, a closure on a spread vowel) are closed but moving, and often
    spread, so the stillness test keeps them out (docs/design/lip-finder.md#the-rest-mouth-width).
    Where fewer than 5 frames are closed and still, the median over the closed frames.

    Parameters
    ----------
    width_px : array_like, shape (n,)
        Corner-to-corner mouth width per frame (px); NaN where unknown.
    aperture_px : array_like, shape (n,)
        Lip opening per frame (any offset; px); NaN where unknown.
    closed_px, still_px : float, optional
        Tolerances (px, px per frame) for closed and still.

    Examples
    --------
    >>> import numpy as np
    >>> w = np.r_[np.full(20, 130.0), np.full(80, 120.0)]      # narrower while open
    >>> a = np.r_[np.zeros(20), np.full(80, 15.0)]
    >>> rest_width_px(w, a)
    130.0
    >>> w = np.r_[np.full(20, 130.0), 130 + 4 * np.sin(np.arange(20) / 2.0)]   # closed, spreading
    >>> rest_width_px(w, np.zeros(40))
    130.0
    """
    w = np.asarray(width_px, dtype=float)
    a = np.asarray(aperture_px, dtype=float)
    if w.shape != a.shape or w.ndim != 1:
        raise ParameterError(f"width_px and aperture_px must be 1-D of one length, got {w.shape} and {a.shape}")
    for name, v in (("closed_px", closed_px), ("still_px", still_px)):
        if not (np.isfinite(v) and v >= 0):
            raise ParameterError(f"{name} must be a number >= 0, got {v!r}")
    ok = np.isfinite(w) & np.isfinite(a)
    if ok.sum() < 5:
        raise NotEnoughDataError(f"{int(ok.sum())} frames with a known width and aperture; at least 5 are needed",
                                 found=int(ok.sum()), needed=5)
    closed = ok & (a <= np.quantile(a[ok], 0.2) + closed_px)
    with np.errstate(invalid="ignore"):
        # (np.gradient gives NaN next to an unknown frame: not still)
        still = (np.abs(np.gradient(w)) < still_px) & (np.abs(np.gradient(a)) < still_px)
    rest = closed & still
    return float(np.median(w[rest] if rest.sum() >= 5 else w[closed]))
