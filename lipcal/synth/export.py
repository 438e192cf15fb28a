"""Curves for other tools: per-frame CSV, ARKit blendshapes (Live Link Face CSV), Rhubarb mouth cues.

Three writers, each atomic (temp file beside the target, then rename; a failure
leaves the target as it was) and deterministic (fixed number formats, fixed
column and key order: the same animation gives byte-identical files).

**Per-frame curves** (:func:`write_curves_csv`): columns ``frame, t,
upper_lip_mm, lower_lip_mm, width_mm, protrusion_mm, viseme, viseme_name``
(the visible displacements of :class:`~lipcal.synth.animation.Animation`, the
viseme id and name of :data:`lipcal.synth.visemes.VISEMES`).

**ARKit blendshapes** (:func:`write_arkit_csv`) in the CSV layout Live Link
Face exports and Unreal's importer reads: ``Timecode`` (``HH:MM:SS:FF.mmm``,
``FF`` the frame within the second at the animation's fps and ``.mmm`` the
sub-frame), ``BlendShapeCount`` (61), the 52 ARKit blendshapes in Live Link
Face's order (:data:`ARKIT_NAMES`, PascalCase) and its 9 head and eye rotation
columns (written as 0). Values are in [0, 1], 6 decimals. Only the mouth is
driven; every other column is 0. The mapping from mm (symmetric: Left = Right):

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
                       (bilabial compression past contact)
MouthRollLower         ``max(-lower_lip, 0) / 1.5`` (lower lip raised and tucked: f)
MouthRollUpper         ``max(-upper_lip, 0) / 1.5``
MouthPucker            ``p * (1 - o)``, ``p = max(protrusion, 0) / 5``, ``o = aperture / 6``
MouthFunnel            ``p * o`` (protruded and open: o; protruded and narrow: u)
MouthStretch*          ``max(width, 0) / 5`` (spread lips, i)
MouthSmile*            ``0.3 * max(width, 0) / 5``
====================== ===========================================================

**Rhubarb Lip Sync mouth cues** (:func:`write_rhubarb_json`), Rhubarb's JSON
export ``{"metadata": {"soundFile", "duration"}, "mouthCues": [{"start", "end",
"value"}]}``, times in s rounded to 0.01 as Rhubarb does, cues contiguous
from 0 to the duration. Shapes (Rhubarb's A-H and X) from the segments:

* ``X`` rest (lead-in, pauses, lead-out); ``A`` b p m (closed);
  ``G`` f (upper teeth on the lower lip); ``H`` l (tongue raised, mouth open);
  ``B`` the other consonants (slightly open, teeth together);
* finals by :func:`lipcal.synth.visemes.final_features`: rounding >= 0.6 and
  openness < 0.35 -> ``F`` (puckered: u, ü, ong); rounding >= 0.35 -> ``E``
  (slightly rounded: o, uo, ou); openness >= 0.75 -> ``D`` (wide open: a, ang);
  openness >= 0.35 -> ``C`` (open: e, an, ie); else ``B`` (i, in, -i).

Examples
--------
>>> import tempfile, pathlib, json
>>> from lipcal.synth import animate
>>> anim = animate("八百", rate=190)
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> write_rhubarb_json(anim, d / "cues.json")
>>> [c["value"] for c in json.loads((d / "cues.json").read_text())["mouthCues"]]
['X', 'A', 'D', 'A', 'D', 'X']
>>> write_curves_csv(anim, d / "c.csv")
>>> (d / "c.csv").read_text().splitlines()[0]
'frame,t,upper_lip_mm,lower_lip_mm,width_mm,protrusion_mm,viseme,viseme_name'
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..errors import ParameterError
from ..profile import atomic_write_bytes
from . import visemes as vz
from .animation import Animation

__all__ = [
    "ARKIT_NAMES",
    "LIVE_LINK_ROTATIONS",
    "arkit_weights",
    "mouth_cues",
    "write_curves_csv",
    "write_arkit_csv",
    "write_rhubarb_json",
]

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
    jaw = np.maximum(a.lower_raw, 0.0)
    lower = np.maximum(a.lower_lip, 0.0)
    jaw_open = _clip(JAW_SHARE * jaw / JAW_FULL_MM)
    close = np.minimum(jaw_open, _clip(JAW_SHARE * (jaw - lower) / JAW_FULL_MM))
    press = _clip(np.maximum(-(a.upper_raw + a.lower_raw), 0.0) / PRESS_FULL_MM)
    p = _clip(np.maximum(a.protrusion, 0.0) / PROTRUSION_FULL_MM)
    o = _clip(a.aperture / APERTURE_FUNNEL_MM)
    stretch = _clip(np.maximum(a.width, 0.0) / STRETCH_FULL_MM)
    lower_down = _clip((1 - JAW_SHARE) * lower / LOWER_LIP_FULL_MM)
    upper_up = _clip(np.maximum(a.upper_lip, 0.0) / UPPER_LIP_FULL_MM)
    out = {
        "JawOpen": jaw_open,
        "MouthClose": close,
        "MouthFunnel": p * o,
        "MouthPucker": p * (1.0 - o),
        "MouthSmileLeft": SMILE_SHARE * stretch,
        "MouthSmileRight": SMILE_SHARE * stretch,
        "MouthStretchLeft": stretch,
        "MouthStretchRight": stretch,
        "MouthRollLower": _clip(np.maximum(-a.lower_lip, 0.0) / ROLL_FULL_MM),
        "MouthRollUpper": _clip(np.maximum(-a.upper_lip, 0.0) / ROLL_FULL_MM),
        "MouthPressLeft": press,
        "MouthPressRight": press,
        "MouthLowerDownLeft": lower_down,
        "MouthLowerDownRight": lower_down,
        "MouthUpperUpLeft": upper_up,
        "MouthUpperUpRight": upper_up,
    }
    return out


def _fmt(x, digits):
    return f"{round(float(x), digits) + 0.0:.{digits}f}"  # + 0.0: no "-0.000"


def _timecode(i, fps):
    t = i / fps
    secs = math.floor(t + 1e-9)
    frame = (t - secs) * fps
    ff = math.floor(frame + 1e-6)
    sub = int(round((frame - ff) * 1000))
    if sub >= 1000:
        ff, sub = ff + 1, 0
    h, rem = divmod(secs, 3600)
    m, s = divmod(rem, 60)
    return f"{h:02d}:{m:02d}:{s:02d}:{ff:02d}.{sub:03d}"


def write_curves_csv(animation, path):
    """Write the per-frame lip curves as CSV (atomically).

    Columns: ``frame, t, upper_lip_mm, lower_lip_mm, width_mm, protrusion_mm,
    viseme, viseme_name``; t with 6 decimals, mm with 4.
    """
    _check_animation(animation)
    a = animation
    lines = ["frame,t,upper_lip_mm,lower_lip_mm,width_mm,protrusion_mm,viseme,viseme_name"]
    for i in range(a.n_frames):
        vid = int(a.viseme[i])
        lines.append(",".join([str(i), _fmt(a.t[i], 6), _fmt(a.upper_lip[i], 4), _fmt(a.lower_lip[i], 4),
                               _fmt(a.width[i], 4), _fmt(a.protrusion[i], 4), str(vid),
                               vz.viseme_name(vid)]))
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode("utf-8"))


def write_arkit_csv(animation, path):
    """Write ARKit-52 blendshape weights in Live Link Face's CSV layout (atomically).

    See the module docstring for the columns and the mapping from mm.
    """
    weights = arkit_weights(animation)
    a = animation
    header = ["Timecode", "BlendShapeCount", *ARKIT_NAMES, *LIVE_LINK_ROTATIONS]
    count = str(len(ARKIT_NAMES) + len(LIVE_LINK_ROTATIONS))
    zero = _fmt(0.0, 6)
    lines = [",".join(header)]
    for i in range(a.n_frames):
        row = [_timecode(i, a.fps), count]
        row += [_fmt(weights[n][i], 6) if n in weights else zero for n in ARKIT_NAMES]
        row += [zero] * len(LIVE_LINK_ROTATIONS)
        lines.append(",".join(row))
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode("utf-8"))


def _final_shape(final, initial):
    f = vz.final_features(final, initial)
    if f.rounding >= 0.6 and f.openness < 0.35:
        return "F"
    if f.rounding >= 0.35:
        return "E"
    if f.openness >= 0.75:
        return "D"
    if f.openness >= 0.35:
        return "C"
    return "B"


def _initial_shape(initial):
    cls = vz.initial_class(initial)
    if cls == "bilabial":
        return "A"
    if cls == "labiodental":
        return "G"
    if initial == "l":
        return "H"
    return "B"


def mouth_cues(animation):
    """Rhubarb mouth cues of an animation: a list of ``{"start", "end", "value"}``.

    Built from the syllable timing (exact times, not frames), rounded to 0.01 s,
    contiguous, with equal neighbours merged.
    """
    _check_animation(animation)
    raw = []  # (start, end, shape)
    t = 0.0
    for syl in animation.syllables:
        if syl.start > t + 1e-9:
            raw.append((t, syl.start, "X"))
        if syl.initial_end > syl.start:
            raw.append((syl.start, syl.initial_end, _initial_shape(syl.initial)))
        raw.append((syl.initial_end, syl.end, _final_shape(syl.final, syl.initial)))
        t = syl.end
    end = max(animation.duration, t)
    raw.append((t, end, "X"))
    cues = []
    for start, stop, value in raw:
        s, e = round(start, 2), round(stop, 2)
        if e <= s:
            continue
        if cues and cues[-1]["value"] == value:
            cues[-1]["end"] = e
            continue
        if cues:
            s = cues[-1]["end"]  # contiguous after rounding
        cues.append({"start": s, "end": e, "value": value})
    return cues


def write_rhubarb_json(animation, path, *, sound_file=""):
    """Write Rhubarb Lip Sync JSON mouth cues (atomically).

    Parameters
    ----------
    animation : Animation
    path : str or Path
    sound_file : str
        Recorded in ``metadata.soundFile`` (Rhubarb writes the audio's path).
    """
    cues = mouth_cues(animation)
    doc = {
        "metadata": {"soundFile": str(sound_file), "duration": round(animation.duration, 2)},
        "mouthCues": cues,
    }
    text = json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False)
    atomic_write_bytes(path, (text + "\n").encode("utf-8"))
