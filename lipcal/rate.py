r"""Utterances and speech rate, from the audio or from a transcript.

Speech rate here is the paper's: syllables per minute of one utterance, timed
from the onset of its first syllable to the end of its last, short pauses
inside it included (one Mandarin character is one syllable). An utterance ends
at a silence of ``min_pause`` seconds or more (0.8 s by default).

Syllables are counted as syllable nuclei, per utterance, by one of three
counters (``method=``), each measured on real English speech and on espeak-ng
Mandarin at four speeds (``tools/bench_rate.py``, ``docs/quality.md``):

``"twoband"`` (default)
    Peaks of the 1-3 kHz and 0.3-1 kHz band envelopes that are voiced or
    sonorant (:mod:`lipcal.syllables`): about 9% mean count error per clip on
    real English read speech; on espeak-ng Mandarin 0.3% low up to 460
    syllables/min (one syllable of 12 sentences) and 4% low at 620.
``"adaptive"``
    A sub-band correlation envelope (Wang & Narayanan 2007) with a rate-adapted
    window, voiced-stretch fill and merge: exact on espeak-ng below 250
    syllables/min, but it merges the coarticulated syllables of real speech
    (about 18% error, 11% low).
``"dejong"``
    The plain counter of de Jong & Wempe (2009, *Behavior Research Methods* 41,
    385-390): peaks of the broadband intensity that rise ``min_dip_db`` above
    the dip before them, in voiced frames (praat-parselmouth).

An audio-counted utterance carries ``low_confidence``, the reasons not to trust
its count (clipping, noise, a steady sound, fewer than three syllables, a rate
outside speech), and the report the recording's :class:`~lipcal.syllables.AudioCheck`.
A count given by the user (``syllables=``, any language) replaces the audio's.

With a transcript (characters or pinyin), the syllables are counted from the
text, punctuation splits it into utterances, and the text's utterances are
aligned to the audio's (several sentences spoken without a pause become one
utterance); both counts are kept.

Examples
--------
>>> import numpy as np
>>> from lipcal.rate import text_syllables, utterances_from_audio
>>> [(u.text, u.syllables) for u in text_syllables("八百标兵奔北坡，炮兵并排北边跑。")]
[('八百标兵奔北坡', 7), ('炮兵并排北边跑', 7)]
>>> [u.syllables for u in text_syllables("ba1 bai3 biao1bing1, ni hao")]
[4, 2]
>>> sr = 16000                    # three 120 ms "vowels" (voiced, 150 Hz) every 250 ms
>>> t = np.arange(int(1.5 * sr)) / sr
>>> env = sum(np.exp(-0.5 * ((t - c) / 0.03) ** 2) for c in (0.4, 0.65, 0.9))
>>> x = 0.3 * env * np.sign(np.sin(2 * np.pi * 150 * t))
>>> [u.syllables for u in utterances_from_audio(x, sr)]
[3]
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .errors import NoAudioError, NotEnoughDataError, ParameterError, TextError
from .syllables import analyse_audio, low_confidence, mono

__all__ = [
    "DEFAULT_MIN_PAUSE",
    "METHODS",
    "pauses",
    "Utterance",
    "TextUtterance",
    "RateReport",
    "syllable_nuclei",
    "utterances_from_audio",
    "text_syllables",
    "align_utterances",
    "measure_rate",
]

DEFAULT_MIN_PAUSE = 0.8
"""A silence this long (s) or longer ends an utterance."""

METHODS = ("twoband", "adaptive", "dejong")
"""The syllable counters, the default first."""

_STEP = 0.005  # analysis time step (s)
_PAD_S = 0.1  # silence added before and after a recording for the analysis (s)
_N_BANDS = 19  # sub-bands of the adaptive counter's envelope (240-4000 Hz)
_TOP_BANDS = 12  # strongest bands correlated per frame
_SILENCE_DB = 25.0  # silence = more than this below the 99th percentile (de Jong & Wempe)
_NO_SPEECH_DB = 30.0  # a 99th-percentile intensity below this (dB re 2e-5, full scale ~94) is silence
_EDGE_DB = 40.0  # a syllable edge is followed down to this far below the 99th percentile (dB)
_EDGE_S = 0.15  # ... for at most this long (s)
_MAX_TEXT_MISMATCH = 0.35  # a transcript whose syllables differ more than this from the audio's is refused
_MIN_VOICED_S = 0.015  # shortest voiced stretch that gets a nucleus of its own (s)
_MERGE_FRAC = 0.5  # nuclei closer than this fraction of the median spacing merge
_SMOOTH_FRAC = 0.12  # second-pass Gaussian smoothing (sd), as a fraction of the median spacing


# ------------------------------------------------------------------ results
@dataclass(frozen=True)
class Utterance:
    """One utterance and its rate.

    Attributes
    ----------
    start, end : float
        Onset of the first syllable and end of the last (s).
    syllables : int
        Number of syllables.
    rate : float
        Syllables per minute, ``60 * syllables / (end - start)``; for
        ``source="given"`` the rate that was given.
    source : str
        ``"audio"`` (counted nuclei), ``"transcript"`` (counted in the text,
        timed by the audio) or ``"given"`` (the rate or the syllable count given
        by the user).
    text : str
        The transcript of the utterance (``""`` when there is none).
    group : str
        The rate group it was given to (an utterances file's ``group`` column; ``""``:
        grouped by rate, :mod:`lipcal.fit.grouping`).
    nuclei : tuple of float
        Times (s) of the syllable nuclei the audio found in it (audio utterances).
    low_confidence : str
        Why its rate is not to be trusted, ``"; "``-joined (``""``: no reason
        known), e.g. ``"audio clipped (2.1% of samples at full scale)"``.
    """

    start: float
    end: float
    syllables: int
    rate: float
    source: str
    text: str = ""
    group: str = ""
    nuclei: tuple = ()
    low_confidence: str = ""

    @property
    def duration(self):
        """``end - start`` (s)."""
        return self.end - self.start

    @property
    def confident(self):
        """No reason known not to trust the rate (``low_confidence`` is empty)."""
        return not self.low_confidence

    def to_dict(self):
        """``{"start", "end", "syllables", "rate", "source"}``, and ``"text"``, ``"low_confidence"`` when set."""
        d = {"start": round(self.start, 4), "end": round(self.end, 4),
             "syllables": int(self.syllables), "rate": round(self.rate, 2), "source": self.source}
        if self.text:
            d["text"] = self.text
        if self.group:
            d["group"] = self.group
        if self.low_confidence:
            d["low_confidence"] = self.low_confidence
        return d


@dataclass(frozen=True)
class TextUtterance:
    """One stretch of a transcript between punctuation: its text and syllable count."""

    text: str
    syllables: int


@dataclass(frozen=True)
class RateReport:
    """What :func:`measure_rate` found.

    Attributes
    ----------
    utterances : tuple of Utterance
        The answer: from the transcript when one was given (aligned to the
        audio), from given rates when given, else from the audio.
    audio_utterances : tuple of Utterance
        What the audio alone gives (empty when the file has no audio).
    text_utterances : tuple of TextUtterance
        The transcript's utterances before alignment (empty without one).
    min_pause : float
        The pause (s) that ended an utterance.
    timing : str
        Where the utterance times came from: ``"audio"``, ``"boundaries"``
        (given), ``"duration split"`` (the file's duration split evenly, or in
        proportion to the text's syllables).
    audio_check : AudioCheck or None
        What the recording says about the trust in its count
        (:class:`lipcal.syllables.AudioCheck`); ``None`` without audio.
    method : str
        The syllable counter of ``audio_utterances``.
    """

    utterances: tuple
    audio_utterances: tuple
    text_utterances: tuple
    min_pause: float
    timing: str
    audio_check: object = None
    method: str = METHODS[0]

    @property
    def low_confidence(self):
        """``(index, reason)`` of each utterance whose rate is not to be trusted."""
        return tuple((i, u.low_confidence) for i, u in enumerate(self.utterances) if u.low_confidence)

    def to_dict(self):
        return {
            "utterances": [u.to_dict() for u in self.utterances],
            "audio_utterances": [dict(u.to_dict(), nuclei=[round(v, 3) for v in u.nuclei])
                                 for u in self.audio_utterances],
            "text_utterances": [{"text": u.text, "syllables": u.syllables} for u in self.text_utterances],
            "min_pause": self.min_pause,
            "timing": self.timing,
            "method": self.method,
            "audio_check": None if self.audio_check is None else self.audio_check.to_dict(),
        }


# ----------------------------------------------------------- validation
def _samples(samples, sr, *, channels=False):
    x = np.asarray(samples, dtype=float)
    silent, n_ch = 0, 1
    if x.ndim == 2:  # (n, channels) or (channels, n): mix to mono, silent channels left out
        if not np.all(np.isfinite(x)):
            raise ParameterError("audio samples contain NaN or infinity; pass finite samples")
        x, silent, n_ch = mono(x)
    if x.ndim != 1:
        raise ParameterError(f"audio samples must be a 1-D array (or 2-D with channels), got shape {x.shape}")
    if not isinstance(sr, (int, float, np.integer, np.floating)) or not 1000 <= sr <= 384000:
        raise ParameterError(f"sr must be a sample rate in [1000, 384000] Hz, got {sr!r}")
    if not np.all(np.isfinite(x)):
        raise ParameterError("audio samples contain NaN or infinity; pass finite samples")
    if x.size < 0.2 * sr:
        raise NotEnoughDataError(f"audio is {x.size / sr:.3f} s long; at least 0.2 s is needed to find syllables",
                                 found=int(x.size), needed=int(0.2 * sr))
    return (x, float(sr), silent, n_ch) if channels else (x, float(sr))


def _min_pause(min_pause):
    if not isinstance(min_pause, (int, float, np.integer, np.floating)) or not (
            np.isfinite(min_pause) and 0.05 <= min_pause <= 30):
        raise ParameterError(f"min_pause must be a number of seconds in [0.05, 30], got {min_pause!r}")
    return float(min_pause)


# ------------------------------------------------------------ audio analysis
def _intensity(snd, minimum_pitch):
    inten = snd.to_intensity(minimum_pitch=float(minimum_pitch), time_step=_STEP, subtract_mean=True)
    return inten.xs(), inten.values[0]


def _voicing(snd):
    pitch = snd.to_pitch_ac(time_step=_STEP, pitch_floor=75.0, pitch_ceiling=600.0)
    return pitch.xs(), pitch.selected_array["frequency"] > 0


def _voiced_at(times, vt, voiced):
    if vt.size == 0:
        return np.zeros(times.shape, bool)
    idx = np.clip(np.searchsorted(vt, times), 0, vt.size - 1)
    left = np.clip(idx - 1, 0, vt.size - 1)
    nearest = np.where(np.abs(vt[left] - times) < np.abs(vt[idx] - times), left, idx)
    return voiced[nearest] & (np.abs(vt[nearest] - times) <= _STEP)


def _dip_peaks(I, cand, min_dip):
    """de Jong & Wempe's dip test: a peak counts if it rises ``min_dip`` dB above the dip before it."""
    keep = []
    for p in cand:
        if not keep:
            keep.append(p)
            continue
        q = keep[-1]
        if I[p] - I[q:p + 1].min() > min_dip:
            keep.append(p)
        elif I[p] > I[q]:
            keep[-1] = p
    return keep


def _subband_envelope(x, sr):
    """Sub-band correlation envelope (dB) on a 5 ms grid, after Wang & Narayanan (2007).

    The power spectrum (20 ms windows) is summed into ``_N_BANDS`` bands between
    240 and 4000 Hz; in each frame the mean pairwise product of the ``_TOP_BANDS``
    strongest bands is taken (its square root, in dB). A vowel raises many bands at
    once and a consonant few, so the dips between syllables are deeper than in the
    broadband intensity, most of all at nasals and laterals.
    """
    from scipy.signal import stft

    nper = int(round(0.02 * sr))
    hop = int(round(_STEP * sr))
    f, t, Z = stft(x, fs=sr, nperseg=nper, noverlap=nper - hop)
    P = np.abs(Z) ** 2
    edges = np.linspace(240.0, min(4000.0, sr / 2), _N_BANDS + 1)
    bands = np.array([P[(f >= lo) & (f < hi)].sum(axis=0) for lo, hi in zip(edges[:-1], edges[1:])])
    m = _TOP_BANDS
    top = np.sort(bands, axis=0)[-m:]
    pair = (top.sum(axis=0) ** 2 - (top ** 2).sum(axis=0)) / (m * (m - 1))
    return t, 5.0 * np.log10(np.maximum(pair, 1e-30))


def _pick(tt, env, v, thr, *, min_dip, fill, merge):
    """Nuclei (frame indices) on one envelope: dip test, voicing, voiced-stretch fill, rate-adapted merge."""
    from scipy.signal import find_peaks

    cand = [p for p in find_peaks(env)[0] if env[p] > thr]
    keep = [p for p in _dip_peaks(env, cand, min_dip) if v[p]]
    if fill:
        edges = np.diff(np.r_[0, v.astype(np.int8), 0])
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            if (b - a) * _STEP < _MIN_VOICED_S or any(a <= p < b for p in keep):
                continue
            p = a + int(np.argmax(env[a:b]))
            if env[p] > thr:
                keep.append(p)
        keep.sort()
    if merge and len(keep) > 2:
        spacing = np.median(np.diff(tt[keep]))
        out = [keep[0]]
        for p in keep[1:]:
            if tt[p] - tt[out[-1]] < _MERGE_FRAC * spacing:
                if env[p] > env[out[-1]]:
                    out[-1] = p
            else:
                out.append(p)
        keep = out
    return tt[keep]


def _spans(snd, *, min_pause):
    """Sounding stretches separated by silences of at least ``min_pause``: [(t0, t1)], and the threshold."""
    tt, I = _intensity(snd, 50.0)
    if tt.size == 0:
        return [], 0.0
    top = float(np.quantile(I, 0.99))
    if top < _NO_SPEECH_DB:
        return [], top
    thr = top - _SILENCE_DB
    loud = np.flatnonzero(I > thr)
    if loud.size == 0:
        return [], thr
    gaps = np.flatnonzero(np.diff(tt[loud]) >= min_pause)
    starts = np.r_[loud[0], loud[gaps + 1]]
    ends = np.r_[loud[gaps], loud[-1]]
    return [(float(tt[a]) - _STEP / 2, float(tt[b]) + _STEP / 2) for a, b in zip(starts, ends)], thr


def _frame_energy(x, sr):
    """Energy (dB) in 10 ms windows on the 5 ms grid: sharp enough to time an utterance's edges."""
    win = int(round(0.01 * sr))
    hop = int(round(_STEP * sr))
    c = np.r_[0.0, np.cumsum(x * x)]
    starts = np.arange(0, x.size - win + 1, hop)
    e = (c[starts + win] - c[starts]) / win
    return (starts + win / 2) / sr, 10.0 * np.log10(np.maximum(e, 1e-20))


def _sounding_bounds(tt, I, thr, first, last):
    """Onset of the sound holding the first nucleus and end of the one holding the last.

    The sound is where the intensity exceeds the silence threshold; from there it
    is followed on, for at most ``_EDGE_S``, while it stays within ``_EDGE_DB`` of
    the loudest frames, so that a soft initial or final fricative (zh, s, x, f:
    20-35 dB below the vowels) is included.
    """
    i = int(np.searchsorted(tt, first))
    while i > 0 and I[i - 1] > thr:
        i -= 1
    j = min(int(np.searchsorted(tt, last)), tt.size - 1)
    while j < tt.size - 1 and I[j + 1] > thr:
        j += 1
    soft = thr + _SILENCE_DB - _EDGE_DB
    k = int(round(_EDGE_S / _STEP))
    i0, j0 = i, j
    while i > 0 and i0 - i < k and I[i - 1] > soft:
        i -= 1
    while j < tt.size - 1 and j - j0 < k and I[j + 1] > soft:
        j += 1
    return float(tt[i]) - _STEP / 2, float(tt[j]) + _STEP / 2


def _analyse(x, sr, *, min_pause, method, min_dip, silent_channels=0, channels=1):
    """``([(nuclei, (start, end))] per utterance, AudioCheck)``."""
    import parselmouth
    from scipy.ndimage import gaussian_filter1d

    two = analyse_audio(x, sr, silent_channels=silent_channels, channels=channels)
    pad = int(round(_PAD_S * sr))  # silence around the signal, so that analysis windows cover its edges
    x = np.concatenate([np.zeros(pad), x, np.zeros(pad)])
    snd = parselmouth.Sound(x, sampling_frequency=sr, start_time=-pad / sr)
    spans, _ = _spans(snd, min_pause=min_pause)
    if not spans:
        return [], two.check
    if method != "twoband":
        vt, voiced = _voicing(snd)
        ti, I = _intensity(snd, 50.0)  # de Jong & Wempe's intensity: the plain counter
        thr_i = float(np.quantile(I, 0.99)) - _SILENCE_DB
        if method == "adaptive":
            te, env = _subband_envelope(x, sr)
            te = te - pad / sr
            thr_e = float(np.quantile(env, 0.99)) - _SILENCE_DB
        else:
            te, env, thr_e = ti, I, thr_i
        ve = _voiced_at(te, vt, voiced)
    tf, F = _frame_energy(x, sr)  # sharp (10 ms) energy for the utterances' edges
    tf = tf - pad / sr
    thr_f = float(np.quantile(F, 0.99)) - _SILENCE_DB
    dur = (x.size - 2 * pad) / sr
    out = []
    for t0, t1 in spans:
        if method == "twoband":
            nuclei = two.nuclei(t0, t1)
        else:
            sel = np.flatnonzero((te >= t0 - 0.1) & (te <= t1 + 0.1))
            if sel.size < 3:
                continue
            tt, e, v = te[sel], env[sel], ve[sel]
            if method == "adaptive":
                nuclei = _pick(tt, gaussian_filter1d(e, 2.0), v, thr_e, min_dip=min_dip, fill=True, merge=True)
                if nuclei.size >= 3:  # second pass: smoothing adapted to the utterance's syllable spacing
                    sigma = max(1.0, _SMOOTH_FRAC * float(np.median(np.diff(nuclei))) / _STEP)
                    nuclei = _pick(tt, gaussian_filter1d(e, sigma), v, thr_e, min_dip=min_dip, fill=True,
                                   merge=True)
            else:
                nuclei = _pick(tt, e, v, thr_e, min_dip=min_dip, fill=False, merge=False)
        nuclei = nuclei[(nuclei >= t0) & (nuclei <= t1)]
        if nuclei.size:
            a, b = _sounding_bounds(tf, F, thr_f, nuclei[0], nuclei[-1])
            out.append((np.clip(nuclei, 0.0, dur), (max(a, 0.0), min(b, dur))))
    return out, two.check


def _method(method):
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(repr(m) for m in METHODS)}, got {method!r}")
    return method


