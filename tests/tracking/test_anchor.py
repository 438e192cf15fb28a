"""Tests of lipcal.tracking.anchor: the blend of flow and landmarks, its confidence, the learned offset."""

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.tracking.anchor import (
    AnchorSettings,
    agreed,
    anchor_points,
    blend,
    confidence,
    disagreement,
    is_lost,
    learn_offset,
    offset_sample,
)

MOUTH = np.array([[0, 0], [40, 0], [20, -6], [20, -1], [20, 1], [20, 7]], float)


def test_disagreement_is_in_mouth_widths_floored_and_widened():
    s = AnchorSettings()
    one_px = MOUTH + [[0, 1]] * 6
    # a 40 px mouth: 1 px is 1/40 of a width; a 20 px mouth still counts in 40 px (min_width)
    np.testing.assert_allclose(disagreement(one_px, MOUTH, s), 1 / 40)
    np.testing.assert_allclose(disagreement(one_px * 0.5, MOUTH * 0.5, s), 0.5 / 40)
    # a 120 px mouth: twice widen_from, so a width counts double
    big = MOUTH * 3
    np.testing.assert_allclose(disagreement(big + [[0, 3]] * 6, big, s), 3 / (120 * 2))
    np.testing.assert_allclose(disagreement(big + [[0, 3]] * 6, big, AnchorSettings(widen_from=None)), 3 / 120)


def test_blend_is_the_flow_below_the_gate_the_anchor_above_and_stateless():
    s = AnchorSettings()
    for d_px, share in ((1.0, 0.0), (1.6, 0.0), (2.4, 0.5), (3.2, 1.0), (8.0, 1.0)):
        anchor = MOUTH + [[0, d_px]] * 6
        out = blend(MOUTH, anchor, disagreement(MOUTH, anchor, s), s)
        np.testing.assert_allclose(out, MOUTH + [[0, share * d_px]] * 6, atol=1e-12)


def test_confidence_falls_to_zero_beyond_the_stated_disagreement():
    s = AnchorSettings()
    D = np.array([0.0, 0.08, 0.10, 0.12, 0.2, 0.05])
    np.testing.assert_allclose(confidence(np.ones(6), D, s), [1, 1, 0.5, 0, 0, 1])
    # agreement within blend_from makes an unsure flow point confident (0.5), never a disagreeing one
    np.testing.assert_allclose(agreed(np.full(6, 0.1), D, s), [0.5, 0.1, 0.1, 0.1, 0.1, 0.1])
    assert is_lost(np.array([0, 0, 0, 0.09, 0, 0]), np.ones(6), s)
    assert is_lost(np.zeros(6), np.full(6, 0.2), s)
    assert not is_lost(np.full(6, 0.07), np.ones(6), s)


def test_the_offset_turns_and_scales_with_the_mouth(rng):
    lm = MOUTH + rng.normal(0, 0.2, MOUTH.shape)
    edges = lm + [[-1, 0], [1, 0], [0, -0.5], [0, 0.3], [0, -0.3], [0, 0.8]]
    o = offset_sample(edges, lm)
    np.testing.assert_allclose(anchor_points(lm, o), edges, atol=1e-9)
    # the same face 1.5x nearer and turned by 20 degrees: the same offset puts the anchors on its edges
    a = np.radians(20)
    Rm = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    np.testing.assert_allclose(anchor_points(1.5 * lm @ Rm.T, o), 1.5 * edges @ Rm.T, atol=1e-9)


def test_learn_offset_is_the_median_of_the_samples_that_exist():
    S = np.zeros((5, 6, 2))
    S[:, 0, 0] = [0.1, 0.2, 0.3, 9.0, np.nan]        # one glitch, one frame without a refinement
    S[:, 5] = np.nan                                  # never refined: no offset
    o = learn_offset(S)
    assert o[0, 0] == pytest.approx(0.25) and np.all(o[5] == 0)


@pytest.mark.parametrize("kw", [dict(blend_from=0.1, blend_to=0.05), dict(lost_frames=0), dict(wide_every=1.5),
                                dict(min_width=-1.0), dict(conf_to=float("nan"))])
def test_bad_settings_are_refused(kw):
    with pytest.raises(ParameterError, match="AnchorSettings"):
        AnchorSettings(**kw)
