r"""The lips as a second witness of the syllables: audio nuclei checked against the lip opening.

Where the video of the speaker is there, the lip opening says two things the
audio cannot: whether the speaker is speaking at all (a voice in the background
moves no lips), and, for most syllables, one opening-closing cycle per syllable.
:func:`combine_with_lips` uses both, per audio utterance:

1. **visual span**: the lips are *open* where the opening exceeds its 5th
   percentile by a quarter of its 5-95% range; an audio nucleus farther than
   0.12 s outside the first and last open frame of its utterance is removed
   (background speech, noise bursts);
2. **added syllables** (``add=True``, off by default): an opening peak
   (prominence at least 8% of the range) between the first and last kept
   nucleus, and at least 0.7 median nucleus spacings from every nucleus, is a
   syllable the audio missed.

Measured on the five GRID clips with their MediaPipe and dlib lip references
(``python tools/bench_rate.py --lips``, ``docs/quality.md``): the visual span
takes away about half of what four-talker babble adds to the two-band
counter's count (+47% to +24% at 20 dB) and changes nothing on clean or
white-noise speech. The added syllables do not pay with the two-band counter
(none on clean speech, one too many in babble), so they are off by default;
with lipcal's earlier ``adaptive`` counter, which misses more, they gain 3
points on clean speech. The lips alone count 9% (dlib) to 24% (MediaPipe) low:
unstressed syllables often have no lip cycle of their own.

Examples
--------
>>> import numpy as np
>>> from lipcal.rate import Utterance
>>> t = np.arange(0, 3, 0.04)                        # 25 fps
>>> opening = np.where((t > 0.9) & (t < 2.1), 1 + np.cos(2 * np.pi * 4 * t), 0.0)   # lips move 0.9-2.1 s
>>> nuclei = (0.3, 1.0, 1.25, 1.5, 1.75, 2.0)        # the first one is a cough in the background
>>> u = Utterance(0.2, 2.1, 6, 60 * 6 / 1.9, "audio", nuclei=nuclei)
>>> out = combine_with_lips([u], t, opening)
>>> out.contributions[0].to_dict()
{'audio': 6, 'removed': 1, 'added': 0, 'syllables': 5, 'witnessed': True}
>>> out.utterances[0].syllables, round(out.utterances[0].start, 2)
(5, 0.9)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import NotEnoughDataError, ParameterError

__all__ = ["LipContribution", "LipCombination", "combine_with_lips", "lip_opening"]

SPAN_FRACTION = 0.25
"""The lips are open above the 5th percentile plus this fraction of the opening's 5-95% range."""
SPAN_PAD_S = 0.12
"""Nuclei up to this far (s) outside the first and last open frame of an utterance are kept."""
PEAK_PROMINENCE = 0.08
"""An opening peak needs this prominence, as a fraction of the 5-95% range, to be a syllable."""
ADD_GAP = 0.7
"""A lip peak adds a syllable only this many median nucleus spacings away from every audio nucleus."""


@dataclass(frozen=True)
class LipContribution:
    """What the audio and the lips each gave one utterance.

    Attributes
    ----------
    audio : int
        Nuclei the audio found.
    removed : tuple of float
        Times (s) of the audio nuclei outside the lips' speech span.
    added : tuple of float
        Times (s) of lip-opening peaks counted as syllables the audio missed.
    witnessed : bool
        ``False`` where the lip series does not cover the utterance (or it has no
        audio nuclei): it passed unchanged.
    """

    audio: int
    removed: tuple = ()
    added: tuple = ()
    witnessed: bool = True

    @property
    def syllables(self):
        """The combined count: ``audio - len(removed) + len(added)``."""
        return self.audio - len(self.removed) + len(self.added)

    def to_dict(self):
        return {"audio": self.audio, "removed": len(self.removed), "added": len(self.added),
                "syllables": self.syllables, "witnessed": self.witnessed}


@dataclass(frozen=True)
class LipCombination:
    """The audio's utterances with the lips as a second witness (:func:`combine_with_lips`).

    Attributes
    ----------
    utterances : tuple of Utterance
        The combined utterances, in order; one the lips removed every nucleus of is
        left out. Source ``"audio"``, their ``nuclei`` the combined ones.
    contributions : tuple of LipContribution
        One per input utterance, in the input's order.
    open_level : float
        The opening (in the series' unit) above which the lips were taken to be open.
    """

    utterances: tuple
    contributions: tuple
    open_level: float

    @property
    def removed(self):
        """Audio nuclei removed by the visual span, over all utterances."""
        return sum(len(c.removed) for c in self.contributions)

    @property
    def added(self):
        """Syllables added by the lips, over all utterances."""
        return sum(len(c.added) for c in self.contributions)

    def to_dict(self):
        return {"utterances": [u.to_dict() for u in self.utterances],
                "contributions": [c.to_dict() for c in self.contributions], "open_level": self.open_level}