def _utterances(found, check):
    out = []
    for nuclei, (start, end) in found:
        out.append(Utterance(start=start, end=end, syllables=int(nuclei.size),
                             rate=60.0 * nuclei.size / (end - start), source="audio",
                             nuclei=tuple(float(v) for v in nuclei), low_confidence=low_confidence(nuclei, check)))
    return tuple(out)


def syllable_nuclei(samples, sr, *, method="twoband", min_pause=DEFAULT_MIN_PAUSE, min_dip_db=2.0):
    """Times of the syllable nuclei (s) in a recording.

    Parameters
    ----------
    samples : array_like, shape (n,)
        Mono audio (a 2-D array is mixed down), any scale.
    sr : float
        Sample rate (Hz).
    method : {"twoband", "adaptive", "dejong"}
        ``"twoband"`` (default): the two-band sonorant-peak counter
        (:mod:`lipcal.syllables`); ``"adaptive"`` and ``"dejong"``, for
        comparison (see the module).
    min_pause : float
        Silence (s) that separates utterances; nuclei are searched per utterance.
    min_dip_db : float
        Dip (dB) a peak must rise above the valley before it (``"adaptive"`` and
        ``"dejong"`` only).

    Returns
    -------
    ndarray
        Nucleus times (s), increasing.

    Examples
    --------
    >>> import numpy as np
    >>> sr = 16000
    >>> t = np.arange(sr) / sr
    >>> voice = np.sign(np.sin(2 * np.pi * 140 * t))       # a buzz rich in harmonics
    >>> x = voice * (np.exp(-0.5 * ((t - 0.3) / 0.04) ** 2) + np.exp(-0.5 * ((t - 0.6) / 0.04) ** 2))
    >>> np.round(syllable_nuclei(x, sr), 2)
    array([0.3, 0.6])
    """
    x, sr = _samples(samples, sr)
    found, _ = _analyse(x, sr, min_pause=_min_pause(min_pause), method=_method(method),
                        min_dip=float(min_dip_db))
    return np.concatenate([n for n, _ in found]) if found else np.zeros(0)


