"""Mandarin speech for an animation: espeak-ng syllables placed on the syllable timing.

Each syllable's pinyin (tone digit included, e.g. ``bai3``) is spoken by
espeak-ng's ``cmn-latn-pinyin`` voice (the plain ``cmn`` voice would read
Chinese characters as English letter names), its leading and trailing silence
is trimmed (40 dB below the syllable's peak), and it is time-stretched without
changing its pitch (Praat's pitch-synchronous overlap-add, via parselmouth) to
95% of the syllable's duration, then placed at the syllable's onset with 5 ms
fades. Pauses stay silent, so utterance boundaries in the audio match the
animation's. The track is normalised to a peak of 0.8 and is reproducible
(Praat's random numbers are seeded).

espeak-ng is a system program (Debian ``espeak-ng``; ``make deps`` installs it);
without it :func:`synthesize_speech` raises a :class:`~lipcal.errors.LipcalError`
that says so.

Examples
--------
>>> from lipcal.synth.audio import speech_available
>>> isinstance(speech_available(), bool)
True
"""

from __future__ import annotations

import io
import shutil
import subprocess
import wave
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import LipcalError, ParameterError

__all__ = ["VOICE", "speech_available", "speak_syllable", "synthesize_speech", "write_wav"]

VOICE = "cmn-latn-pinyin"
_FILL = 0.95
_FADE_S = 0.005
_PRAAT_SEED = 2009


def _espeak():
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise LipcalError("espeak-ng is not installed; install it (apt-get install espeak-ng, or 'make deps') "
                          "or render without audio")
    return exe


def speech_available():
    """Whether espeak-ng (with its Mandarin pinyin voice) can be run."""
    return shutil.which("espeak-ng") is not None


