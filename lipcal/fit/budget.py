"""The error budget of ``lipcal fit``: the systematic errors the posterior is told about.

Each constant is the sd of one error that more gestures do not average away, stated
as a prior of :func:`lipcal.infer.infer`. The measurements behind each value are in
docs/design/interval-calibration.md and docs/design/speed-error-term.md.
"""

__all__ = ["TRACKING_GAIN_SD", "RATE_OFFSET_SD", "XI_SPREAD_FLOOR", "SPEED_SD", "SCALE_SD_MOUTH_WIDTH",
           "EDGE_SD_SYLLABLES"]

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

EDGE_SD_SYLLABLES = 0.15
"""Sd (in mean syllable durations) of where an utterance's acoustic edge lies against its syllables.

A stop initial's closure is silent, so the acoustic start can be late by up to about 0.3
syllables; every utterance of one text shares the error, so it does not average out."""
