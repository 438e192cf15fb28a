"""The error budget of ``lipcal fit``: the systematic errors the posterior is told about.

Each constant is the sd of one error that more gestures do not average away, stated
as a prior of :func:`lipcal.infer.infer`. The measurements behind each value are in
docs/design/interval-calibration.md and docs/design/speed-error-term.md.
"""

__all__ = ["TRACKING_GAIN_SD", "RATE_OFFSET_SD", "XI_SPREAD_FLOOR", "SPEED_SD", "SCALE_SD_MOUTH_WIDTH",
           "EDGE_SD_SYLLABLES", "COUNT_SD", "COUNT_SD_SHORT", "COUNT_BIAS_SD"]

TRACKING_GAIN_SD = 0.05
"""Sd (log) of the tracker's amplitude gain, shared by every displacement of a region.

The flow follows the outer lip's texture, not its midpoint, so the tracked displacement
is a few percent off the true one (``infer``'s ``gain_sd``)."""

RATE_OFFSET_SD = 0.05
"""Sd (log) of the step estimate's systematic error at one rate, independent between rates.

Lip contact hides a different share of each gesture at each rate, and the steps come from
different estimators at slow and fast rates (``infer``'s ``offset_sd``)."""

XI_SPREAD_FLOOR = 0.01
"""Least spread of the damping ratio identified at one rate beyond its standard error.

The tracker's errors differ from utterance to utterance, and three rates are too few to
estimate that spread (``infer``'s ``xi_spread_floor``)."""

SPEED_SD = 0.006
"""Sd (log) of the speeds' systematic error at one rate, so of ``v / s`` and ``wn`` there.

``v = s / (T/4)`` takes the period from the gesture fits' dynamics, which at 30 fps
(3-8 frames a period) are off by about 1% at a rate however many gestures there are
(``infer``'s ``speed_sd``, independent between rates and regions)."""

SCALE_SD_MOUTH_WIDTH = 0.07
"""Relative sd of a pixel scale from an assumed mouth width (3-4 mm over 52 mm; :mod:`lipcal.scale`)."""

EDGE_SD_SYLLABLES = 0.35
"""Sd (in mean syllable durations) of where an utterance's acoustic edge lies against its syllables.

On real English read speech against a forced alignment of the words (pocketsphinx; 25 starts
and 35 ends of ``tests/data/speech`` and the measure-only clips, ``tools/bench_rate.py``):
the start early by 0.11 (sd 0.22), the end late by 0.25 (sd 0.38: breath and reverberation
after the last syllable), 0.36 rms over the two ends. On espeak-ng Mandarin a stop initial's
silent closure makes the start late by up to about 0.3. Every utterance of one speaker shares
much of the error, so it is taken not to average out."""

COUNT_SD = 0.12
"""Relative sd of one utterance's syllable count from the audio, 7 syllables or more (random).

The two-band counter on real English read speech (``tools/bench_rate.py``): sd 9.6% on 15
utterances of 7-10 syllables and 10.5% on 10 of 11-30 about the bias (:data:`COUNT_BIAS_SD`);
it barely shrinks with length, since a merged or split pair is a local event. Only for counts
from the audio (``Utterance.source == "audio"``)."""

COUNT_SD_SHORT = 0.16
"""Relative sd of an audio count of 6 syllables or fewer (15.8% measured on 13 such utterances)."""

COUNT_BIAS_SD = 0.06
"""Sd of the audio count's systematic error, common to every utterance of a speaker.

The two-band counter reads 5.4% low on real English read speech (95% bootstrap interval
-9.2% to -1.7%; per source from +6% to -8%) and 0.3-4% low on espeak-ng Mandarin; the bias is
not corrected, since it depends on the language and the material, and is stated here."""
