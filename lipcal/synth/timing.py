"""Timing: when each syllable is spoken at a target rate.

The rate ``R`` is in syllables per minute (one Mandarin character is one
syllable), so every syllable lasts ``60 / R`` seconds. Inside a syllable the
initial takes a fraction of it that depends on the initial's visual class
(:data:`INITIAL_FRACTION`; the zero initial takes none). The fractions are a
lipcal choice, not measurements: stop closures (d t g k) a quarter of the
syllable, bilabial closures (b p m) a little longer so that the closure is
visible, fricatives and affricates about a third, reflecting that frication
noise outlasts a stop closure in CV syllables. Punctuation adds a
pause between syllables (:data:`PAUSE_SECONDS`: 0.25 s short, 0.6 s long,
fixed in seconds, so the speaking rate is the rate inside the phrases). The
utterance starts after ``lead_in`` seconds of rest and ends with ``lead_out``
seconds of rest.

So the speech lasts ``n_syllables * 60 / R + sum(pauses)``, exactly; the
animation's frame count rounds the whole up to a frame.

This step only needs the syllables and the rate, so a later aligner (e.g. to
real audio) can replace it by another function that returns a
:class:`Timeline`.

Examples
--------
>>> from lipcal.synth.text import syllabify
>>> tl = timeline(syllabify("八百，标兵"), rate=120, lead_in=0.5, lead_out=0.5)
>>> [round(s.start, 3) for s in tl.syllables]
[0.5, 1.0, 1.75, 2.25]
>>> round(tl.duration, 3), round(tl.speech_end, 3)
(3.25, 2.75)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ParameterError
from .animation import SyllableTiming
from .text import Pause, Syllable
from .visemes import initial_class

__all__ = ["INITIAL_FRACTION", "PAUSE_SECONDS", "PauseTiming", "Timeline", "timeline", "n_frames"]

INITIAL_FRACTION = {
    "bilabial": 0.30,       # closure of b p m
    "labiodental": 0.35,    # f
    "alveolar": 0.25,       # d t n l
    "retroflex": 0.35,      # zh ch sh r
    "alveolopalatal": 0.35, # j q x
    "dental": 0.35,         # z c s
    "velar": 0.25,          # g k h
    "zero": 0.0,
}
"""Fraction of the syllable taken by its initial, by visual class."""

PAUSE_SECONDS = {"short": 0.25, "long": 0.6}
"""Pause durations (s) at comma-like marks and at sentence ends."""


@dataclass(frozen=True)
class PauseTiming:
    """A pause: ``kind`` (short/long), ``start``, ``end`` (s), and the syllable it follows."""

    kind: str
    start: float
    end: float
    after: int


@dataclass(frozen=True)
class Timeline:
    """When everything is said.

    Attributes
    ----------
    rate : float
        Syllables per minute.
    syllables : tuple of SyllableTiming
    pauses : tuple of PauseTiming
    lead_in, lead_out : float
        Rest before and after the speech (s).
    speech_start, speech_end : float
        First syllable's onset and last syllable's end (s).
    duration : float
        ``speech_end + lead_out`` (s).
    """

    rate: float
    syllables: tuple
    pauses: tuple
    lead_in: float
    lead_out: float
    speech_start: float
    speech_end: float
    duration: float


def _check_positive(name, value, *, allow_zero=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        raise ParameterError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return float(value)


def timeline(units, *, rate, lead_in=0.4, lead_out=0.4, pause_seconds=None, initial_fraction=None):
    """Syllable timing from the text's units and the rate.

    Parameters
    ----------
    units : sequence of Syllable and Pause
        From :func:`lipcal.synth.text.syllabify`.
    rate : float
        Syllables per minute, > 0.
    lead_in, lead_out : float
        Rest before the first and after the last syllable (s), >= 0.
    pause_seconds : dict, optional
        Overrides of :data:`PAUSE_SECONDS`.
    initial_fraction : dict, optional
        Overrides of :data:`INITIAL_FRACTION` (by class), each in [0, 1).

    Returns
    -------
    Timeline

    Raises
    ------
    ParameterError
        Non-positive rate, negative lead-in/out or pause, a fraction outside [0, 1),
        no syllable.
    """
    rate = _check_positive("rate (syllables/min)", rate)
    lead_in = _check_positive("lead_in (s)", lead_in, allow_zero=True)
    lead_out = _check_positive("lead_out (s)", lead_out, allow_zero=True)
    pauses = dict(PAUSE_SECONDS)
    pauses.update(pause_seconds or {})
    for k, v in pauses.items():
        _check_positive(f"pause_seconds[{k!r}]", v, allow_zero=True)
    fractions = dict(INITIAL_FRACTION)
    fractions.update(initial_fraction or {})
    for k, v in fractions.items():
        _check_positive(f"initial_fraction[{k!r}]", v, allow_zero=True)
        if v >= 1:
            raise ParameterError(f"initial_fraction[{k!r}] must be < 1, got {v}")
    return _timeline(tuple(units), rate, lead_in, lead_out, pauses, fractions)


def _timeline(units, rate, lead_in, lead_out, pauses, fractions):
    dur = 60.0 / rate
    t = lead_in
    syl, pts = [], []
    for u in units:
        if isinstance(u, Pause):
            if u.kind not in pauses:
                raise ParameterError(f"unknown pause kind {u.kind!r}; use one of {', '.join(pauses)}")
            if syl:  # a leading pause has no syllable before it: dropped
                pts.append(PauseTiming(u.kind, t, t + pauses[u.kind], len(syl) - 1))
                t += pauses[u.kind]
            continue
        if not isinstance(u, Syllable):
            raise ParameterError(f"timeline takes Syllable and Pause items, got {type(u).__name__}")
        frac = fractions[initial_class(u.initial)]
        syl.append(SyllableTiming(index=len(syl), text=u.text, pinyin=u.pinyin, initial=u.initial,
                                  final=u.final, start=t, initial_end=t + frac * dur, end=t + dur))
        t += dur
    if not syl:
        raise ParameterError("timeline needs at least one syllable")
    while pts and pts[-1].start >= syl[-1].end:  # trailing pause: the lead-out replaces it
        pts.pop()
    speech_end = syl[-1].end
    return Timeline(rate=rate, syllables=tuple(syl), pauses=tuple(pts), lead_in=lead_in, lead_out=lead_out,
                    speech_start=syl[0].start, speech_end=speech_end, duration=speech_end + lead_out)


def n_frames(duration, fps):
    """Frames covering ``duration`` seconds at ``fps``: ``ceil(duration * fps)`` (at least 1).

    A duration within 1e-9 frames of a whole number of frames is not rounded up.

    Examples
    --------
    >>> n_frames(1.0, 30.0), n_frames(1.01, 30.0)
    (30, 31)
    """
    x = duration * fps
    n = math.ceil(x - 1e-9)
    return max(1, int(n))
