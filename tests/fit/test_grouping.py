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


def test_rate_interval_holds_the_audio_counters_error():
    # one rate group of four 10-syllable utterances at 200 syllables/min. Counted in the audio, its
    # rate carries the counter's error measured on real speech (docs/quality.md): 12% per utterance
    # (random: 6% over four), 6% shared by all (the counter's bias), and the edges' 0.35 syllables
    # at each end (systematic: sqrt(2) * 0.35 / 10 = 5%). Given or from a transcript, only the edges.
    from lipcal.fit import utterance_groups
    from lipcal.fit.budget import COUNT_BIAS_SD, COUNT_SD, EDGE_SD_SYLLABLES

    def sd(source):
        utts = [Utterance(4.0 * i, 4.0 * i + 3.0, 10, 200.0, source) for i in range(4)]
        (g,) = utterance_groups([utts])
        assert g.rate.mean == pytest.approx(200.0)
        return g.rate.sd / g.rate.mean

    edge = 2 ** 0.5 * EDGE_SD_SYLLABLES / 10
    frame = 2 ** 0.5 / (30.0 * 12.0)  # a frame at each end of the group's 12 s (the floor of the random part)
    assert sd("audio") == pytest.approx((COUNT_SD ** 2 / 4 + COUNT_BIAS_SD ** 2 + edge ** 2) ** 0.5, rel=1e-9)
    assert sd("given") == pytest.approx((frame ** 2 + edge ** 2) ** 0.5, rel=1e-9)
    assert sd("transcript") == sd("given")
    assert 0.09 < sd("audio") < 0.1
