r"""Syllable nuclei in connected speech: the two-band sonorant-peak counter, and checks of the audio.

A syllable nucleus is a vowel: the loudest stretch of a syllable in the bands of
the first three formants. The counter (``method="twoband"`` of
:mod:`lipcal.rate`) finds peaks of two band envelopes, both the power (dB) of a
25 ms Hann window every 5 ms at 16 kHz:

* **A**, 1000-3000 Hz (the second and third formants), where nasals, laterals
  and glides between vowels are weak, so that they leave a dip;
* **B**, 300-1000 Hz (the first formant), which catches back and rounded vowels
  (u, o, the schwa of "the") that are weak in band A.

Per utterance, a first pass finds the peaks of A smoothed by a 10 ms Gaussian
(prominence at least :data:`PROM_A_DB`, within 25 dB of A's 99th percentile);
their median spacing ``P`` sets the second pass's smoothing,
``min(0.16 P, 20 ms)``. The nuclei are the second pass's peaks of A, and the
peaks of B (prominence :data:`PROM_B_DB`) that lie at least ``0.6 P`` from every
peak of A. A peak counts only where the sound is voiced within 10 ms, or
sonorant (its 100-1000 Hz energy exceeds its 4-8 kHz energy by 20 dB: a vowel
whose pitch the tracker lost), and where band A holds no less than 40 dB below
the frame's 100-8000 Hz energy (not a low hum). Band-limited audio (a telephone's
8 kHz, also resampled up) has no 4-8 kHz band to compare with: there the
sonorant test is off.

Measured on 38 real English clips (372 syllables) and espeak-ng Mandarin at four
speeds in ``docs/quality.md`` (``python tools/bench_rate.py``): a mean absolute
count error of about 9% per clip on the real speech (5% low on average), and on
espeak-ng one syllable lost in 12 sentences at 250 and at 460 syllables/min, 4%
at 620.

:class:`AudioCheck` holds what the recording says about the trust to put in a
count: clipping, noise, a steady sound (a tone, hiss), band limits, silent
channels; :func:`low_confidence` turns it and one utterance's nuclei
(:func:`utterance_reasons`) into the reasons for a low confidence.

Examples
--------
>>> import numpy as np
>>> from lipcal.syllables import analyse_audio
>>> sr = 16000                       # four "vowels" (voiced, 140 Hz) every 250 ms
>>> t = np.arange(int(1.6 * sr)) / sr
>>> env = sum(np.exp(-0.5 * ((t - c) / 0.04) ** 2) for c in (0.4, 0.65, 0.9, 1.15))
>>> voice = sum(np.sin(2 * np.pi * 140 * k * t) / k for k in range(1, 30))   # a sawtooth
>>> x = 0.3 * env * voice
>>> a = analyse_audio(x, sr)
>>> np.round(a.nuclei(0.2, 1.4), 2)
array([0.4 , 0.65, 0.9 , 1.15])
>>> a.check.reasons()
()
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["SR", "AudioCheck", "AudioAnalysis", "analyse_audio", "mono", "low_confidence", "utterance_reasons",
           "MIN_SYLLABLES", "PROM_A_DB", "PROM_B_DB"]

SR = 16000
"""Analysis sample rate (Hz); other rates are resampled to it."""

_STEP = 0.005  # frame step (s)
_WIN = 0.025  # STFT window (s)
_PAD_S = 0.1  # silence added before and after the recording (s)
_BAND_A = (1000.0, 3000.0)
_BAND_B = (300.0, 1000.0)
PROM_A_DB = 1.5
"""Least prominence (dB) of a band-A peak; with :data:`PROM_B_DB` the only two values fitted to data
(cross-validated by source: every held-out fold picked the same pair)."""
PROM_B_DB = 3.0
"""Least prominence (dB) of a band-B peak."""
_SIG0 = 0.010  # first-pass Gaussian smoothing sd (s)
_FRAC = 0.16  # second-pass smoothing sd, as a fraction of the median nucleus spacing
_SIG_MAX = 0.020  # ... at most (s)
_GAP_FRAC = 0.6  # a band-B peak counts only this fraction of the spacing away from every band-A peak
_SILENCE_DB = 25.0  # a peak must lie within this of the envelope's 99th percentile (de Jong & Wempe)
_VOICE_TOL = 2  # frames (+-10 ms) within which a peak must be voiced ...
_SONORANT_DB = 20.0  # ... or its 100-1000 Hz energy exceed its 4-8 kHz energy by this
_A_REL_DB = 40.0  # band A within this of the frame's 100-8000 Hz energy
_DEPTH_DB = 6.0  # the level varies less than this over 200 ms (in 9 of 10 stretches): a steady sound
_RANGE_PCT = 90  # ... the percentile of the 200 ms stretches' ranges
_SNR_DB = 22.0  # the minimum-statistics SNR estimate below this: noisy (about 12 dB true SNR)
_SNR_OFFSET_DB = 10.0  # the estimate reads about this much above the true SNR (white noise, measured)
_NARROW_DB = 40.0  # band-limited: 4.5-8 kHz this far below 0.1-4 kHz ...
_NARROW_CLIFF_DB = 15.0  # ... and the mean spectrum falls this much from 3.6-3.9 to 4.3-4.6 kHz
_CLIP_FRAC = 0.005  # more than this share of samples stuck at the extremes: clipped
_SILENT_CHANNEL = 0.01  # a channel below this RMS, relative to the loudest, is silent
MIN_SYLLABLES = 3
"""Fewest nuclei an utterance needs for a rate that is trusted (one syllable has no rate)."""
_RATE_RANGE = (1.0, 15.0)  # syllables/s (from the median nucleus spacing) that speech takes


# ------------------------------------------------------------------ checks
@dataclass(frozen=True)
class AudioCheck:
    """What a recording says about how far its syllable count can be trusted.

    Attributes
    ----------
    clipped : float
        Share of the samples held at the recording's extremes (two or more in a row).
    snr_db : float
        Speech-to-noise ratio (dB), estimated by minimum statistics (the noise is each
        frequency's 5th percentile over time); about ``snr_est - 10`` is the true ratio
        of active speech to white noise.
    level_range_db : float
        Range (dB) of the level over 200 ms stretches of sound, the 90th percentile
        of the stretches: speech varies by 11-33 dB from syllable to syllable (with
        white noise 10 dB below it too), a tone or hiss by about 1.
    narrowband : bool
        Band-limited audio (8 kHz telephone speech, resampled or not): no sonorant test.
    silent_channels : int
        Channels left out as silent (below 1% of the loudest channel's RMS).
    channels : int
        Channels in the input.
    """

    clipped: float
    snr_db: float
    level_range_db: float
    narrowband: bool
    silent_channels: int = 0
    channels: int = 1

    def reasons(self):
        """Why a count from this recording is not to be trusted: a tuple of one-line reasons (empty: none)."""
        why = []
        if self.clipped > _CLIP_FRAC:
            why.append(f"audio clipped ({100 * self.clipped:.1f}% of samples at full scale)")
        if math.isfinite(self.level_range_db) and self.level_range_db < _DEPTH_DB:
            # (its noise floor is the sound itself: no SNR to state)
            why.append(f"a steady sound, not speech? (its level varies {self.level_range_db:.0f} dB in 200 ms)")
        elif self.snr_db < _SNR_DB:  # (False for NaN: digital silence)
            why.append(f"noisy: speech about {self.snr_db - _SNR_OFFSET_DB:.0f} dB above the noise")
        return tuple(why)

    def notes(self):
        """What was done to the audio that a user may want to know (not a reason for doubt)."""
        out = []
        if self.narrowband:
            out.append("band-limited audio (8 kHz telephone speech?): counted without the sonorant test")
        if self.silent_channels:
            out.append(f"{self.silent_channels} of {self.channels} channels silent: left out")
        return tuple(out)

    def to_dict(self):
        return {"clipped": round(self.clipped, 5),
                "snr_db": None if not math.isfinite(self.snr_db) else round(self.snr_db, 1),
                "level_range_db": None if not math.isfinite(self.level_range_db) else round(self.level_range_db, 1),
                "narrowband": bool(self.narrowband), "silent_channels": int(self.silent_channels),
                "channels": int(self.channels), "reasons": list(self.reasons()), "notes": list(self.notes())}


def utterance_reasons(nuclei):
    """Why one utterance's nuclei do not make a rate to trust: a tuple of one-line reasons.

    Fewer than :data:`MIN_SYLLABLES` nuclei, or a median spacing outside 1-15
    syllables/s.

    Examples
    --------
    >>> utterance_reasons([0.5])
    ('only 1 syllable: a rate needs at least 3',)
    >>> utterance_reasons([0.1, 0.12, 0.14, 0.16])
    ('50 syllables/s is outside speech (1-15)',)
    """
    nuclei = np.asarray(nuclei, dtype=float)
    if nuclei.size < MIN_SYLLABLES:
        return (f"only {nuclei.size} syllable{'s' if nuclei.size != 1 else ''}: a rate needs at least "
                f"{MIN_SYLLABLES}",)
    per_s = 1.0 / float(np.median(np.diff(nuclei)))
    if not _RATE_RANGE[0] <= per_s <= _RATE_RANGE[1]:
        return (f"{per_s:.0f} syllables/s is outside speech ({_RATE_RANGE[0]:g}-{_RATE_RANGE[1]:g})",)
    return ()


def low_confidence(nuclei, check):
    """Why one utterance's count is not to be trusted, ``"; "``-joined (``""``: it is).

    Parameters
    ----------
    nuclei : array_like
        The utterance's nucleus times (s).
    check : AudioCheck or None
        The recording's check (its reasons apply to every utterance).

    Examples
    --------
    >>> low_confidence([0.5, 0.7, 0.9], AudioCheck(clipped=0.02, snr_db=40, level_range_db=20, narrowband=False))
    'audio clipped (2.0% of samples at full scale)'
    """
    why = (check.reasons() if check is not None else ()) + utterance_reasons(nuclei)
    return "; ".join(why)


def _clipped_fraction(x):
    a = np.abs(x)
    m = float(a.max()) if a.size else 0.0
    if m == 0 or a.size < 3:
        return 0.0
    hit = a >= 0.999 * m
    run = hit[1:-1] & (hit[:-2] | hit[2:])  # at the extreme for two or more samples in a row
    return float(run.mean())


def mono(samples):
    """Mix a recording to mono, leaving out silent channels.

    Parameters
    ----------
    samples : array_like, shape (n,) or (n, channels) or (channels, n)
        The shorter axis of a 2-D array is the channels.

    Returns
    -------
    x : ndarray, shape (n,)
        The mean of the channels whose RMS is at least 1% of the loudest's.
    silent : int
        Channels left out.
    channels : int

    Examples
    --------
    >>> x, silent, n = mono(np.stack([np.ones(8), np.zeros(8)], axis=1))
    >>> x.tolist() == [1.0] * 8, silent, n
    (True, 1, 2)
    """
    x = np.asarray(samples, dtype=float)
    if x.ndim != 2:
        return x, 0, 1
    if x.shape[0] > x.shape[1]:
        x = x.T
    rms = np.sqrt(np.mean(x ** 2, axis=1))
    live = rms >= _SILENT_CHANNEL * rms.max() if rms.max() > 0 else np.ones(rms.size, bool)
    return x[live].mean(axis=0), int((~live).sum()), int(x.shape[0])


# ---------------------------------------------------------------- analysis
@dataclass(frozen=True)
class AudioAnalysis:
    """A recording's band envelopes, candidate mask and check, on a 5 ms grid.

    Made by :func:`analyse_audio`; :meth:`nuclei` finds the nuclei of one stretch.

    Attributes
    ----------
    t : ndarray
        Frame times (s from the first sample).
    band_a, band_b : ndarray
        Power (dB) in 1000-3000 and 300-1000 Hz.
    candidate : ndarray of bool
        Frames where a peak may be a nucleus (voiced or sonorant, band A not drowned).
    check : AudioCheck
    duration : float
        Length of the recording (s).
    """

    t: np.ndarray
    band_a: np.ndarray
    band_b: np.ndarray
    candidate: np.ndarray
    check: AudioCheck
    duration: float
    _top_a: float = 0.0
    _top_b: float = 0.0

    def _peaks(self, sl, env, top, sd, prom):
        from scipy.ndimage import gaussian_filter1d
        from scipy.signal import find_peaks

        s = gaussian_filter1d(env[sl], max(sd / _STEP, 0.5))
        pk, _ = find_peaks(s, prominence=prom, height=top - _SILENCE_DB)
        pk = pk + sl.start
        return self.t[pk[self.candidate[pk]]]

    def nuclei(self, t0=None, t1=None):
        """Nucleus times (s) between ``t0`` and ``t1`` (default: the whole recording).

        The spacing that sets the smoothing is measured inside the stretch, so give
        one utterance at a time.
        """
        t0 = 0.0 if t0 is None else float(t0)
        t1 = self.duration if t1 is None else float(t1)
        margin = 0.3
        i0 = int(np.searchsorted(self.t, t0 - margin))
        i1 = int(np.searchsorted(self.t, t1 + margin))
        if i1 - i0 < 3:
            return np.zeros(0)
        sl = slice(i0, i1)

        def inside(v):
            return v[(v >= t0) & (v <= t1)]

        a = inside(self._peaks(sl, self.band_a, self._top_a, _SIG0, PROM_A_DB))
        spacing = float(np.median(np.diff(a))) if a.size >= 3 else 0.2
        sd = min(_FRAC * spacing, _SIG_MAX)
        a = inside(self._peaks(sl, self.band_a, self._top_a, sd, PROM_A_DB))
        b = inside(self._peaks(sl, self.band_b, self._top_b, sd, PROM_B_DB))
        extra = [q for q in b if a.size == 0 or np.min(np.abs(a - q)) >= _GAP_FRAC * spacing]
        nuc = np.sort(np.r_[a, extra])
        return nuc[(nuc >= 0.0) & (nuc <= self.duration)]


def _resample(x, sr):
    from scipy.signal import resample_poly

    if sr == SR:
        return x
    num, den = int(round(sr)), SR
    g = math.gcd(num, den)
    return resample_poly(x, den // g, num // g)


def analyse_audio(samples, sr, *, silent_channels=0, channels=1):
    """Band envelopes, candidate frames and the :class:`AudioCheck` of a recording.

    Parameters
    ----------
    samples : array_like, shape (n,) or (n, channels)
        Audio at any scale; a 2-D array is mixed by :func:`mono`.
    sr : float
        Sample rate (Hz); resampled to 16 kHz for the analysis.
    silent_channels, channels : int
        For a recording already mixed to mono by the caller: what :func:`mono` found.

    Returns
    -------
    AudioAnalysis
    """
    import parselmouth
    from scipy.ndimage import binary_dilation, gaussian_filter1d
    from scipy.signal import stft

    x = np.asarray(samples, dtype=float)
    if x.ndim == 2:
        x, silent_channels, channels = mono(x)
    clipped = _clipped_fraction(x)
    duration = x.size / float(sr)
    x = _resample(x, sr)
    x = x - x.mean()
    pad = int(_PAD_S * SR)
    xp = np.r_[np.zeros(pad), x, np.zeros(pad)]
    n = int(_WIN * SR)
    hop = int(_STEP * SR)
    # single precision: a 10-minute recording's spectrogram is 120 000 frames of 201 bins
    f, t, Z = stft(xp.astype(np.float32), fs=SR, nperseg=n, noverlap=n - hop, boundary=None, padded=False)
    t = t - pad / SR
    P = np.abs(Z) ** 2
    del Z
    P += np.float32(1e-20)

    def band(lo, hi):  # (f is increasing: a slice, not a copy)
        i0, i1 = np.searchsorted(f, lo), np.searchsorted(f, hi)
        return 10.0 * np.log10(P[i0:i1].sum(axis=0, dtype=np.float64) + 1e-20)

    e_a, e_b, e_w = band(*_BAND_A), band(*_BAND_B), band(100.0, 8000.0)
    hf = band(4000.0, 8000.0)
    # band limits: a cliff at 4 kHz in the mean spectrum of the sounding frames, and nothing above it
    act = e_a > np.quantile(e_a, 0.99) - _SILENCE_DB
    ltas = P[:, act].mean(axis=1) if act.any() else P.mean(axis=1)
    cliff = 10.0 * np.log10(ltas[(f >= 3600) & (f < 3900)].mean() / ltas[(f >= 4300) & (f < 4600)].mean())
    hf_rel = np.quantile(band(4500.0, 8000.0), 0.99) - np.quantile(band(100.0, 4000.0), 0.99)
    wide = sr >= 12000 and not (cliff > _NARROW_CLIFF_DB and hf_rel < -_NARROW_DB)
    sonorant = (band(100.0, 1000.0) - hf > _SONORANT_DB) if wide else np.zeros(t.size, bool)
    # voicing (praat's autocorrelation pitch), within +-10 ms of a frame
    snd = parselmouth.Sound(xp, sampling_frequency=SR, start_time=-pad / SR)
    pitch = snd.to_pitch_ac(time_step=_STEP, pitch_floor=75.0, pitch_ceiling=600.0)
    pt, pf = pitch.xs(), pitch.selected_array["frequency"]
    if pt.size:
        i = np.clip(np.searchsorted(pt, t), 0, pt.size - 1)
        voiced = (pf[i] > 0) & (np.abs(pt[i] - t) <= _STEP)
    else:
        voiced = np.zeros(t.size, bool)
    candidate = (binary_dilation(voiced, iterations=_VOICE_TOL) | sonorant) & (e_a > e_w - _A_REL_DB)
    # a steady sound: the level's median range over 200 ms of sound
    s_w = gaussian_filter1d(e_w, 2.0)
    act_w = s_w > np.quantile(s_w, 0.99) - _SILENCE_DB
    w = int(round(0.2 / _STEP))
    ranges = [np.ptp(s_w[k:k + w]) for k in range(0, s_w.size - w, 10) if act_w[k:k + w].mean() > 0.8]
    level_range = float(np.percentile(ranges, _RANGE_PCT)) if ranges else float("nan")
    # minimum statistics: each frequency's 5th percentile over time is the noise floor
    live = e_w > -100.0  # not digital silence
    if live.sum() > 10:
        p_live = P[:, live]
        loud = e_w[live] > np.quantile(e_w[live], 0.99) - _SILENCE_DB
        snr = float(10.0 * np.log10(p_live.sum(axis=0)[loud].mean() / np.percentile(p_live, 5, axis=1).sum()))
    else:
        snr, level_range = float("nan"), float("nan")  # digital silence: nothing to judge
    check = AudioCheck(clipped=clipped, snr_db=snr, level_range_db=level_range, narrowband=not wide,
                       silent_channels=int(silent_channels), channels=int(channels))
    top_a = float(np.quantile(gaussian_filter1d(e_a, _SIG0 / _STEP), 0.99))
    top_b = float(np.quantile(gaussian_filter1d(e_b, _SIG0 / _STEP), 0.99))
    return AudioAnalysis(t=t, band_a=e_a, band_b=e_b, candidate=candidate, check=check, duration=duration,
                         _top_a=top_a, _top_b=top_b)