def pauses(samples, sr, *, min_pause=DEFAULT_MIN_PAUSE):
    """The silences of at least ``min_pause`` seconds between a recording's sounding stretches.

    Silence as :func:`utterances_from_audio` has it (more than 25 dB below the 99th percentile
    of the intensity); the stretches before the first sound and after the last are not pauses.

    Parameters
    ----------
    samples : array_like, shape (n,) or (n, channels)
    sr : float
    min_pause : float

    Returns
    -------
    list of (float, float)
        Start and end (s) of each pause, in time order; empty without speech.

    Examples
    --------
    >>> import numpy as np
    >>> sr = 16000
    >>> t = np.arange(3 * sr) / sr
    >>> x = np.sin(2 * np.pi * 140 * t) * ((t > 0.2) & (t < 0.9) | (t > 2.1) & (t < 2.6))
    >>> [(round(a, 1), round(b, 1)) for a, b in pauses(x, sr)]
    [(0.9, 2.1)]
    """
    import parselmouth

    x, sr, _, _ = _samples(samples, sr, channels=True)
    spans, _ = _spans(parselmouth.Sound(x, sampling_frequency=sr), min_pause=_min_pause(min_pause))
    return [(a[1], b[0]) for a, b in zip(spans, spans[1:])]


def utterances_from_audio(samples, sr, *, min_pause=DEFAULT_MIN_PAUSE, method="twoband", min_dip_db=2.0):
    """Split a recording into utterances at pauses and measure each one's rate.

    Parameters
    ----------
    samples : array_like, shape (n,) or (n, channels)
        Audio; channels are mixed, silent ones left out.
    sr : float
        Sample rate (Hz).
    min_pause : float
        A silence at least this long (s) ends an utterance (default 0.8).
    method : {"twoband", "adaptive", "dejong"}
        Syllable counter, see :func:`syllable_nuclei`.
    min_dip_db : float
        Intensity dip (dB) between two nuclei (``"adaptive"``, ``"dejong"``).

    Returns
    -------
    tuple of Utterance
        With ``source="audio"``, their nuclei and ``low_confidence`` reasons;
        empty when the recording holds no speech. Silence is what lies more than
        25 dB below the 99th percentile of the intensity (de Jong & Wempe's
        threshold).

    Examples
    --------
    >>> import numpy as np
    >>> sr = 16000
    >>> t = np.arange(3 * sr) / sr
    >>> centres = (0.3, 0.55, 0.8, 2.2, 2.45)           # two utterances, 1.2 s apart
    >>> x = np.sign(np.sin(2 * np.pi * 140 * t)) * sum(np.exp(-0.5 * ((t - c) / 0.04) ** 2) for c in centres)
    >>> [(u.syllables, round(u.start, 1), round(u.end, 1)) for u in utterances_from_audio(x, sr)]
    [(3, 0.2, 0.9), (2, 2.1, 2.6)]
    """
    x, sr, silent, n_ch = _samples(samples, sr, channels=True)
    found, check = _analyse(x, sr, min_pause=_min_pause(min_pause), method=_method(method),
                            min_dip=float(min_dip_db), silent_channels=silent, channels=n_ch)
    return _utterances(found, check)


