"""Coarticulation: context-dependent lip targets, by triphone-style rules.

The paper's synthesizer uses context-dependent triphones: a segment's mouth
shape depends on its neighbours. lipcal implements that as a small set of
deterministic rules over the segment sequence (rest, initial, final), each
segment getting one piecewise-constant target that the second-order dynamics
(:mod:`lipcal.synth.dynamics`) then smooths; the lag of those dynamics gives the
transition shapes. Rules (and why):

1. **Rounding is anticipated across consonants.** A consonant's rounding and
   protrusion are the larger of its own and those of the following final, and
   its spreading is mostly the final's (``0.3 own + 0.7 final``, cut by the
   final's rounding). The lips round during the consonant before a rounded
   vowel (``su``, ``bu``, ``shuo``) -- the look-ahead behaviour of lip rounding
   (Benguerel & Cowan 1974; Perkell & Matthies 1992), which Mandarin shows across
   its single-consonant onsets.
2. **Bilabial closure is always reached.** ``b p m`` have a fixed vertical target
   beyond contact (:data:`lipcal.synth.visemes.BILABIAL_COMPRESSION_MM`) that no
   context changes; only their width and protrusion follow the next final
   (``bu`` closes with protruded lips). The dynamics deepens the compression
   where a fast rate would otherwise leave the lips apart.
3. **f** puts the lower lip on the upper incisors whatever the context; its
   width and protrusion take 70% and 50% of the next final's.
4. **Lingual consonants leave the lips to the vowel.** d t n l, g k h, z c s,
   zh ch sh r, j q x get a vertical opening that blends their own (jaw height
   for the tongue gesture) with the following final's by the class weight of
   :func:`lipcal.synth.visemes.consonant_features`.
5. **Carry-over.** A final keeps 15% of the previous syllable's final's width
   and protrusion when no pause separates them (perseveratory rounding is weaker
   than anticipatory; Perkell & Matthies 1992).
6. **Pauses and lead-in/out are rest** (lips lightly closed, all targets 0).
7. **Bilabial closing gestures lead the acoustic closure.** The target of
   ``b p m`` takes over ``closure_lead`` seconds before the consonant's acoustic
   onset (at most half of the preceding segment), so that the lips meet about
   when the closure starts instead of a movement time later: the closing
   movement of a bilabial begins during the preceding vowel (Löfqvist & Gracco
   1997; Gracco 1988). The dynamics passes the lower lip's contraction time
   ``T/4`` at the rate. The segment's ``start``/``end`` (and its viseme) stay
   the acoustic ones; ``onset`` is the earlier target onset.

Examples
--------
>>> from lipcal.synth.text import syllabify
>>> from lipcal.synth.timing import timeline
>>> segs = coarticulate(timeline(syllabify("sa su"), rate=190))
>>> [s.part for s in segs]
['rest', 'initial', 'final', 'initial', 'final', 'rest']
>>> segs[3].targets.width_mm < segs[1].targets.width_mm   # s before u is rounded
True
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..errors import ParameterError
from . import visemes as vz

__all__ = ["Segment", "coarticulate", "CARRYOVER", "ANTICIPATION_SPREAD_OWN"]

CARRYOVER = 0.15
"""Share of the previous final's width and protrusion kept by a final (rule 5)."""

ANTICIPATION_SPREAD_OWN = 0.3
"""Share of a consonant's own spreading (the rest is the next final's; rule 1)."""


@dataclass(frozen=True)
class Segment:
    """One piecewise-constant stretch of targets.

    Attributes
    ----------
    start, end : float
        Time span (s).
    part : str
        ``rest``, ``initial`` or ``final``.
    syllable : int
        Syllable index, -1 for rest.
    viseme : int
        Viseme id (:data:`lipcal.synth.visemes.VISEMES`).
    targets : lipcal.synth.visemes.RegionTargets
    onset : float or None
        When the targets take over, if earlier than ``start`` (a led bilabial
        closure, rule 7); None means ``start``.
    """

    start: float
    end: float
    part: str
    syllable: int
    viseme: int
    targets: vz.RegionTargets
    onset: float | None = None

    @property
    def target_onset(self):
        """When the segment's targets take over (s): ``onset``, or ``start`` when not led."""
        return self.start if self.onset is None else self.onset


def _consonant(initial, nxt):
    """Targets of an initial before the final with features ``nxt``."""
    cls = vz.initial_class(initial)
    final_t = vz.targets(nxt)
    if cls == "bilabial":
        c = vz.BILABIAL_COMPRESSION_MM
        return vz.RegionTargets(0.0, 0.0, -c, -c, final_t.width_mm, final_t.protrusion_mm)
    if cls == "labiodental":
        return vz.RegionTargets(vz.LABIODENTAL_UPPER_REL, 0.0, 0.0, vz.LABIODENTAL_LOWER_MM,
                                0.7 * final_t.width_mm, 0.5 * final_t.protrusion_mm)
    own, w = vz.consonant_features(cls)
    rounding = max(own.rounding, nxt.rounding)
    spreading = (ANTICIPATION_SPREAD_OWN * own.spreading
                 + (1 - ANTICIPATION_SPREAD_OWN) * nxt.spreading) * (1 - nxt.rounding)
    feat = vz.LipFeatures(openness=w * own.openness + (1 - w) * nxt.openness, rounding=rounding,
                          spreading=spreading, protrusion=max(own.protrusion, nxt.protrusion))
    return vz.targets(feat)


def coarticulate(tl, *, closure_lead=0.0):
    """Context-dependent targets of a timeline's segments.

    Parameters
    ----------
    tl : lipcal.synth.timing.Timeline
    closure_lead : float
        How long (s) a bilabial closure's targets lead its acoustic onset
        (rule 7); capped at half the preceding segment.

    Returns
    -------
    tuple of Segment
        Covering ``[0, tl.duration]`` without gaps, in time order; rest at the
        start, at pauses and at the end.
    """
    if isinstance(closure_lead, bool) or not isinstance(closure_lead, (int, float)) \
            or not 0 <= closure_lead < float("inf"):
        raise ParameterError(f"closure_lead must be a finite number of seconds >= 0, got {closure_lead!r}")
    segs = []
    t = 0.0
    prev_final = None  # targets of the previous final, None after rest
    for syl in tl.syllables:
        if syl.start > t + 1e-12:
            segs.append(Segment(t, syl.start, "rest", -1, 0, vz.REST))
            prev_final = None
        feat = vz.final_features(syl.final, syl.initial)
        fin = vz.targets(feat)
        if prev_final is not None:
            fin = replace(fin,
                          width_mm=(1 - CARRYOVER) * fin.width_mm + CARRYOVER * prev_final.width_mm,
                          protrusion_mm=(1 - CARRYOVER) * fin.protrusion_mm
                          + CARRYOVER * prev_final.protrusion_mm)
        if syl.initial_end > syl.start:
            onset = None
            if closure_lead > 0 and vz.initial_class(syl.initial) == "bilabial" and segs:
                prev = segs[-1]
                onset = max(syl.start - closure_lead, prev.start + 0.5 * (prev.end - prev.start))
            segs.append(Segment(syl.start, syl.initial_end, "initial", syl.index,
                                vz.initial_viseme(syl.initial), _consonant(syl.initial, feat), onset))
        segs.append(Segment(syl.initial_end, syl.end, "final", syl.index,
                            vz.final_viseme(syl.final, syl.initial), fin))
        prev_final = fin
        t = syl.end
    segs.append(Segment(t, max(tl.duration, t), "rest", -1, 0, vz.REST))
    return tuple(segs)
