"""Rhubarb Lip Sync mouth cues: shapes from the syllables, in Rhubarb's JSON and TSV formats.

`Rhubarb Lip Sync <https://github.com/DanielSWolf/rhubarb-lip-sync>`_ names nine
mouth shapes: the six basic Hanna-Barbera shapes ``A``-``F`` and the three
optional *extended* shapes ``G`` (f, v), ``H`` (long l) and ``X`` (rest). Its
``--extendedShapes`` option restricts the extended ones (default ``GHX``; ``""``
for the basic six only); a shape left out is replaced by its basic shape, as
Rhubarb's ``getBasicShape`` does (``rhubarb/src/animation/animation-rules.cpp``):
``G`` -> ``A``, ``H`` -> ``C``, ``X`` -> ``A``. Neighbouring cues that become
equal are merged.

Shapes from the segments of :class:`~lipcal.synth.animation.Animation`'s
syllables:

* ``X`` rest (lead-in, pauses, lead-out); ``A`` b p m (closed);
  ``G`` f (upper teeth on the lower lip); ``H`` l (tongue raised, mouth open);
  ``B`` the other consonants (slightly open, teeth together);
* finals by :func:`lipcal.synth.visemes.final_features`: rounding >= 0.6 and
  openness < 0.35 -> ``F`` (puckered: u, ü, ong); rounding >= 0.35 -> ``E``
  (slightly rounded: o, uo, ou); openness >= 0.75 -> ``D`` (wide open: a, ang);
  openness >= 0.35 -> ``C`` (open: e, an, ie); else ``B`` (i, in, -i).

**Times** are whole centiseconds, Rhubarb's time unit, written with two decimals
(Rhubarb's ``formatDuration``, ``{0:.2f}``). The clip's duration is truncated to
whole centiseconds, as Rhubarb truncates its audio clip (``AudioClip::
getTruncatedRange``: ``100 * samples / sampleRate`` in integer arithmetic), so
the last cue never ends after the media: 62 frames at 30 fps (2.0667 s) last
2.06 s. Cue boundaries inside the clip go to the nearest centisecond. Cues are
contiguous from 0 to the duration.

**Formats** (Rhubarb's README, "Output formats"):

* JSON: ``{"metadata": {"soundFile", "duration"}, "mouthCues": [{"start",
  "end", "value"}, ...]}`` laid out as Rhubarb's ``JsonExporter`` writes it (one
  cue per line, non-ASCII characters of the sound file's name escaped);
* TSV: one line ``start<TAB>shape`` per cue, then a last line at the end of
  the clip with the closed mouth (``X``, or ``A`` without ``X``), as Rhubarb's
  ``TsvExporter`` writes it.

Examples
--------
>>> from lipcal.synth import animate
>>> anim = animate("八百", rate=190)
>>> [c["value"] for c in mouth_cues(anim)]
['X', 'A', 'D', 'A', 'D', 'X']
>>> [c["value"] for c in mouth_cues(anim, extended_shapes="")]
['A', 'D', 'A', 'D', 'A']
>>> rhubarb_tsv(anim, extended_shapes="GH").splitlines()      # no X: rest is A
['0.00\\tA', '0.49\\tD', '0.72\\tA', '0.81\\tD', '1.03\\tA', '1.43\\tA']
"""

from __future__ import annotations

import json
import math

from ..errors import ParameterError
from . import visemes as vz
from .animation import Animation

__all__ = ["BASIC_SHAPES", "EXTENDED_SHAPES", "BASIC_SHAPE_OF", "CUE_FORMATS", "parse_extended_shapes",
           "mouth_cues", "format_rhubarb_json", "format_rhubarb_tsv", "rhubarb_json", "rhubarb_tsv",
           "rhubarb_cues"]

BASIC_SHAPES = "ABCDEF"
"""Rhubarb's basic mouth shapes, always available."""

EXTENDED_SHAPES = "GHX"
"""Rhubarb's optional extended shapes, and its ``--extendedShapes`` default."""