# ------------------------------------------------------------------ text
_HAN = r"\u3400-\u4dbf\u4e00-\u9fff\uf900-\ufaff"
_SPLIT = re.compile(r"[。！？；，、：,.!?;:\n\r…—“”\"「」『』（）()《》]+")
_LATIN = re.compile(r"[a-zA-ZüÜāáǎàēéěèīíǐìōóǒòūúǔùǖǘǚǜńňǹḿêÊ:]+[0-5]?")


@lru_cache(maxsize=1)
def _pinyin_syllables():
    from pypinyin.contrib.tone_convert import to_normal
    from pypinyin.pinyin_dict import pinyin_dict

    out = set()
    for readings in pinyin_dict.values():
        for r in readings.split(","):
            out.add(to_normal(r).replace("ü", "v"))
    out.update({"r", "ng", "m", "n", "hm", "hng"})
    return frozenset(out)


def _split_pinyin(word):
    """Split toneless pinyin without separators into syllables (fewest syllables), or None."""
    valid = _pinyin_syllables()
    n = len(word)
    best = [None] * (n + 1)
    best[n] = []
    for i in range(n - 1, -1, -1):
        for j in range(min(n, i + 6), i, -1):
            if word[i:j] in valid and best[j] is not None:
                cand = [word[i:j]] + best[j]
                if best[i] is None or len(cand) < len(best[i]):
                    best[i] = cand
    return best[0]