def lip_opening(tracks):
    """The inner lip opening of tracked lips: ``(t, opening)``, px, NaN where a frame is not valid.

    ``lower_inner_y - upper_inner_y`` of :class:`lipcal.tracking.track.Tracks`.
    """
    from .tracking.points import POINT_NAMES

    up, lo = POINT_NAMES.index("upper_inner"), POINT_NAMES.index("lower_inner")
    opening = tracks.points[:, lo, 1] - tracks.points[:, up, 1]
    return np.asarray(tracks.t, float), np.where(tracks.valid, opening, np.nan)


def _series(t, opening):
    t = np.asarray(t, dtype=float)
    o = np.asarray(opening, dtype=float)
    if t.ndim != 1 or o.shape != t.shape or t.size < 5:
        raise ParameterError(f"t and opening must be 1-D arrays of the same length (5 frames or more), got shapes "
                             f"{t.shape} and {o.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ParameterError("t must be finite, increasing frame times (s)")
    ok = np.isfinite(o)
    if ok.sum() < max(5, 0.5 * o.size):
        raise NotEnoughDataError(f"the lip opening is known in {int(ok.sum())} of {o.size} frames; at least half "
                                 "are needed for the lips to witness the syllables", found=int(ok.sum()),
                                 needed=int(max(5, 0.5 * o.size)))
    o = np.interp(t, t[ok], o[ok])
    lo, hi = np.percentile(o, [5, 95])
    if not hi > lo:
        raise NotEnoughDataError("the lip opening does not vary (its 5th and 95th percentiles are equal): "
                                 "the lips say nothing about the syllables; check the tracking", found=0, needed=1)
    return t, o, float(lo), float(hi - lo)


def combine_with_lips(utterances, t, opening, *, add=False):
    """Combine the audio's syllable nuclei with the lip opening, per utterance.

    Parameters
    ----------
    utterances : sequence of Utterance
        Audio utterances with their ``nuclei`` (:func:`lipcal.rate.utterances_from_audio`,
        ``RateReport.audio_utterances``). Utterances without nuclei (a count from
        a transcript, or given) pass unchanged.
    t : array_like, shape (n,)
        Frame times (s), on the audio's clock (``Tracks.t``).
    opening : array_like, shape (n,)
        Lip opening per frame, any unit (px, mouth widths): the inner opening
        (:func:`lip_opening`) or the sum of the lips' displacements. NaN marks a
        frame that was not tracked.
    add : bool
        Also add the opening peaks the audio missed (step 2 of the module; off by
        default: it does not pay with the default counter).

    Returns
    -------
    LipCombination

    Raises
    ------
    ParameterError
        ``t`` and ``opening`` of different shapes, or ``t`` not increasing.
    NotEnoughDataError
        The opening is known in fewer than half the frames, or does not vary.
    """
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import find_peaks

    from .syllables import utterance_reasons

    t, o, base, rng = _series(t, opening)
    level = base + SPAN_FRACTION * rng
    s = gaussian_filter1d(o, 0.7)
    pk, _ = find_peaks(s, prominence=PEAK_PROMINENCE * rng)
    peaks = t[pk]
    out, contrib = [], []
    for u in utterances:
        nuc = np.asarray(u.nuclei, dtype=float)
        if nuc.size == 0 or u.start < t[0] - SPAN_PAD_S or u.end > t[-1] + SPAN_PAD_S:
            out.append(u)
            contrib.append(LipContribution(audio=int(u.syllables), witnessed=False))
            continue
        win = (t >= u.start - SPAN_PAD_S) & (t <= u.end + SPAN_PAD_S)
        open_t = t[win & (o > level)]
        if open_t.size:
            keep = (nuc >= open_t[0] - SPAN_PAD_S) & (nuc <= open_t[-1] + SPAN_PAD_S)
        else:
            keep = np.zeros(nuc.size, bool)
        kept = nuc[keep]
        added = np.zeros(0)
        if add and kept.size >= 2:
            spacing = float(np.median(np.diff(kept))) if kept.size >= 3 else 0.2
            cand = peaks[(peaks > kept[0]) & (peaks < kept[-1])]
            added = np.array([p for p in cand if np.min(np.abs(kept - p)) >= ADD_GAP * spacing])
        contrib.append(LipContribution(audio=int(nuc.size), removed=tuple(float(v) for v in nuc[~keep]),
                                       added=tuple(float(v) for v in added)))
        new = np.sort(np.r_[kept, added])
        if new.size == 0:
            continue
        if new.size == nuc.size and not added.size:
            out.append(u)
            continue
        # the audio's lead-in before its first nucleus and tail after its last stay as they were
        start, end = new[0] - (nuc[0] - u.start), new[-1] + (u.end - nuc[-1])
        recording = [r for r in u.low_confidence.split("; ") if r and r not in utterance_reasons(nuc)]
        why = "; ".join(tuple(recording) + utterance_reasons(new))
        out.append(replace(u, start=float(start), end=float(end), syllables=int(new.size),
                           rate=60.0 * new.size / (end - start), nuclei=tuple(float(v) for v in new),
                           low_confidence=why))
    return LipCombination(utterances=tuple(out), contributions=tuple(contrib), open_level=float(level))
