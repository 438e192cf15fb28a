"""Tests of lipcal.tracking.settings: the flow's tunables, frozen and checked."""

import dataclasses

import pytest

from lipcal.errors import ParameterError
from lipcal.tracking.flow import LipFlow
from lipcal.tracking.settings import LipFlowSettings


def test_settings_are_frozen_and_passed_to_the_flow():
    s = LipFlowSettings(corner_gate=0.12)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.corner_gate = 0.2
    assert LipFlow(s).settings is s
    flow = LipFlow(s, dense=False)                  # keyword changes on top of given settings
    assert flow.settings.corner_gate == 0.12 and flow.settings.dense is False and s.dense is True
    assert LipFlow().settings == LipFlowSettings()


@pytest.mark.parametrize("change, what", [
    (dict(fb_max=-1), "fb_max must be > 0"),
    (dict(levels=2.5), "levels must be a whole number"),
    (dict(dense="yes"), "dense must be True or False"),
    (dict(midline="left"), "midline must be one of"),
    (dict(corner_inside=1.5), r"corner_inside must be in \[0, 1\]"),
    (dict(fallback_conf=-0.1), "fallback_conf must be >= 0"),
    (dict(win=float("nan")), "win must be a number"),
])
def test_nonsense_settings_are_refused_by_name(change, what):
    with pytest.raises(ParameterError, match=what):
        LipFlowSettings(**change)
    with pytest.raises(ParameterError, match=what):
        LipFlow(**change)


def test_unknown_setting_is_named():
    with pytest.raises(ParameterError, match="no field corner_gait"):
        LipFlow(corner_gait=0.1)
    with pytest.raises(ParameterError, match="must be a LipFlowSettings"):
        LipFlow({"corner_gate": 0.1})


def test_optional_fields_take_none():
    s = LipFlowSettings(win=None, seam_gap=None, seam_snap_gate=None, dense_finest_scale=None)
    assert s.replace(win=15, seam_gap=0.005).win == 15
