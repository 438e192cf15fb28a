"""Tests of lipcal.model.response against the closed-form step response of lipcal.model.viscoelastic.

A region driven by piecewise-constant targets is linear, so its exact response is the
superposition of eq. 5 step responses, one per change of target: the ground truth here.
"""

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.model import viscoelastic as ve
from lipcal.model.response import piecewise_response, response_with_states


def superposed(t, switch_times, targets, *, xi, wn):
    """Sum of step responses of each change of target, from rest at 0 before the first switch."""
    x = np.zeros_like(t)
    previous = 0.0
    for s, u in zip(switch_times, targets):
        x += ve.step_response(t - s, xi=xi, wn=wn, final=u - previous)
        previous = u
    return x


def test_response_is_the_superposed_step_responses():
    t = np.linspace(0.0, 1.5, 400)
    sw, u = [0.1, 0.4, 0.55, 1.0], [5.0, 1.0, 6.0, 0.0]
    x = piecewise_response(t, xi=0.3, wn=40.0, switch_times=sw, targets=u)
    # closed forms of the same motion: equal to round-off (mm)
    np.testing.assert_allclose(x, superposed(t, sw, u, xi=0.3, wn=40.0), rtol=0, atol=1e-9)


def test_states_at_the_switches_continue_the_motion():
    # Position and velocity at each switch are those of the motion just before it (the state is
    # continuous: a force step changes the acceleration only).
    t = np.array([0.2999999, 0.3, 0.7])
    res = response_with_states(t, switch_times=[0.0, 0.3], targets=[4.0, 1.0], wn=30.0, xi=0.35)
    before = ve.step_response(0.3, xi=0.35, wn=30.0, final=4.0)
    assert res.position[1] == pytest.approx(before, abs=1e-12)
    h = 1e-6
    slope = (ve.step_response(0.3 + h, xi=0.35, wn=30.0, final=4.0)
             - ve.step_response(0.3 - h, xi=0.35, wn=30.0, final=4.0)) / (2 * h)
    assert res.velocity[1] == pytest.approx(slope, rel=1e-6)
    assert res.x[0] == pytest.approx(res.x[1], abs=1e-4)


def test_per_segment_dynamics_and_the_rest_before_the_start():
    t = np.array([-1.0, 0.0, 0.25, 0.5])
    res = response_with_states(t, switch_times=[0.0, 0.25], targets=[3.0, 3.0], wn=[20.0, 80.0], xi=[0.3, 0.5],
                               x0=1.0)
    assert res.x[0] == 1.0 and res.x[1] == pytest.approx(1.0)   # at rest at x0 until the start
    # the second segment keeps the target: only its own dynamics move it on from the state at 0.25
    after = response_with_states([0.5 - 0.25], switch_times=[0.0], targets=[3.0], wn=80.0, xi=0.5,
                                 x0=res.position[1], v0=res.velocity[1]).x[0]
    assert res.x[3] == pytest.approx(after, abs=1e-12)


def test_a_switch_before_the_start_acts_from_the_start():
    # A fitted change time can leave a run on its early side; run backwards from the start the exact
    # recurrence grows as exp(xi wn |tau|) (here e^1960: an OverflowError). The target then holds
    # from the start: the same response as a switch at the start.
    t = np.arange(0.0, 0.5, 1 / 30)
    early = piecewise_response(t, xi=0.98, wn=400.0, switch_times=[0.0, -5.0], targets=[0.0, 2.0])
    at_start = piecewise_response(t, xi=0.98, wn=400.0, switch_times=[0.0, 0.0], targets=[0.0, 2.0])
    assert np.all(np.isfinite(early))
    np.testing.assert_allclose(early, at_start, rtol=0, atol=1e-12)


def test_the_synthesizer_and_the_identification_use_the_same_response():
    from lipcal.synth.dynamics import second_order_response

    t = np.linspace(0.0, 1.0, 120)
    onsets, targets = [0.1, 0.45], [4.0, 0.5]
    synth = second_order_response(t, onsets, targets, xi=0.3, wn=35.0)
    ident = piecewise_response(t, xi=0.3, wn=35.0, switch_times=[0.0, *onsets], targets=[0.0, *targets])
    np.testing.assert_allclose(synth, ident, rtol=0, atol=1e-12)


@pytest.mark.parametrize("kw, what", [
    (dict(switch_times=[], targets=[]), "non-empty"),
    (dict(switch_times=[0.0, 1.0], targets=[1.0]), "same length"),
    (dict(switch_times=[0.0], targets=[1.0], xi=1.0), "0 < xi < 1"),
    (dict(switch_times=[0.0], targets=[1.0], wn=0.0), "wn > 0"),
])
def test_bad_arguments_are_named(kw, what):
    args = dict(wn=30.0, xi=0.3) | kw
    with pytest.raises(ParameterError, match=what):
        response_with_states([0.0], **args)
