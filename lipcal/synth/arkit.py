"""ARKit blendshapes from the lip curves, in the CSV layout of Live Link Face recordings.

**The CSV** (:func:`arkit_csv`) is laid out as the CSV files that Epic's Live Link
Face app records and Unreal's Live Link Face Importer reads
(``LiveLinkFaceImporterFactory.cpp``): ``Timecode``, ``BlendShapeCount`` (61),
the 52 ARKit blendshapes in Live Link Face's order (:data:`ARKIT_NAMES`,
PascalCase) and its 9 head and eye rotation columns (written as 0). Values are
in [0, 1], 6 decimals. Only the mouth is driven; every other column is 0.

**The timecode** is written as Live Link Face writes it, ``HH:MM:SS:FF.mmm``:
hours, minutes and seconds of the (time-of-day) timecode, then the frame number
within the second at the timecode's frame rate with its fraction in thousandths
of a frame (a recording reads e.g. ``07:44:57:02.944``). Live Link Face records at
30 or 60 fps and the file does not say which: Unreal's importer infers 60 when a
frame number exceeds 30, else 30, and reads ``HH:MM:SS`` + ``FF.mmm / rate``. So
the timecode runs at :func:`timecode_rate` (30 for curves of up to 30 fps, else
60), whatever the curves' own frame rate, and a 25 fps animation is read at its
true times. It starts at 00:00:00:00.000 or at a given start
(:func:`parse_timecode`) and wraps at 24 h.

**The mapping** from mm (symmetric: Left = Right):

====================== ===========================================================
blendshape             value (clipped to [0, 1]; lengths in mm)
====================== ===========================================================
JawOpen                ``0.75 * jaw / 15``, ``jaw = max(lower_raw, 0)``: 3/4 of the
                       lower lip's drop is attributed to the jaw, 15 mm = fully open
MouthClose             ``0.75 * (jaw - max(lower_lip, 0)) / 15``, at most JawOpen:
                       lips held together while the jaw would open them
MouthLowerDown*        ``0.25 * max(lower_lip, 0) / 4`` (the lip's own quarter)
MouthUpperUp*          ``max(upper_lip, 0) / 6``
MouthPress*            ``overlap / 1.5``, ``overlap = max(-(upper_raw + lower_raw), 0)``
                       (bilabial compression past contact); labial segments only
MouthRollLower         ``max(-lower_lip, 0) / 1.5`` (lower lip raised and tucked: f);
                       labial segments only
MouthRollUpper         ``max(-upper_lip, 0) / 1.5``; labial segments only
MouthPucker            ``p * (1 - o)``, ``p = max(protrusion, 0) / 5``, ``o = aperture / 6``
MouthFunnel            ``p * o`` (protruded and open: o; protruded and narrow: u)
MouthStretch*          ``max(width, 0) / 5`` (spread lips, i)
MouthSmile*            ``0.3 * max(width, 0) / 5``
====================== ===========================================================

*Labial segments* (:func:`labial_frames`) are the initials b p m (bilabial) and f
(labiodental), from the onset of their closing target (which leads the acoustic
onset, :mod:`lipcal.synth.coarticulation` rule 7) to their release. Elsewhere the
lips close at rest or meet in passing without the press and roll of a labial
consonant, and those shapes stay 0: 中国科大 has none.

Examples
--------
>>> from lipcal.synth import animate
>>> lines = arkit_csv(animate("八", rate=190), start_timecode="10:00:00:00").splitlines()
>>> lines[0].split(",")[:4]
['Timecode', 'BlendShapeCount', 'EyeBlinkLeft', 'EyeLookDownLeft']
>>> [line.split(",")[0] for line in lines[1:3]]
['10:00:00:00.000', '10:00:00:01.000']
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import ParameterError
from . import visemes as vz
from .animation import Animation

__all__ = ["ARKIT_NAMES", "LIVE_LINK_ROTATIONS", "LABIAL_CLASSES", "arkit_weights", "labial_frames",
           "timecode_rate", "parse_timecode", "timecodes", "arkit_csv"]

ARKIT_NAMES = (
    "EyeBlinkLeft", "EyeLookDownLeft", "EyeLookInLeft", "EyeLookOutLeft", "EyeLookUpLeft",
    "EyeSquintLeft", "EyeWideLeft", "EyeBlinkRight", "EyeLookDownRight", "EyeLookInRight",
    "EyeLookOutRight", "EyeLookUpRight", "EyeSquintRight", "EyeWideRight", "JawForward", "JawRight",
    "JawLeft", "JawOpen", "MouthClose", "MouthFunnel", "MouthPucker", "MouthRight", "MouthLeft",
    "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft", "MouthFrownRight", "MouthDimpleLeft",
    "MouthDimpleRight", "MouthStretchLeft", "MouthStretchRight", "MouthRollLower", "MouthRollUpper",
    "MouthShrugLower", "MouthShrugUpper", "MouthPressLeft", "MouthPressRight", "MouthLowerDownLeft",
    "MouthLowerDownRight", "MouthUpperUpLeft", "MouthUpperUpRight", "BrowDownLeft", "BrowDownRight",
    "BrowInnerUp", "BrowOuterUpLeft", "BrowOuterUpRight", "CheekPuff", "CheekSquintLeft",
    "CheekSquintRight", "NoseSneerLeft", "NoseSneerRight", "TongueOut",
)
"""The 52 ARKit blendshapes in Live Link Face's CSV (and UDP packet) order."""