def _count_piece(piece):
    from pypinyin.contrib.tone_convert import to_normal

    n = 0
    rest = piece
    n += len(re.findall(f"[{_HAN}]", rest))
    rest = re.sub(f"[{_HAN}]", " ", rest)
    for token in re.split(r"[\s'’\-]+", rest):
        if not token:
            continue
        for word in re.findall(r"[^0-9]+|[0-9]+", token):
            if word.isdigit():
                if len(word) == 1 and word in "012345" and n:
                    continue  # a tone digit
                raise TextError(f"cannot count syllables of the number {word!r}; write numbers in characters "
                                "(e.g. 二零零九) or pinyin")
            if not _LATIN.fullmatch(word):
                raise TextError(f"cannot count syllables of {word!r}: give Chinese characters or pinyin")
            plain = to_normal(word.lower()).replace("ü", "v").replace("u:", "v")
            parts = _split_pinyin(plain)
            if parts is None:
                raise TextError(f"{word!r} is not pinyin: give Chinese characters or pinyin syllables "
                                "(e.g. 'ba1 bai3')")
            n += len(parts)
    return n


def text_syllables(text):
    """Split a transcript at punctuation and count each part's syllables.

    One Chinese character is one syllable; pinyin may carry tone digits or tone
    marks and may be written with or without spaces (``"ba1bai3"``,
    ``"bābǎi"``, ``"ba bai"``). Punctuation (。，！？；：、 and their ASCII forms,
    line breaks) splits utterances.

    Parameters
    ----------
    text : str
        Characters, pinyin, or both.

    Returns
    -------
    tuple of TextUtterance

    Raises
    ------
    TextError
        Empty text, or a word that is neither characters nor pinyin.

    Examples
    --------
    >>> [(u.text, u.syllables) for u in text_syllables("中国科大。Wo3men2 hao3！")]
    [('中国科大', 4), ('Wo3men2 hao3', 3)]
    """
    if not isinstance(text, str):
        raise TextError(f"text must be a string, got {type(text).__name__}")
    out = []
    for piece in _SPLIT.split(text):
        piece = piece.strip()
        if not piece:
            continue
        n = _count_piece(piece)
        if n:
            out.append(TextUtterance(text=piece, syllables=n))
    if not out:
        raise TextError("the transcript holds no syllables; give Chinese characters or pinyin")
    return tuple(out)


