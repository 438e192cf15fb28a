"""Context-dependent targets: rounding anticipated, bilabial closure fixed, carry-over, rest at pauses."""

import numpy as np
import pytest

from lipcal.synth import animate
from lipcal.synth import visemes as vz
from lipcal.synth.coarticulation import CARRYOVER, coarticulate
from lipcal.synth.text import syllabify
from lipcal.synth.timing import timeline


def _segs(text, rate=190.0):
    tl = timeline(syllabify(text), rate=rate)
    return tl, coarticulate(tl)


def _initial(segs, syllable):
    return next(s for s in segs if s.part == "initial" and s.syllable == syllable)


def test_segments_tile_the_timeline():
    tl, segs = _segs("八百标兵奔北坡，炮兵并排北边跑")
    assert segs[0].start == 0.0 and segs[-1].end == pytest.approx(tl.duration)
    for a, b in zip(segs, segs[1:]):
        assert b.start == pytest.approx(a.end, abs=1e-12)
    assert [s.part for s in segs].count("final") == len(tl.syllables)
    rest = [s for s in segs if s.part == "rest"]
    assert len(rest) == 3 and all(s.targets == vz.REST and s.viseme == 0 for s in rest)


@pytest.mark.parametrize("text", ["sa1 su1 si1", "da1 du1 di1", "zha1 zhu1 zhi1", "ba1 bu1 bi1",
                                  "ga1 gu1 ge1", "la1 lu1 li1", "ja1 jv1 ji1".replace("ja1", "jia1")])
def test_rounding_is_anticipated_across_the_consonant(text):
    # the same consonant is rounder (narrower, more protruded) before u (ü) than before a or i (e)
    _, segs = _segs(text)
    before_a, before_u, before_i = (_initial(segs, k).targets for k in range(3))
    assert before_u.width_mm < min(before_a.width_mm, before_i.width_mm)
    assert before_u.protrusion_mm > max(before_a.protrusion_mm, before_i.protrusion_mm)


def test_bilabial_vertical_target_ignores_context():
    _, segs = _segs("ba1 bu4 bi3 ma1 pa4")
    vert = {(_initial(segs, k).targets.upper_rel, _initial(segs, k).targets.lower_rel,
             _initial(segs, k).targets.upper_mm, _initial(segs, k).targets.lower_mm) for k in range(5)}
    c = vz.BILABIAL_COMPRESSION_MM
    assert vert == {(0.0, 0.0, -c, -c)}


def test_f_puts_the_lower_lip_on_the_teeth():
    _, segs = _segs("fa1 fu2")
    for k in range(2):
        t = _initial(segs, k).targets
        assert t.lower_mm == vz.LABIODENTAL_LOWER_MM < 0 and t.lower_rel == 0.0 and t.upper_rel > 0


def test_lingual_consonant_opening_follows_the_vowel():
    _, segs = _segs("da1 di1")
    assert _initial(segs, 0).targets.lower_rel > _initial(segs, 1).targets.lower_rel


def test_carryover_only_without_a_pause():
    _, joined = _segs("wu3 a1")
    _, paused = _segs("wu3, a1")
    a_joined = [s for s in joined if s.part == "final"][1].targets
    a_paused = [s for s in paused if s.part == "final"][1].targets
    u = [s for s in joined if s.part == "final"][0].targets
    assert a_joined.width_mm == pytest.approx((1 - CARRYOVER) * a_paused.width_mm + CARRYOVER * u.width_mm)
    assert a_paused.width_mm == vz.targets(vz.final_features("a")).width_mm


def test_anticipated_rounding_shows_in_the_animation():
    # by the end of s (just before the vowel starts) the lips are already rounder before u
    su, sa = animate("sa1 su1", rate=190), animate("sa1 sa1", rate=190)
    s2 = su.syllables[1]
    f = int(np.ceil(s2.initial_end * su.fps)) - 1
    assert su.protrusion[f] > sa.protrusion[f] + 0.5    # mm; u's target is 5 mm, several times that
    assert su.width[f] < sa.width[f] - 1.0
