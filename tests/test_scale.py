"""Tests of lipcal.scale: the pixel scale, given or from the rest mouth width."""

import numpy as np
import pytest

from lipcal.errors import NotEnoughDataError, ParameterError
from lipcal.scale import DEFAULT_MOUTH_WIDTH_MM, pixel_scale, px_to_mm, rest_width_px


def test_pixel_scale():
    assert pixel_scale(mm_per_px=0.3).to_dict() == {"mm_per_px": 0.3, "source": "given",
                                                   "mouth_width_mm": None, "rest_width_px": None}
    s = pixel_scale(rest_width_px=104.0)
    assert s.mm_per_px == pytest.approx(DEFAULT_MOUTH_WIDTH_MM / 104.0) and s.source == "mouth width"
    assert pixel_scale(rest_width_px=100.0, mouth_width_mm=48.0).mm_per_px == pytest.approx(0.48)
    np.testing.assert_allclose(px_to_mm([2.0, np.nan], s), [2 * s.mm_per_px, np.nan])
    with pytest.raises(ParameterError, match="give mm_per_px"):
        pixel_scale()
    with pytest.raises(ParameterError, match="not both"):
        pixel_scale(mm_per_px=0.3, mouth_width_mm=50)
    with pytest.raises(ParameterError, match="adult mouth width"):
        pixel_scale(rest_width_px=100, mouth_width_mm=5.0)
    with pytest.raises(ParameterError, match="positive"):
        pixel_scale(mm_per_px=-1)
    with pytest.raises(ParameterError, match="Scale"):
        px_to_mm([1.0], 0.3)
    w = np.r_[np.full(30, 150.0), np.full(70, 140.0)]
    assert rest_width_px(w, np.r_[np.zeros(30), np.full(70, 20.0)]) == 150.0
    with pytest.raises(NotEnoughDataError):
        rest_width_px(np.full(3, np.nan), np.zeros(3))
    with pytest.raises(ParameterError, match="still_px"):
        rest_width_px(w, np.zeros(100), still_px=np.nan)


def test_rest_width_is_taken_where_the_lips_are_closed_and_still(rng):
    # Speech closes the lips often, and a closure on a spread vowel is wider than rest: on the
    # slow sample the most closed fifth of the frames gave a rest width 7% too wide. Here 20
    # frames rest at 140 px and 100 of speech close and open with the mouth spread to 140-152 px
    # (more closed speech frames than rest ones, as on the slow sample), and the tracked
    # aperture has noise sd 0.1 px (the closed frames' order by aperture is then chance):
    # the rest width must come from the still frames, to within their noise (the most closed
    # fifth alone reads 148-150 px here).
    n_rest, n_speech = 20, 100
    t = np.arange(n_speech)
    w = np.r_[140.0 + rng.normal(0, 0.05, n_rest), 146.0 + 6.0 * np.sin(t / 2.5)]
    a = np.r_[np.zeros(n_rest), np.where(np.sin(t / 2.5) > 0, 0.0, 15.0 * np.abs(np.sin(t / 2.5)))]
    a = a + rng.normal(0, 0.1, a.size)
    assert abs(rest_width_px(w, a) - 140.0) < 0.1
    # with no still frame: the closed frames' median, as before
    assert rest_width_px(w[n_rest:], a[n_rest:]) > 143.0