# ------------------------------------------------------------- alignment
def align_utterances(text_utterances, audio_utterances, *, max_group=6):
    """Pair a transcript's utterances with the audio's, in order.

    A monotone alignment (dynamic programming) in which one audio utterance
    may hold several consecutive text utterances (sentences spoken without a
    long pause) and one text utterance may span several audio utterances (a
    long pause inside a sentence); the cost of a pair is
    ``|log((n_text + 1) / (n_audio + 1))|`` of their syllable counts, plus a
    small cost per merge.

    Parameters
    ----------
    text_utterances : sequence of TextUtterance
    audio_utterances : sequence of Utterance
    max_group : int
        Largest number of utterances merged on either side.

    Returns
    -------
    tuple of Utterance
        One per aligned group: times from the audio, syllables from the text,
        ``source="transcript"``.

    Examples
    --------
    >>> from lipcal.rate import TextUtterance, Utterance
    >>> text = [TextUtterance("八百标兵奔北坡", 7), TextUtterance("炮兵并排北边跑", 7), TextUtterance("中国科大", 4)]
    >>> audio = [Utterance(0.2, 3.1, 13, 269.0, "audio"), Utterance(4.0, 5.1, 4, 218.0, "audio")]
    >>> [(u.syllables, u.text) for u in align_utterances(text, audio)]
    [(14, '八百标兵奔北坡 炮兵并排北边跑'), (4, '中国科大')]
    """
    text_utterances = list(text_utterances)
    audio_utterances = list(audio_utterances)
    if not text_utterances or not audio_utterances:
        raise NotEnoughDataError(
            f"cannot align {len(text_utterances)} text utterance(s) with {len(audio_utterances)} audio "
            "utterance(s); both must be non-empty", found=min(len(text_utterances), len(audio_utterances)),
            needed=1)
    nt, na = len(text_utterances), len(audio_utterances)
    ct = np.r_[0, np.cumsum([u.syllables for u in text_utterances])]
    ca = np.r_[0, np.cumsum([u.syllables for u in audio_utterances])]
    inf = math.inf
    cost = np.full((nt + 1, na + 1), inf)
    back = {}
    cost[0, 0] = 0.0
    for i in range(nt + 1):
        for j in range(na + 1):
            if cost[i, j] == inf:
                continue
            for di in range(1, max_group + 1):
                for dj in range(1, max_group + 1):
                    if (di > 1 and dj > 1) or i + di > nt or j + dj > na:
                        continue
                    st, sa = ct[i + di] - ct[i], ca[j + dj] - ca[j]
                    c = cost[i, j] + abs(math.log((st + 1.0) / (sa + 1.0))) + 0.05 * (di + dj - 2)
                    if c < cost[i + di, j + dj]:
                        cost[i + di, j + dj] = c
                        back[(i + di, j + dj)] = (i, j)
    groups = []
    i, j = nt, na
    while (i, j) != (0, 0):
        pi, pj = back[(i, j)]
        groups.append((pi, i, pj, j))
        i, j = pi, pj
    out = []
    for ti, tj, ai, aj in reversed(groups):
        start, end = audio_utterances[ai].start, audio_utterances[aj - 1].end
        n = int(ct[tj] - ct[ti])
        out.append(Utterance(start=start, end=end, syllables=n, rate=60.0 * n / (end - start),
                             source="transcript",
                             text=" ".join(u.text for u in text_utterances[ti:tj])))
    return tuple(out)


