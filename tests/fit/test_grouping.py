"""Tests of lipcal.fit.grouping: utterances grouped by rate."""

from pathlib import Path

import pytest

from lipcal.errors import NotEnoughDataError
from lipcal.fit import group_utterances
from lipcal.rate import Utterance

ROOT = Path(__file__).resolve().parents[2]
TEXT = "八百标兵奔北坡，炮兵并排北边跑。"
RATES = (117.0, 190.0, 286.0)


def test_group_utterances_splits_at_rate_jumps():
    u = [Utterance(0, 1, 3, r, "given") for r in (120, 125, 190, 200, 280)]
    groups = group_utterances([(0, x) for x in u])
    assert [len(g) for g in groups] == [2, 2, 1]
    with pytest.raises(NotEnoughDataError):
        group_utterances([])
