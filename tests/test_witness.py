"""Tests of lipcal.witness: the lips as a second witness of the audio's syllables.

Ground truth: a synthetic lip opening with one opening-closing cycle per syllable at
known times, and audio nuclei made from those times with the audio's two kinds of
error put in by hand (nuclei from a voice in the background while the lips are still,
a syllable missed); then the five real GRID clips with their MediaPipe lip reference
(tests/data/speech/grid_lips) under four-talker babble.
"""

import json

import numpy as np
import pytest

from lipcal.errors import NotEnoughDataError, ParameterError
from lipcal.rate import Utterance
from lipcal.witness import combine_with_lips, lip_opening
from tests.helpers import DATA

FPS = 25.0
SYLLABLES = (1.0, 1.25, 1.5, 1.75, 2.0, 2.25)  # true syllable times (s), 4 per second


@pytest.fixture
def lips(rng):
    """Frame times and an inner opening (px): a 6 px cycle per syllable, 0.2 px of tracking noise."""
    t = np.arange(0, 4.0, 1 / FPS)
    o = sum(6.0 * np.exp(-0.5 * ((t - c) / 0.06) ** 2) for c in SYLLABLES)
    return t, o + 0.2 * rng.standard_normal(t.size)


def _utt(nuclei, start, end, **kw):
    return Utterance(start, end, len(nuclei), 60 * len(nuclei) / (end - start), "audio", nuclei=tuple(nuclei), **kw)


def test_background_nuclei_removed_and_a_missed_syllable_added(lips):
    t, o = lips
    # the audio: a background voice at 0.4 and 2.9 s (lips still), and 1.5 s missed
    audio = _utt((0.4, 1.0, 1.25, 1.75, 2.0, 2.25, 2.9), 0.3, 3.0)
    out = combine_with_lips([audio], t, o, add=True)
    (c,) = out.contributions
    assert c.audio == 7 and c.removed == (0.4, 2.9)
    assert len(c.added) == 1 and c.added[0] == pytest.approx(1.5, abs=1 / FPS)
    (u,) = out.utterances
    assert u.syllables == c.syllables == len(SYLLABLES)
    # the audio's lead-in (0.1 s before its first nucleus) and tail stay: edges move with the nuclei
    assert (u.start, u.end) == (pytest.approx(0.9), pytest.approx(2.35))
    assert u.rate == pytest.approx(60 * 6 / 1.45)
    assert u.source == "audio" and len(u.nuclei) == 6
    assert (out.removed, out.added) == (2, 1)
    # removing only (the default)
    only = combine_with_lips([audio], t, o)
    assert only.utterances[0].syllables == 5 and only.contributions[0].added == ()


def test_a_correct_count_is_left_alone(lips):
    t, o = lips
    audio = _utt(SYLLABLES, 0.9, 2.35)
    out = combine_with_lips([audio], t, o, add=True)
    assert out.utterances == (audio,)
    assert out.contributions[0].to_dict() == {"audio": 6, "removed": 0, "added": 0, "syllables": 6, "witnessed": True}


def test_an_utterance_without_lip_movement_is_dropped(lips):
    t, o = lips
    speech, babble = _utt(SYLLABLES, 0.9, 2.35), _utt((2.8, 3.05, 3.3), 2.7, 3.4, low_confidence="noisy: x")
    out = combine_with_lips([speech, babble], t, o)
    assert out.utterances == (speech,)
    assert out.contributions[1].removed == (2.8, 3.05, 3.3) and out.contributions[1].syllables == 0


def test_what_the_lips_cannot_witness_passes_unchanged(lips):
    t, o = lips
    later = _utt((5.0, 5.3, 5.6), 4.9, 5.7)  # after the video's end
    given = Utterance(0.9, 2.35, 6, 248.0, "given")  # a count given: no nuclei
    out = combine_with_lips([later, given], t, o)
    assert out.utterances == (later, given)
    assert [c.witnessed for c in out.contributions] == [False, False]


