"""Tests of lipcal.syllables: the two-band counter on real English speech, and the checks of the audio.

Ground truth: the 36 real clips of tests/data/speech (GRID, LibriVox readings, CMU and
praatio phrases, CMU ARCTIC; words counted with the CMU Pronouncing Dictionary,
tests/data/speech/CREDITS.md). Measured there (docs/quality.md): a mean absolute count
error of 8.6% per clip and a bias of -5.7%, where lipcal's earlier adaptive counter had
18.1% and -11.2%. The per-clip error has an sd of about 12%, so over 36 clips the mean
absolute error is known to about 1.2 points: the bounds below (11% and 9%) hold the
measurement with two such margins and fail the earlier counter.
"""

import json

import numpy as np
import pytest

from lipcal import syllables as S
from lipcal.rate import syllable_nuclei, utterances_from_audio
from tests.helpers import DATA

SPEECH = DATA / "speech"


@pytest.fixture(scope="module")
def clips():
    from lipcal.tracking.video import read_audio

    meta = json.loads((SPEECH / "clips.json").read_text())
    out = {}
    for c in meta["clips"]:
        x, sr = read_audio(SPEECH / c["file"])
        out[c["id"]] = dict(c, x=x.astype(float), sr=sr)
    return out


def _errors(clips, method, sets=("grid", "librivox", "phrase")):
    return np.array([syllable_nuclei(c["x"], c["sr"], method=method).size / c["syllables"] - 1
                     for c in clips.values() if c["set"] in sets])


def test_real_speech_count_error(clips):
    e = _errors(clips, "twoband")
    assert e.size == 36
    assert np.mean(np.abs(e)) <= 0.11
    assert abs(np.mean(e)) <= 0.09
    # no clip off by more than 40% (the worst measured: 7 of 11 on a sonnet line, 36%)
    assert np.max(np.abs(e)) <= 0.4


def test_grid_speakers(clips):
    # the five GRID speakers (6-7 syllables each): the earlier counter lost a syllable on
    # four of them (15% low); the two-band counter is within one syllable on every one
    for c in clips.values():
        if c["set"] == "grid":
            n = syllable_nuclei(c["x"], c["sr"]).size
            assert abs(n - c["syllables"]) <= 1, c["id"]
    assert np.mean(np.abs(_errors(clips, "twoband", ("grid",)))) < np.mean(np.abs(_errors(clips, "adaptive",
                                                                                          ("grid",))))


def test_one_syllable_is_counted_and_stated_low(clips):
    c = clips["cards_004_five"]
    (u,) = utterances_from_audio(c["x"], c["sr"])
    assert u.syllables == 1
    assert "only 1 syllable" in u.low_confidence


def test_clean_clips_are_confident(clips):
    # every real clip of 3 syllables or more is clean, read speech: no reason for doubt
    for c in clips.values():
        if c["set"] != "word" and c["syllables"] >= 3:
            utts = utterances_from_audio(c["x"], c["sr"])
            assert all(u.confident for u in utts), (c["id"], [u.low_confidence for u in utts])


def test_clipping_noise_and_steady_sounds_are_stated(clips):
    g = clips["grid_bbaf2n"]
    x, sr = g["x"], g["sr"]
    c = 0.05 * np.abs(x).max()
    (u,) = utterances_from_audio(np.clip(x, -c, c) / c * 0.99, sr)
    assert "clipped" in u.low_confidence
    # white noise 10 dB below the speech's active level (the benchmark's variant): stated; at 20 dB not
    from tools.bench_rate import variant

    for snr, stated in ((10, True), (20, False)):
        noisy, _ = variant(x, sr, f"white_{snr}", seed=1, pool=None)
        why = S.analyse_audio(noisy, sr).check.reasons()
        assert (len(why) == 1 and why[0].startswith("noisy: speech about")) if stated else why == ()
    t = np.arange(2 * sr) / sr
    why = S.analyse_audio(0.3 * np.sin(2 * np.pi * 440 * t), sr).check.reasons()
    assert why and why[0].startswith("a steady sound")
    assert S.analyse_audio(np.zeros(sr), sr).check.reasons() == ()  # silence: nothing to doubt, nothing found


def test_band_limited_audio(clips):
    from scipy.signal import resample_poly

    g = clips["grid_lbax4n"]
    for x, sr in ((resample_poly(g["x"], 1, 2), 8000), (resample_poly(resample_poly(g["x"], 1, 2), 2, 1), 16000)):
        a = S.analyse_audio(x, sr)
        assert a.check.narrowband
        assert "band-limited" in a.check.notes()[0]
        assert abs(syllable_nuclei(x, sr).size - g["syllables"]) <= 1
    assert not S.analyse_audio(g["x"], g["sr"]).check.narrowband


def test_a_silent_channel_is_left_out(clips):
    g = clips["grid_brbk7n"]
    stereo = np.stack([np.zeros_like(g["x"]), g["x"]], axis=1)
    x, silent, n = S.mono(stereo)
    assert (silent, n) == (1, 2)
    np.testing.assert_array_equal(x, g["x"])
    a = S.analyse_audio(stereo, g["sr"])
    assert a.check.silent_channels == 1 and "channels silent" in a.check.notes()[0]
    assert syllable_nuclei(stereo, g["sr"]).size == syllable_nuclei(g["x"], g["sr"]).size
    # two live channels are averaged
    x, silent, _ = S.mono(np.stack([g["x"], 0.5 * g["x"]]))
    assert silent == 0
    np.testing.assert_allclose(x, 0.75 * g["x"])


def test_utterance_reasons():
    assert S.utterance_reasons([0.2, 0.45, 0.7, 0.95]) == ()
    assert S.utterance_reasons([]) == ("only 0 syllables: a rate needs at least 3",)
    assert "outside speech" in S.utterance_reasons([0.0, 2.0, 4.0])[0]  # 0.5 syllables/s