# ----------------------------------------------------------- from a file
def _rates(rates):
    try:
        arr = np.asarray([float(r) for r in rates], dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"rates must be numbers (syllables/min), got {rates!r}") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ParameterError(f"rates must be positive finite syllables/min, one per utterance, got {rates!r}")
    return arr


def _boundaries(boundaries, n, duration):
    b = np.asarray([float(v) for v in boundaries], dtype=float)
    if b.size != n + 1 or not np.all(np.isfinite(b)) or np.any(np.diff(b) <= 0) or b[0] < 0:
        raise ParameterError(f"boundaries must be {n + 1} increasing times >= 0 (s) for {n} utterance(s), "
                             f"got {list(boundaries)!r}")
    if duration is not None and b[-1] > duration + 1e-6:
        raise ParameterError(f"boundary {b[-1]:g} s lies after the end of the file ({duration:.3f} s)")
    return b


def _duration(path, samples, sr):
    if samples is not None:
        return samples.shape[0] / sr
    from .tracking.video import probe

    return float(probe(path).duration)


def _syllables(n):
    if isinstance(n, bool) or not isinstance(n, (int, np.integer, float, np.floating)) or not (
            np.isfinite(n) and n == int(n) and 1 <= n <= 100000):
        raise ParameterError(f"syllables must be a whole number >= 1 (the utterance's syllable count), got {n!r}")
    return int(n)


_HINT = "give the transcript (--text), the syllable count (--syllables N) or the rates (--rates R1,R2,...)"