LIVE_LINK_ROTATIONS = ("HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
                       "RightEyeYaw", "RightEyePitch", "RightEyeRoll")
"""Live Link Face's 9 rotation columns after the blendshapes (written as 0)."""

LABIAL_CLASSES = ("bilabial", "labiodental")
"""Initial classes whose segments drive MouthPress and MouthRoll."""

# Full-scale constants of the mm -> blendshape mapping (see the module docstring).
JAW_SHARE = 0.75
JAW_FULL_MM = 15.0
LOWER_LIP_FULL_MM = 4.0
UPPER_LIP_FULL_MM = 6.0
PRESS_FULL_MM = 1.5
ROLL_FULL_MM = 1.5
PROTRUSION_FULL_MM = 5.0
APERTURE_FUNNEL_MM = 6.0
STRETCH_FULL_MM = 5.0
SMILE_SHARE = 0.3

_TIMECODE = re.compile(r"(\d{2}):(\d{2}):(\d{2}):(\d{2})(?:\.(\d{1,3}))?")


def _check_animation(animation):
    if not isinstance(animation, Animation):
        raise ParameterError(f"expected a lipcal.synth.Animation (from animate()), "
                             f"got {type(animation).__name__}")
    for name in ("upper_lip", "lower_lip", "width", "protrusion", "upper_raw", "lower_raw"):
        arr = getattr(animation, name)
        if arr.shape != animation.t.shape or not np.all(np.isfinite(arr)):
            raise ParameterError(f"animation.{name} must be finite and have one value per frame")


def _clip(x):
    return np.clip(x, 0.0, 1.0)


def labial_frames(animation):
    """Which frames lie inside a bilabial or labiodental segment (a bool array, one per frame).

    A segment runs from the onset of its closing target (the earliest gesture of
    its syllable, at or before the acoustic onset) to its release (the end of the
    initial).

    Examples
    --------
    >>> from lipcal.synth import animate
    >>> bool(labial_frames(animate("中国科大", rate=190)).any()), bool(labial_frames(animate("八", rate=190)).any())
    (False, True)
    """
    _check_animation(animation)
    t = animation.t
    mask = np.zeros(t.shape, dtype=bool)
    for k, syl in enumerate(animation.syllables):
        if syl.initial_end <= syl.start or vz.initial_class(syl.initial) not in LABIAL_CLASSES:
            continue
        onset = min([syl.start] + [g.onset for g in animation.gestures if g.syllable == k and g.onset <= syl.start])
        mask |= (t >= onset - 1e-9) & (t < syl.initial_end - 1e-9)
    return mask


def arkit_weights(animation):
    """The driven ARKit blendshapes of each frame, as ``{name: ndarray (n,)}`` in [0, 1].

    Names are those of :data:`ARKIT_NAMES`; blendshapes the mouth does not drive
    are absent (they are 0).

    Examples
    --------
    >>> from lipcal.synth import animate
    >>> w = arkit_weights(animate("八", rate=190))
    >>> float(w["MouthPressLeft"].max()) > 0, float(w["JawOpen"].max()) > 0.3
    (True, True)
    """
    _check_animation(animation)
    a = animation
    labial = labial_frames(a)
    jaw = np.maximum(a.lower_raw, 0.0)
    lower = np.maximum(a.lower_lip, 0.0)
    jaw_open = _clip(JAW_SHARE * jaw / JAW_FULL_MM)
    close = np.minimum(jaw_open, _clip(JAW_SHARE * (jaw - lower) / JAW_FULL_MM))
    press = np.where(labial, _clip(np.maximum(-(a.upper_raw + a.lower_raw), 0.0) / PRESS_FULL_MM), 0.0)
    roll_lower = np.where(labial, _clip(np.maximum(-a.lower_lip, 0.0) / ROLL_FULL_MM), 0.0)
    roll_upper = np.where(labial, _clip(np.maximum(-a.upper_lip, 0.0) / ROLL_FULL_MM), 0.0)
    p = _clip(np.maximum(a.protrusion, 0.0) / PROTRUSION_FULL_MM)
    o = _clip(a.aperture / APERTURE_FUNNEL_MM)
    stretch = _clip(np.maximum(a.width, 0.0) / STRETCH_FULL_MM)
    lower_down = _clip((1 - JAW_SHARE) * lower / LOWER_LIP_FULL_MM)
    upper_up = _clip(np.maximum(a.upper_lip, 0.0) / UPPER_LIP_FULL_MM)
    return {
        "JawOpen": jaw_open,
        "MouthClose": close,
        "MouthFunnel": p * o,
        "MouthPucker": p * (1.0 - o),
        "MouthSmileLeft": SMILE_SHARE * stretch,
        "MouthSmileRight": SMILE_SHARE * stretch,
        "MouthStretchLeft": stretch,
        "MouthStretchRight": stretch,
        "MouthRollLower": roll_lower,
        "MouthRollUpper": roll_upper,
        "MouthPressLeft": press,
        "MouthPressRight": press,
        "MouthLowerDownLeft": lower_down,
        "MouthLowerDownRight": lower_down,
        "MouthUpperUpLeft": upper_up,
        "MouthUpperUpRight": upper_up,
    }


