"""Syllable timing at a target rate, pauses, lead-in/out, and the animation's length."""

import math

import pytest

from lipcal.errors import ParameterError
from lipcal.synth import animate
from lipcal.synth.text import syllabify
from lipcal.synth.timing import INITIAL_FRACTION, PAUSE_SECONDS, n_frames, timeline
from lipcal.synth.visemes import initial_class

TEXT = "八百标兵奔北坡，炮兵并排北边跑。中国科大！安"


@pytest.mark.parametrize("rate", [117.0, 190.0, 286.0])
def test_syllables_last_60_over_r_and_split_by_class(rate):
    tl = timeline(syllabify(TEXT), rate=rate, lead_in=0.3, lead_out=0.2)
    for s in tl.syllables:
        assert s.end - s.start == pytest.approx(60.0 / rate, abs=1e-12)
        frac = INITIAL_FRACTION[initial_class(s.initial)]
        assert s.initial_end - s.start == pytest.approx(frac * 60.0 / rate, abs=1e-12)
    assert [p.kind for p in tl.pauses] == ["short", "long", "long"]
    assert tl.speech_start == 0.3
    n = len(tl.syllables)
    pauses = PAUSE_SECONDS["short"] + 2 * PAUSE_SECONDS["long"]
    assert tl.speech_end - tl.speech_start == pytest.approx(n * 60.0 / rate + pauses, abs=1e-9)
    assert tl.duration == pytest.approx(tl.speech_end + 0.2, abs=1e-12)


@pytest.mark.parametrize("rate", [117.0, 190.0, 286.0])
@pytest.mark.parametrize("fps", [25.0, 30.0, 60.0])
def test_animation_duration_to_a_frame(rate, fps):
    # duration = lead_in + syllables * 60/R + pauses + lead_out, to within one frame
    anim = animate(TEXT, rate=rate, fps=fps, lead_in=0.4, lead_out=0.4)
    n = len(anim.syllables)
    expected = 0.4 + n * 60.0 / rate + PAUSE_SECONDS["short"] + 2 * PAUSE_SECONDS["long"] + 0.4
    assert 0 <= anim.duration - expected < 1.0 / fps
    assert anim.t[1] - anim.t[0] == pytest.approx(1.0 / fps)


def test_pause_overrides_and_no_trailing_pause():
    tl = timeline(syllabify("八，百。"), rate=120, lead_in=0, lead_out=0, pause_seconds={"short": 1.0})
    assert [(p.kind, p.end - p.start) for p in tl.pauses] == [("short", 1.0)]
    assert tl.duration == pytest.approx(0.5 + 1.0 + 0.5)


@pytest.mark.parametrize("kwargs", [dict(rate=0), dict(rate=-5), dict(rate=float("nan")),
                                    dict(rate=190, lead_in=-1), dict(rate=190, lead_out=math.inf),
                                    dict(rate=190, initial_fraction={"bilabial": 1.0})])
def test_bad_timing_arguments(kwargs):
    with pytest.raises(ParameterError):
        timeline(syllabify("八百"), **kwargs)


def test_n_frames_rounds_up_but_not_float_noise():
    assert n_frames(1.0, 30.0) == 30
    assert n_frames(0.1 * 3, 10.0) == 3
    assert n_frames(1.0 + 1e-6, 30.0) == 31
    assert n_frames(0.0, 30.0) == 1
