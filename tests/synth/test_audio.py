"""Tests of the speech track (lipcal/synth/audio.py)."""

import wave

import numpy as np
import pytest

from lipcal.errors import LipcalError, ParameterError
from lipcal.synth import animate
from lipcal.synth import audio as synth_audio
from lipcal.synth.audio import speak_syllable, speech_available, synthesize_speech, write_wav

needs_espeak = pytest.mark.skipif(not speech_available(), reason="espeak-ng is not installed")


@pytest.fixture(scope="module")
def anim():
    return animate("八百标兵，奔北坡", rate=190)


@pytest.fixture(scope="module")
def speech(anim):
    if not speech_available():
        pytest.skip("espeak-ng is not installed")
    return synthesize_speech(anim, sr=16000)


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else 0.0


@needs_espeak
def test_track_length_and_level(anim, speech):
    x, sr = speech
    assert sr == 16000 and x.dtype == np.float32
    assert x.size == round(anim.duration * sr)
    assert np.abs(x).max() == pytest.approx(0.8, abs=1e-6)
    assert np.all(np.isfinite(x))


@needs_espeak
def test_speech_sits_on_the_syllables(anim, speech):
    x, sr = speech
    syl = anim.syllables
    # lead-in and lead-out are silent (nothing is placed outside the syllables)
    assert np.abs(x[: int(syl[0].start * sr) - 1]).max() == 0.0
    assert np.abs(x[int(np.ceil(syl[-1].end * sr)) + 1:]).max() == 0.0
    # every syllable is voiced: its RMS is well above the silence (0) and a real fraction of the loudest
    levels = [_rms(x[int(s.start * sr):int(s.end * sr)]) for s in syl]
    assert min(levels) > 0.05 * max(levels)
    # the comma's pause between the 4th and 5th syllables is silent
    gap = x[int(np.ceil(syl[3].end * sr)) + 1:int(syl[4].start * sr) - 1]
    assert gap.size > 0.2 * sr and np.abs(gap).max() == 0.0


@needs_espeak
def test_syllable_from_espeak():
    x, sr = speak_syllable("ba1")
    assert sr > 8000 and 0.05 < x.size / sr < 1.0
    # trimmed to the sound: it starts and ends at the -40 dB threshold
    peak = np.abs(x).max()
    assert abs(x[0]) > 0.01 * peak and abs(x[-1]) > 0.01 * peak


def test_missing_espeak_is_a_clear_error(anim, monkeypatch):
    monkeypatch.setattr(synth_audio.shutil, "which", lambda name: None)
    synth_audio._speak_cached.cache_clear()
    with pytest.raises(LipcalError, match="espeak-ng is not installed"):
        synthesize_speech(anim)
    assert speech_available() is False


def test_bad_inputs(anim):
    with pytest.raises(ParameterError, match="sr"):
        synthesize_speech(anim, sr=100)
    with pytest.raises(ParameterError, match="pinyin"):
        speak_syllable("八")


def test_write_wav_roundtrip(tmp_path, rng):
    x = (0.5 * rng.standard_normal(3200)).clip(-1, 1).astype(np.float32)
    write_wav(x, 16000, tmp_path / "a.wav")
    with wave.open(str(tmp_path / "a.wav")) as w:
        assert (w.getframerate(), w.getnchannels(), w.getsampwidth(), w.getnframes()) == (16000, 1, 2, 3200)
        y = np.frombuffer(w.readframes(3200), "<i2") / 32767.0
    np.testing.assert_allclose(y, x, atol=1.0 / 32767)            # 16-bit quantisation
    with pytest.raises(ParameterError):
        write_wav(np.array([np.nan]), 16000, tmp_path / "b.wav")


@needs_espeak
def test_reproducible(anim, speech):
    synth_audio._speak_cached.cache_clear()
    x, _ = synthesize_speech(anim, sr=16000)
    np.testing.assert_array_equal(x, speech[0])