def _read_wav_bytes(raw):
    # espeak-ng writes a streaming header (unknown length): read the data chunk by hand.
    if raw[:4] != b"RIFF" or raw[8:12] != b"WAVE":
        raise LipcalError("espeak-ng did not return WAV audio; check the espeak-ng installation")
    pos = 12
    sr = 22050
    while pos + 8 <= len(raw):
        cid, size = raw[pos:pos + 4], int.from_bytes(raw[pos + 4:pos + 8], "little")
        if cid == b"fmt ":
            sr = int.from_bytes(raw[pos + 12:pos + 16], "little")
        if cid == b"data":
            data = raw[pos + 8:]
            data = data[: len(data) // 2 * 2]
            return np.frombuffer(data, dtype="<i2").astype(np.float32) / 32768.0, sr
        pos += 8 + size
    raise LipcalError("espeak-ng returned WAV audio without data; check the espeak-ng installation")


@lru_cache(maxsize=512)
def _speak_cached(pinyin, voice):
    exe = _espeak()
    try:
        proc = subprocess.run([exe, "-v", voice, "--stdout", pinyin], capture_output=True, timeout=30, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise LipcalError(f"espeak-ng failed to run ({exc}); check the espeak-ng installation") from None
    if proc.returncode != 0 or not proc.stdout:
        msg = proc.stderr.decode("utf-8", "replace").strip().splitlines()
        raise LipcalError(f"espeak-ng failed on {pinyin!r}: {msg[-1] if msg else 'no output'}; "
                          f"is its {voice} voice installed?")
    x, sr = _read_wav_bytes(proc.stdout)
    return x, sr


def speak_syllable(pinyin, *, voice=VOICE):
    """One syllable from espeak-ng, silence trimmed: ``(samples float32, sample rate)``.

    Parameters
    ----------
    pinyin : str
        Pinyin with tone digit (``"ba1"``, ``"lv4"``; 5 or none for the neutral tone).
    """
    if not isinstance(pinyin, str) or not pinyin.strip() or not pinyin.replace("ü", "v").isascii():
        raise ParameterError(f"pinyin must be a latin syllable with a tone digit (e.g. 'ba1'), got {pinyin!r}")
    x, sr = _speak_cached(pinyin.strip().lower().replace("ü", "v"), voice)
    if x.size == 0 or not np.any(x):
        return np.zeros(0, np.float32), sr
    env = np.abs(x)
    thr = env.max() * 10 ** (-40 / 20)
    idx = np.nonzero(env > thr)[0]
    return x[idx[0]: idx[-1] + 1].copy(), sr


def _stretch(x, sr, duration):
    if x.size < 64:
        return np.zeros(int(round(duration * sr)), np.float32)
    import parselmouth
    from parselmouth.praat import call, run

    factor = float(np.clip(duration / (x.size / sr), 0.25, 4.0))
    snd = parselmouth.Sound(x.astype(np.float64), sampling_frequency=sr)
    # Praat's overlap-add draws random numbers: seed them so that a track is reproducible
    run(f"random_initializeWithSeedUnsafelyButPredictably ({_PRAAT_SEED})")
    try:
        out = call(snd, "Lengthen (overlap-add)", 75.0, 600.0, factor)
    finally:
        run("random_initializeSafelyAndUnpredictably ()")
    y = out.values[0].astype(np.float32)
    n = int(round(duration * sr))
    if y.size >= n:
        return y[:n]
    return np.concatenate([y, np.zeros(n - y.size, np.float32)])


def synthesize_speech(animation, *, sr=16000, voice=VOICE):
    """The speech track of an animation.

    Parameters
    ----------
    animation : lipcal.synth.animation.Animation
        Its ``syllables`` give the pinyin and the timing.
    sr : int
        Output sample rate (Hz).

    Returns
    -------
    samples : ndarray of float32, shape (n,)
        Mono speech in [-1, 1], as long as the animation (``n = duration * sr``).
    sr : int

    Raises
    ------
    LipcalError
        espeak-ng is missing or fails.
    """
    from scipy.signal import resample_poly

    if not isinstance(sr, (int, np.integer)) or not 8000 <= sr <= 48000:
        raise ParameterError(f"sr must be an integer within 8000-48000 Hz, got {sr!r}")
    syllables = getattr(animation, "syllables", ())
    if not syllables:
        raise ParameterError("the animation has no syllables to speak; build it with lipcal.synth.animate")
    n = int(round(animation.duration * sr))
    track = np.zeros(n, np.float32)
    fade = max(1, int(_FADE_S * sr))
    for syl in syllables:
        dur = _FILL * (syl.end - syl.start)
        if dur <= 0:
            continue
        x, sr0 = speak_syllable(syl.pinyin, voice=voice)
        y = _stretch(x, sr0, dur)
        if sr0 != sr:
            from math import gcd

            g = gcd(int(sr), int(sr0))
            y = resample_poly(y, int(sr) // g, int(sr0) // g).astype(np.float32)
        if y.size > 2 * fade:
            ramp = np.linspace(0.0, 1.0, fade, dtype=np.float32)
            y[:fade] *= ramp
            y[-fade:] *= ramp[::-1]
        i0 = int(round(syl.start * sr))
        i1 = min(n, i0 + y.size)
        if i1 > i0:
            track[i0:i1] += y[: i1 - i0]
    peak = float(np.abs(track).max())
    if peak > 0:
        track *= 0.8 / peak
    return track, int(sr)


def write_wav(samples, sr, path):
    """Write mono float samples as 16-bit PCM WAV (stdlib ``wave``), atomically.

    Examples
    --------
    >>> import tempfile, pathlib, wave
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.wav"
    >>> write_wav(np.zeros(1600, np.float32), 16000, p)
    >>> wave.open(str(p)).getnframes()
    1600
    """
    from ..profile import atomic_write_bytes

    x = np.asarray(samples, dtype=np.float64)
    if x.ndim != 1 or not np.all(np.isfinite(x)):
        raise ParameterError("samples must be a 1-D array of finite numbers")
    pcm = (np.clip(x, -1.0, 1.0) * 32767.0).round().astype("<i2").tobytes()
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(sr))
        w.writeframes(pcm)
    atomic_write_bytes(Path(path), buf.getvalue())