def timecode_rate(fps):
    """The timecode's frame rate for curves at ``fps``: 30 up to 30 fps, else 60 (Live Link Face's two).

    Examples
    --------
    >>> timecode_rate(25), timecode_rate(30), timecode_rate(60)
    (30, 30, 60)
    """
    return 30 if fps <= 30 + 1e-9 else 60


def parse_timecode(text, *, rate=30):
    """A start timecode ``HH:MM:SS:FF`` or ``HH:MM:SS:FF.mmm``, as thousandths of a frame since midnight.

    Parameters
    ----------
    text : str
        Hours < 24, minutes and seconds < 60, frame ``FF`` < ``rate`` with an
        optional fraction (up to 3 digits).
    rate : int
        The timecode's frame rate (:func:`timecode_rate`).

    Raises
    ------
    ParameterError
        Anything else, with what a valid timecode looks like.

    Examples
    --------
    >>> parse_timecode("00:00:01:02.5")
    32500
    """
    m = _TIMECODE.fullmatch(text.strip()) if isinstance(text, str) else None
    ok = m is not None
    if ok:
        h, mi, s, ff = (int(g) for g in m.groups()[:4])
        frac = int((m.group(5) or "0").ljust(3, "0"))
        ok = h < 24 and mi < 60 and s < 60 and ff < rate
    if not ok:
        raise ParameterError(f"timecode {text!r} is not HH:MM:SS:FF[.mmm] (Live Link Face's form, e.g. "
                             f"10:00:00:00 or 07:44:57:02.944) with HH < 24, MM and SS < 60 and the frame "
                             f"FF < {rate} (the timecode's rate for these curves)")
    return (((h * 60 + mi) * 60 + s) * rate + ff) * 1000 + frac


def timecodes(n_frames, fps, *, start=None):
    """Live Link Face timecodes of ``n_frames`` frames at ``fps``, from ``start`` (see the module docstring).

    Examples
    --------
    >>> timecodes(3, 25.0)
    ['00:00:00:00.000', '00:00:00:01.200', '00:00:00:02.400']
    >>> timecodes(2, 60.0, start="23:59:59:59")
    ['23:59:59:59.000', '00:00:00:00.000']
    """
    rate = timecode_rate(fps)
    start_mf = 0 if start is None else parse_timecode(start, rate=rate)
    day_mf = 24 * 3600 * rate * 1000
    out = []
    for i in range(int(n_frames)):
        mf = (start_mf + round(i * rate * 1000 / fps)) % day_mf
        frames, sub = divmod(mf, 1000)
        secs, ff = divmod(frames, rate)
        h, rem = divmod(secs, 3600)
        m, s = divmod(rem, 60)
        out.append(f"{h:02d}:{m:02d}:{s:02d}:{ff:02d}.{sub:03d}")
    return out


def _fmt(x):
    return f"{round(float(x), 6) + 0.0:.6f}"  # + 0.0: no "-0.000000"


def arkit_csv(animation, *, start_timecode=None):
    """ARKit-52 blendshape weights as the text of a Live Link Face CSV.

    Parameters
    ----------
    animation : Animation
    start_timecode : str, optional
        Timecode of the first frame, ``HH:MM:SS:FF[.mmm]`` (default 00:00:00:00.000).

    Raises
    ------
    ParameterError
        A start timecode that does not parse, or not an animation.
    """
    weights = arkit_weights(animation)
    codes = timecodes(animation.n_frames, animation.fps, start=start_timecode)
    header = ["Timecode", "BlendShapeCount", *ARKIT_NAMES, *LIVE_LINK_ROTATIONS]
    count = str(len(ARKIT_NAMES) + len(LIVE_LINK_ROTATIONS))
    zero = _fmt(0.0)
    lines = [",".join(header)]
    for i, code in enumerate(codes):
        row = [code, count]
        row += [_fmt(weights[n][i]) if n in weights else zero for n in ARKIT_NAMES]
        row += [zero] * len(LIVE_LINK_ROTATIONS)
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"