def test_reasons_follow_the_new_count(lips):
    t, o = lips
    # two syllables heard, one of them in the background: the recording's reason stays, the count's follows
    audio = _utt((0.4, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25), 0.3, 2.35, low_confidence="audio clipped (1.0% of samples)")
    (u,) = combine_with_lips([audio], t, o).utterances
    assert u.low_confidence == "audio clipped (1.0% of samples)"
    short = _utt((0.4, 1.0), 0.3, 1.1, low_confidence="only 2 syllables: a rate needs at least 3")
    (u,) = combine_with_lips([short], t, o).utterances
    assert u.low_confidence == "only 1 syllable: a rate needs at least 3"


def test_bad_lip_series(lips):
    t, o = lips
    u = [_utt(SYLLABLES, 0.9, 2.35)]
    with pytest.raises(ParameterError, match="same length"):
        combine_with_lips(u, t, o[:-1])
    with pytest.raises(ParameterError, match="increasing"):
        combine_with_lips(u, t[::-1], o)
    with pytest.raises(NotEnoughDataError, match="does not vary"):
        combine_with_lips(u, t, np.ones_like(t))
    with pytest.raises(NotEnoughDataError, match="half"):
        combine_with_lips(u, t, np.where(t < 3.0, np.nan, o))
    # untracked frames (NaN) are bridged
    gaps = o.copy()
    gaps[::7] = np.nan
    assert combine_with_lips(u, t, gaps).utterances[0].syllables == 6


def test_lip_opening_of_tracks():
    from lipcal.tracking.points import POINT_NAMES
    from lipcal.tracking.track import Tracks

    n = 6
    pts = np.zeros((n, 6, 2))
    pts[:, POINT_NAMES.index("upper_inner"), 1] = 100.0
    pts[:, POINT_NAMES.index("lower_inner"), 1] = 100.0 + np.arange(n)
    conf = np.ones((n, 6))
    conf[2] = 0.0
    tr = Tracks(t=np.arange(n) / 30, frame=np.arange(n), points=pts, conf=conf, upper_lip_px=np.zeros(n),
                lower_lip_px=np.zeros(n), width_px=np.full(n, 60.0), fps=30.0)
    t, o = lip_opening(tr)
    np.testing.assert_allclose(t, np.arange(n) / 30)
    np.testing.assert_array_equal(o, [0, 1, np.nan, 3, 4, 5])


def test_grid_babble_the_lips_remove_what_the_background_adds():
    # the five GRID speakers with four-talker babble (LibriVox readers) at 20 dB: the audio counts
    # far too many syllables (the babble has syllables too); the lips' speech span takes away about
    # half of the excess (measured: 15 -> 8 of 32 syllables, docs/quality.md), and on the clean clips
    # it changes nothing
    import csv

    from lipcal.rate import utterances_from_audio
    from lipcal.tracking.video import read_audio
    from tools.bench_rate import seed_of, variant

    speech = DATA / "speech"
    clips = json.loads((speech / "clips.json").read_text())["clips"]
    pool = [read_audio(speech / c["file"])[0].astype(float) for c in clips if c["set"] == "librivox"]
    excess_audio, excess_both = [], []
    for c in (c for c in clips if c["set"] == "grid"):
        x, sr = read_audio(speech / c["file"])
        ref = speech / "grid_lips" / "mediapipe" / f"{c['id'][5:]}.csv"
        rows = list(csv.DictReader(ref.read_text().splitlines()))
        t = np.array([float(r["t"]) for r in rows])
        o = np.array([float(r["lower_inner_y"]) - float(r["upper_inner_y"]) for r in rows])
        clean = utterances_from_audio(x, sr)
        assert combine_with_lips(clean, t, o).utterances == clean
        y, sr = variant(x.astype(float), sr, "babble_20", seed_of(c["id"][5:]), pool)
        u = utterances_from_audio(y, sr)
        excess_audio.append(sum(v.syllables for v in u) - c["syllables"])
        excess_both.append(sum(v.syllables for v in combine_with_lips(u, t, o).utterances) - c["syllables"])
    assert sum(excess_audio) > 5
    assert sum(excess_both) <= 0.6 * sum(excess_audio)
