"""Tests of lipcal.utterances: utterance files in CSV, JSON and TextGrid, and syllables counted in given spans."""

import json

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.rate import Utterance
from lipcal.utterances import Span, count_syllables, read_utterances, utterances_from_spans, write_utterances


def test_csv_json_and_textgrid_give_the_same_spans(tmp_path):
    from praatio import textgrid
    from praatio.data_classes.interval_tier import IntervalTier

    (tmp_path / "u.csv").write_text("start,end,syllables,group,text\n3.0,4.5,5,fast,b\n0.5,2.5,6,slow,a\n")
    (tmp_path / "u.json").write_text(json.dumps({"utterances": [
        {"start": 0.5, "end": 2.5, "syllables": 6, "group": "slow", "text": "a"},
        {"start": 3.0, "end": 4.5, "syllables": 5, "group": "fast", "text": "b"}]}))
    tg = textgrid.Textgrid()
    tg.addTier(IntervalTier("sentences", [(0.5, 2.5, "a"), (3.0, 4.5, "b")], 0.0, 5.0))
    tg.addTier(IntervalTier("words", [(0.5, 1.0, "x")], 0.0, 5.0))
    tg.save(str(tmp_path / "u.TextGrid"), format="long_textgrid", includeBlankSpaces=True)
    a = read_utterances(tmp_path / "u.csv")
    assert a == read_utterances(tmp_path / "u.json")
    assert [(s.start, s.end, s.syllables, s.group) for s in a] == [(0.5, 2.5, 6, "slow"), (3.0, 4.5, 5, "fast")]
    b = read_utterances(tmp_path / "u.TextGrid", tier="sentences")
    assert [(s.start, s.end, s.text, s.syllables) for s in b] == [(0.5, 2.5, "a", None), (3.0, 4.5, "b", None)]
    with pytest.raises(ParameterError, match="name the tier"):
        read_utterances(tmp_path / "u.TextGrid")
    with pytest.raises(ParameterError, match="no tier 'phones'"):
        read_utterances(tmp_path / "u.TextGrid", tier="phones")


@pytest.mark.parametrize("text, what", [
    ("start,stop\n0,1\n", "no start and end columns"),
    ("start,end\n1,0.5\n", "do not make a span"),
    ("start,end\n0,1\n0.5,2\n", "overlap"),
    ("start,end,syllables\n0,1,2.5\n", "whole number"),
    ("start,end\n0,x\n", "is not a number"),
    ("start,end,group\n0,1,a\n2,3,\n", "a group for every utterance or for none"),
    ("[{\"start\": 0}]", "no end"),
    ("{\"spans\": []}", "give a list"),
])
def test_bad_files_are_named_with_what_to_give(tmp_path, text, what):
    (tmp_path / "u.csv").write_text(text)
    with pytest.raises(ParameterError, match=what):
        read_utterances(tmp_path / "u.csv")


def test_a_span_after_the_video_is_refused(tmp_path):
    (tmp_path / "u.csv").write_text("start,end\n0,1\n9,12\n")
    with pytest.raises(ParameterError, match="ends after the video"):
        read_utterances(tmp_path / "u.csv", duration=10.0)


def test_syllables_are_counted_only_inside_the_span():
    # five voiced bursts, 0.25 s apart; the span holds the middle three
    sr = 16000
    t = np.arange(3 * sr) / sr
    x = np.sign(np.sin(2 * np.pi * 140 * t)) * sum(np.exp(-0.5 * ((t - c) / 0.03) ** 2)
                                                  for c in (0.5, 0.75, 1.0, 1.25, 1.5))
    assert count_syllables(x, sr, 0.65, 1.35) == 3
    utts = utterances_from_spans([Span(0.4, 1.6), Span(2.0, 2.5, syllables=4)], samples=x, sr=sr)
    assert [(u.syllables, u.source) for u in utts] == [(5, "audio"), (4, "given")]
    assert utts[1].rate == pytest.approx(60 * 4 / 0.5)
    with pytest.raises(ParameterError, match="give a syllables column"):
        utterances_from_spans([Span(0.4, 1.6)])


def test_written_utterances_read_back(tmp_path):
    u = (Utterance(0.5, 2.5, 6, 180.0, "audio", group="slow"),
         Utterance(3.0, 4.0, 5, 300.0, "given", text="b", group="fast"))
    write_utterances(tmp_path / "u.csv", u)
    back = utterances_from_spans(read_utterances(tmp_path / "u.csv"))
    assert [(x.start, x.end, x.syllables, x.source, x.group, x.text) for x in back] == \
        [(0.5, 2.5, 6, "audio", "slow", ""), (3.0, 4.0, 5, "given", "fast", "b")]