BASIC_SHAPE_OF = {"G": "A", "H": "C", "X": "A"}
"""The basic shape Rhubarb uses for an extended shape left out (its ``getBasicShape``)."""

CUE_FORMATS = ("json", "tsv")
"""The cue formats written: Rhubarb's ``json`` and ``tsv`` export formats."""


def parse_extended_shapes(spec):
    """Validate an extended-shapes string like Rhubarb's ``--extendedShapes``.

    Parameters
    ----------
    spec : str
        Letters of ``G``, ``H``, ``X`` in any order (case-insensitive); ``""`` for none.

    Returns
    -------
    str
        The letters in ``GHX`` order.

    Raises
    ------
    ParameterError
        Another letter.

    Examples
    --------
    >>> parse_extended_shapes("xg"), parse_extended_shapes("")
    ('GX', '')
    """
    if not isinstance(spec, str):
        raise ParameterError(f"extended shapes must be a string of G, H, X (e.g. GHX, or '' for none), got {spec!r}")
    letters = set(spec.upper())
    bad = sorted(letters - set(EXTENDED_SHAPES))
    if bad:
        raise ParameterError(f"extended shapes {spec!r}: {', '.join(bad)} is not an extended Rhubarb shape; "
                             "use letters of GHX (e.g. GX), or '' for the basic shapes A-F only")
    return "".join(s for s in EXTENDED_SHAPES if s in letters)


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


def _duration_cs(animation):
    """The clip's whole centiseconds (truncated, as Rhubarb truncates its audio clip)."""
    return max(0, math.floor(animation.n_frames * 100.0 / animation.fps + 1e-9))


def _cues_cs(animation, allowed):
    """Cues as ``(start_cs, end_cs, shape)``, contiguous on [0, duration], equal neighbours merged."""
    if not isinstance(animation, Animation):
        raise ParameterError(f"expected a lipcal.synth.Animation (from animate()), got {type(animation).__name__}")
    raw = []  # (start s, end s, shape)
    t = 0.0
    for syl in animation.syllables:
        if syl.start > t + 1e-9:
            raw.append((t, syl.start, "X"))
        if syl.initial_end > syl.start:
            raw.append((syl.start, syl.initial_end, _initial_shape(syl.initial)))
        raw.append((syl.initial_end, syl.end, _final_shape(syl.final, syl.initial)))
        t = syl.end
    raw.append((t, math.inf, "X"))
    end_cs = _duration_cs(animation)
    cues, s = [], 0           # each cue starts where the one before ends: contiguous after rounding
    for k, (_, stop, shape) in enumerate(raw):
        if shape not in allowed:
            shape = BASIC_SHAPE_OF[shape]
        e = end_cs if k == len(raw) - 1 else min(round(stop * 100), end_cs)
        if e <= s:
            continue
        if cues and cues[-1][2] == shape:
            cues[-1][1] = e
        else:
            cues.append([s, e, shape])
        s = e
    return [tuple(c) for c in cues], end_cs


def _allowed(extended_shapes):
    return set(BASIC_SHAPES) | set(parse_extended_shapes(extended_shapes))


def mouth_cues(animation, *, extended_shapes=EXTENDED_SHAPES):
    """Rhubarb mouth cues of an animation: a list of ``{"start", "end", "value"}`` (times in s).

    Parameters
    ----------
    animation : Animation
    extended_shapes : str
        The extended shapes allowed, as Rhubarb's ``--extendedShapes`` (default ``GHX``).

    Returns
    -------
    list of dict
        Times are multiples of 0.01 s; contiguous from 0 to the truncated duration.
    """
    cues, _ = _cues_cs(animation, _allowed(extended_shapes))
    return [{"start": s / 100, "end": e / 100, "value": v} for s, e, v in cues]


def _cs(seconds, what):
    try:
        value = float(seconds)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be a number of seconds, got {seconds!r}") from None
    if not math.isfinite(value) or value < 0:
        raise ParameterError(f"{what} must be a finite time >= 0 s, got {seconds!r}")
    return round(value * 100)