def measure_rate(path, *, text=None, rates=None, syllables=None, boundaries=None, min_pause=DEFAULT_MIN_PAUSE,
                 method=METHODS[0]):
    """Speech rate per utterance of a video or audio file.

    Parameters
    ----------
    path : str or Path
        A video with an audio track, or an audio file (anything PyAV reads).
    text : str, optional
        Transcript (characters or pinyin). Syllables are then counted from it and
        its utterances aligned to the audio's (:func:`align_utterances`); the
        audio's own count stays in ``audio_utterances``.
    rates : sequence of float, optional
        Rates (syllables/min), one per utterance, for files without usable
        audio. Utterance times then come from ``boundaries`` if given, else from
        the audio's utterances when there are as many, else from the file's
        duration split evenly.
    syllables : int, optional
        The syllable count of the file's one utterance (any language). It is
        timed from the onset of the audio's first utterance to the end of its
        last (pauses inside included), or by two ``boundaries``, or (no audio)
        by the file's duration.
    boundaries : sequence of float, optional
        ``n + 1`` times (s) bounding the ``n`` utterances of ``rates`` (or of
        ``text`` when the file has no audio; two for ``syllables``).
    min_pause : float
        A silence at least this long (s) ends an utterance.
    method : {"twoband", "adaptive", "dejong"}
        Syllable counter for the audio (:func:`syllable_nuclei`).

    Returns
    -------
    RateReport
        Audio-counted utterances carry ``low_confidence`` reasons; a given count
        that the audio's differs from by more than 35% says so there too.

    Raises
    ------
    ParameterError
        More than one of ``text``, ``rates`` and ``syllables``; a bad count.
    NoAudioError
        The file has no audio track and none of ``text``, ``rates`` and
        ``syllables`` is given.
    NotEnoughDataError
        The audio holds no syllables (silence, or a sound without any: the
        message names what the audio check found), and none of ``text``,
        ``rates`` and ``syllables`` is given.
    TextError
        The transcript's syllables differ from the audio's count by more than 35%
        (about three times the counter's error on real speech): it is not the
        transcript of this recording.
    VideoError
        The file is not readable media.

    Notes
    -----
    With a transcript but no audio, the utterances are laid end to end over the
    file's duration in proportion to their syllables (or placed by
    ``boundaries``): the rates are then averages that include any silence before,
    between and after the utterances, and so read low.
    """
    from .tracking.video import read_audio

    min_pause = _min_pause(min_pause)
    method = _method(method)
    given = [k for k, v in (("text", text), ("rates", rates), ("syllables", syllables)) if v is not None]
    if len(given) > 1:
        raise ParameterError(f"give one of text, rates and syllables, not {' and '.join(given)}")
    n_given = None if syllables is None else _syllables(syllables)
    rates_arr = None if rates is None else _rates(rates)
    text_utts = () if text is None else text_syllables(text)
    try:
        samples, sr = read_audio(path, mono=False)
    except NoAudioError:
        if not given:
            raise NoAudioError(
                f"{path}: has no audio track, so the speech rate cannot be measured; give the transcript "
                "(--text) to count syllables from it, the syllable count (--syllables N) or the rate of each "
                "utterance (--rates R1,R2,...)"
            ) from None
        samples, sr = None, None
    audio_utts, check = (), None
    if samples is not None and samples.shape[0] >= 0.2 * sr:
        x, sr, silent, n_ch = _samples(samples, sr, channels=True)
        found, check = _analyse(x, sr, min_pause=min_pause, method=method, min_dip=2.0,
                                silent_channels=silent, channels=n_ch)
        audio_utts = _utterances(found, check)
    duration = _duration(path, samples, sr)

    def report(utts, timing, text_u=()):
        return RateReport(tuple(utts), audio_utts, tuple(text_u), min_pause, timing, audio_check=check,
                          method=method)

    if n_given is not None:
        if boundaries is not None:
            (a, e), timing = _boundaries(boundaries, 1, duration), "boundaries"
        elif audio_utts:
            a, e, timing = audio_utts[0].start, audio_utts[-1].end, "audio"
        else:
            a, e, timing = 0.0, duration, "duration split"
        note = ""
        inside = [u for u in audio_utts if u.end > a and u.start < e]
        n_audio = sum(u.syllables for u in inside)
        if inside and abs(n_given - n_audio) > _MAX_TEXT_MISMATCH * n_audio:
            note = (f"the audio counts about {n_audio} syllables, not {n_given}: is the count that of this "
                    "recording (repetitions included)?")
        return report([Utterance(start=float(a), end=float(e), syllables=n_given,
                                 rate=60.0 * n_given / (float(e) - float(a)), source="given",
                                 low_confidence=note)], timing)

    if rates_arr is not None:
        n = rates_arr.size
        if boundaries is not None:
            b, timing = _boundaries(boundaries, n, duration), "boundaries"
            spans = list(zip(b[:-1], b[1:]))
        elif len(audio_utts) == n:
            spans, timing = [(u.start, u.end) for u in audio_utts], "audio"
        else:
            b, timing = np.linspace(0.0, duration, n + 1), "duration split"
            spans = list(zip(b[:-1], b[1:]))
        utts = tuple(Utterance(start=float(a), end=float(e), syllables=int(round(r * (e - a) / 60.0)),
                               rate=float(r), source="given")
                     for (a, e), r in zip(spans, rates_arr))
        return report(utts, timing, text_utts)

    if text is not None:
        if audio_utts:
            n_text = sum(u.syllables for u in text_utts)
            n_audio = sum(u.syllables for u in audio_utts)
            if abs(n_text - n_audio) > _MAX_TEXT_MISMATCH * n_audio:
                raise TextError(
                    f"the transcript has {n_text} syllables but the audio about {n_audio}: it does not seem to "
                    "be the transcript of this recording; give the whole text that is spoken (repetitions "
                    "included), or leave --text out")
            return report(align_utterances(text_utts, audio_utts), "audio", text_utts)
        counts = np.array([u.syllables for u in text_utts], dtype=float)
        if boundaries is not None:
            b, timing = _boundaries(boundaries, len(text_utts), duration), "boundaries"
        else:
            b, timing = np.r_[0.0, np.cumsum(counts) / counts.sum() * duration], "duration split"
        utts = tuple(Utterance(start=float(b[i]), end=float(b[i + 1]), syllables=u.syllables,
                               rate=60.0 * u.syllables / (b[i + 1] - b[i]), source="transcript", text=u.text)
                     for i, u in enumerate(text_utts))
        return report(utts, timing, text_utts)

    if not audio_utts:
        why = () if check is None else check.reasons()
        if why:
            raise NotEnoughDataError(f"{path}: no syllables found in the audio: {'; '.join(why)}; {_HINT}",
                                     found=0, needed=1)
        raise NotEnoughDataError(
            f"{path}: no speech found in the audio (all of it is within {_SILENCE_DB:g} dB of silence or "
            f"shorter than 0.2 s); {_HINT}", found=0, needed=1)
    return report(audio_utts, "audio")