def _fmt(cs):
    return f"{cs // 100}.{cs % 100:02d}"


def format_rhubarb_json(cues, *, duration, sound_file=""):
    """Cues in Rhubarb's JSON export format (the text of the file).

    Parameters
    ----------
    cues : sequence of dict
        ``{"start", "end", "value"}``, times in s (whole centiseconds).
    duration : float
        The clip's duration, s (``metadata.duration``).
    sound_file : str
        ``metadata.soundFile`` (Rhubarb writes the audio file's absolute path).

    Examples
    --------
    >>> print(format_rhubarb_json([{"start": 0, "end": 0.5, "value": "X"}], duration=0.5))
    {
      "metadata": {
        "soundFile": "",
        "duration": 0.50
      },
      "mouthCues": [
        { "start": 0.00, "end": 0.50, "value": "X" }
      ]
    }
    <BLANKLINE>
    """
    lines = ["{", '  "metadata": {', f'    "soundFile": {json.dumps(str(sound_file), ensure_ascii=True)},',
             f'    "duration": {_fmt(_cs(duration, "duration"))}', "  },", '  "mouthCues": [']
    cues = list(cues) or [{"start": 0, "end": 0, "value": "X"}]
    body = [f'    {{ "start": {_fmt(_cs(c["start"], "cue start"))}, "end": {_fmt(_cs(c["end"], "cue end"))}, '
            f'"value": "{c["value"]}" }}' for c in cues]
    return "\n".join(lines + [",\n".join(body), "  ]", "}"]) + "\n"


def format_rhubarb_tsv(cues, *, duration, extended_shapes=EXTENDED_SHAPES):
    """Cues in Rhubarb's TSV export format: ``start<TAB>shape`` lines, then the closed mouth at the end.

    The last line's shape is ``X``, or ``A`` when ``X`` is not among ``extended_shapes``.

    Examples
    --------
    >>> format_rhubarb_tsv([{"start": 0, "end": 0.5, "value": "X"}], duration=0.5)
    '0.00\\tX\\n0.50\\tX\\n'
    """
    closed = "X" if "X" in parse_extended_shapes(extended_shapes) else BASIC_SHAPE_OF["X"]
    lines = [f"{_fmt(_cs(c['start'], 'cue start'))}\t{c['value']}" for c in cues]
    lines.append(f"{_fmt(_cs(duration, 'duration'))}\t{closed}")
    return "\n".join(lines) + "\n"


def rhubarb_json(animation, *, sound_file="", extended_shapes=EXTENDED_SHAPES):
    """An animation's mouth cues as the text of a Rhubarb JSON file."""
    cues = mouth_cues(animation, extended_shapes=extended_shapes)
    return format_rhubarb_json(cues, duration=_duration_cs(animation) / 100, sound_file=sound_file)


def rhubarb_tsv(animation, *, extended_shapes=EXTENDED_SHAPES):
    """An animation's mouth cues as the text of a Rhubarb TSV file."""
    cues = mouth_cues(animation, extended_shapes=extended_shapes)
    return format_rhubarb_tsv(cues, duration=_duration_cs(animation) / 100, extended_shapes=extended_shapes)


def rhubarb_cues(animation, *, format="json", sound_file="", extended_shapes=EXTENDED_SHAPES):
    """An animation's mouth cues as text in one of :data:`CUE_FORMATS`.

    Raises
    ------
    ParameterError
        An unknown format or extended-shape letter.
    """
    if format not in CUE_FORMATS:
        raise ParameterError(f"cue format {format!r} is not one of {', '.join(CUE_FORMATS)} "
                             "(Rhubarb's json and tsv export formats)")
    if format == "tsv":
        return rhubarb_tsv(animation, extended_shapes=extended_shapes)
    return rhubarb_json(animation, sound_file=sound_file, extended_shapes=extended_shapes)
