"""The paper's scoring, worked out by hand, and the validation of responses files."""

import json
import math

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.evaluate.distance import final_features
from lipcal.evaluate.score import COLUMNS, format_responses, paper_table, read_responses, score_responses

HEADER = ",".join(COLUMNS)

# Weights by hand (default tree, docs/model.md#confusion-tree): b p m - d t l = 4 levels (root), z c s - zh ch sh r = 2,
# d t l - g k h = 1, s - b = 4, t - k = 1, b - p = 0 (one class); same finals add 0.
RESPONSES = """\
viewer,test,item,rate,syllables,target,foil,chosen,rating,feature
ann,vcmrt,i1,habitual,1,ban,dan,ban,80,
ann,vcmrt,i2,habitual,1,zai,zhai,zhai,90,
ann,vcmrt,i3,habitual,1,ba,pa,ba,70,
bob,vcmrt,i4,habitual,1,dai,gai,dai,60,
ann,vcmrt,i5,habitual,2,zai ban,zhai dan,zai ban,85,
bob,vcmrt,i6,habitual,2,ba dai,pa gai,pa gai,50,
ann,vcmrt,i7,fast,3,ba ma pa,pa ba ma,ba ma pa,100,
ann,vcmrt,i8,fast,3,sao tai zai,bao kai zhai,sao tai zai,75,
bob,vcmrt,i9,fast,1,fen,feng,fen,40,
bob,vcmrt,i10,fast,1,ban,dan,ban,100,
ann,dam,d1,habitual,,,,,70,overall
bob,dam,d1,habitual,,,,,80,overall
cat,dam,d1,habitual,,,,,90,overall
ann,dam,d1,habitual,,,,,60,speed
ann,dam,d2,fast,,,,,50,corners
bob,dam,d2,fast,,,,,100,corners
"""


@pytest.fixture(scope="module")
def responses_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("score") / "responses.csv"
    path.write_text(RESPONSES, encoding="utf-8")
    return path


def test_scores_worked_out_by_hand(responses_file):
    s = score_responses(read_responses(responses_file))
    # habitual, 1 syllable: ban/dan right (w 4, 80), zai/zhai wrong (w 2, 0), ba/pa weight 0 (dropped),
    # dai/gai right (w 1, 60): (4*80 + 2*0 + 1*60) / (4 + 2 + 1)
    assert s.vcmrt["habitual"]["1"] == pytest.approx(380 / 7, rel=1e-12)
    # habitual, 2 syllables: zai ban/zhai dan right (w 2+4, 85); ba dai/pa gai wrong (w 0+1, 0)
    assert s.vcmrt["habitual"]["2"] == pytest.approx(6 * 85 / 7, rel=1e-12)
    # fast, 3 syllables: ba ma pa/pa ba ma weight 0 (dropped); sao tai zai/bao kai zhai (w 4+1+2, 75)
    assert s.vcmrt["fast"]["3"] == pytest.approx(75.0, rel=1e-12)
    # fast, 1 syllable: fen/feng differ only in the final: w = 4 |f(en) - f(eng)| / |f(a) - f(u)|
    w_fen = 4 * np.linalg.norm(final_features("en") - final_features("eng")) / np.linalg.norm(
        final_features("a") - final_features("u"))
    assert w_fen > 0
    assert s.vcmrt["fast"]["1"] == pytest.approx((w_fen * 40 + 4 * 100) / (w_fen + 4), rel=1e-12)
    # cells without rows are absent, not zero
    assert "3" not in s.vcmrt["habitual"] and "2" not in s.vcmrt["fast"]
    assert s.n_vcmrt == 10 and s.n_dropped == 2 and s.n_dam == 6
    # DAM: mean and sample sd per rate x feature
    assert s.dam["habitual"]["overall"] == {"mean": pytest.approx(80.0), "sd": pytest.approx(10.0)}
    assert s.dam["habitual"]["speed"] == {"mean": 60.0, "sd": None}
    assert s.dam["fast"]["corners"]["mean"] == pytest.approx(75.0)
    assert s.dam["fast"]["corners"]["sd"] == pytest.approx(math.sqrt(2 * 25.0 ** 2))
    assert s.viewers == ("ann", "bob", "cat")


def test_scores_json_layout(responses_file):
    d = json.loads(score_responses(read_responses(responses_file)).to_json())
    assert set(d) == {"vcmrt", "dam"}
    assert set(d["vcmrt"]) == {"habitual", "fast"}
    assert set(d["vcmrt"]["habitual"]) == {"1", "2"}
    assert set(d["dam"]["habitual"]["overall"]) == {"mean", "sd"}


def test_several_files_pool(responses_file, tmp_path):
    other = tmp_path / "more.csv"
    other.write_text(HEADER + "\ndan,vcmrt,x,habitual,1,zai,zhai,zai,100,\n", encoding="utf-8")
    s = score_responses(read_responses([responses_file, other]))
    assert s.vcmrt["habitual"]["1"] == pytest.approx((380 + 2 * 100) / 9, rel=1e-12)


def test_roundtrip_through_format(responses_file):
    rows = read_responses(responses_file)
    again = format_responses(rows)
    path = responses_file.parent / "again.csv"
    path.write_text(again, encoding="utf-8")
    assert score_responses(read_responses(path)) == score_responses(rows)


def test_table_beside_the_paper(responses_file):
    from rich.console import Console

    con = Console(width=200, record=True)
    con.print(paper_table(score_responses(read_responses(responses_file))))
    text = con.export_text()
    assert "paper" in text and "92.9" in text and "54.3" in text  # 380/7 = 54.29


def _bad(tmp_path, line, header=HEADER):
    path = tmp_path / "bad.csv"
    path.write_text(header + "\nann,vcmrt,ok,fast,1,ban,dan,ban,80,\n" + line + "\n", encoding="utf-8")
    return path


@pytest.mark.parametrize("line, column, what", [
    ("ann,vcmrx,i,fast,1,ban,dan,ban,80,", "test", "unknown test"),
    ("ann,dam,i,fast,,,,,80,loudness", "feature", "unknown DAM feature"),
    ("ann,vcmrt,i,fast,1,ban,dan,ban,120,", "rating", "outside 0-100"),
    ("ann,vcmrt,i,fast,1,ban,dan,ban,-1,", "rating", "outside 0-100"),
    ("ann,dam,i,fast,,,,,good,overall", "rating", "not a number"),
    ("ann,vcmrt,i,fast,1,ban,dan,nan,80,", "chosen", "neither the target"),
    ("ann,vcmrt,i,fast,2,ban,dan,ban,80,", "syllables", "has 1 syllables"),
    ("ann,vcmrt,i,fast,1,ban,dan zai,ban,80,", "foil", "syllables"),
    ("ann,vcmrt,i,fast,1,ban,xyz,ban,80,", "foil", "not a"),
    ("ann,vcmrt,i,,1,ban,dan,ban,80,", "rate", "empty"),
])
def test_bad_rows_name_line_and_column(tmp_path, line, column, what):
    with pytest.raises(ParameterError, match=rf"line 3, column {column}: .*{what}"):
        read_responses(_bad(tmp_path, line))


def test_missing_columns_are_named(tmp_path):
    header = "viewer,test,item,rate,target,foil,chosen,feature"
    path = tmp_path / "short.csv"
    path.write_text(header + "\nann,vcmrt,i,fast,ban,dan,ban,\n", encoding="utf-8")
    with pytest.raises(ParameterError, match="line 1: missing column.*syllables, rating"):
        read_responses(path)


def test_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="does not exist"):
        read_responses(tmp_path / "none.csv")


def test_a_file_without_answers(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text(HEADER + "\n", encoding="utf-8")
    with pytest.raises(ParameterError, match="no responses"):
        score_responses(read_responses(path))


# ------------------------------------------------------------------ the per-trial columns
TRIALS = """\
viewer,test,item,rate,syllables,target,foil,chosen,rating,feature,practice,trial,target_side,rt_ms,choice_ms,replays,lang
ann,dam,pd1,habitual,,,,,0,overall,1,1,,900,,0,zh
ann,dam,d1,habitual,,,,,70,overall,0,2,,2100,,1,zh
ann,vcmrt,p1,habitual,1,ma,na,na,100,,1,3,B,800,600,0,zh
ann,vcmrt,i1,habitual,1,ban,dan,ban,80,,0,4,A,1500,1200,2,zh
ann,vcmrt,i2,habitual,1,zai,zhai,zhai,90,,0,5,B,1700,900,0,zh
"""


def test_practice_rows_are_read_and_left_out_of_the_scores(tmp_path):
    path = tmp_path / "trials.csv"
    path.write_text(TRIALS, encoding="utf-8")
    rows = read_responses(path)
    assert [r.practice for r in rows] == [True, False, True, False, False]
    assert [r.trial for r in rows] == [1, 2, 3, 4, 5]
    assert [r.target_side for r in rows] == ["", "", "B", "A", "B"]
    assert [r.rt_ms for r in rows] == [900, 2100, 800, 1500, 1700]
    assert [r.choice_ms for r in rows] == [None, None, 600, 1200, 900]
    assert [r.replays for r in rows] == [0, 1, 0, 2, 0] and {r.lang for r in rows} == {"zh"}
    s = score_responses(rows)
    # as if the practice rows were not there: ban/dan right (w 4, 80), zai/zhai wrong (w 2); DAM 70 alone
    assert s.vcmrt["habitual"]["1"] == pytest.approx(320 / 6, rel=1e-12)
    assert s.dam["habitual"]["overall"] == {"mean": 70.0, "sd": None}
    assert (s.n_practice, s.n_vcmrt, s.n_dam) == (2, 2, 1)
    # and the columns survive a round trip through the page's format
    again = tmp_path / "again.csv"
    again.write_text(format_responses(rows), encoding="utf-8")
    assert read_responses(again) == tuple(
        type(r)(**{**r.__dict__, "where": f"{again} line {i + 2}"}) for i, r in enumerate(rows))
    with pytest.raises(ParameterError, match="all 2 rows are practice"):
        score_responses([r for r in rows if r.practice])


def test_files_without_the_trial_columns_still_score(responses_file):
    rows = read_responses(responses_file)            # the 10 columns of studies made before
    assert not any(r.practice for r in rows) and {r.rt_ms for r in rows} == {None}
    assert score_responses(rows).n_practice == 0


@pytest.mark.parametrize("line, column, what", [
    ("ann,vcmrt,i,fast,1,ban,dan,ban,80,,2,1,A,100,50,0,en", "practice", "must be 1"),
    ("ann,vcmrt,i,fast,1,ban,dan,ban,80,,0,0,A,100,50,0,en", "trial", "counts from 1"),
    ("ann,vcmrt,i,fast,1,ban,dan,ban,80,,0,x,A,100,50,0,en", "trial", "not a whole number"),
    ("ann,vcmrt,i,fast,1,ban,dan,ban,80,,0,1,C,100,50,0,en", "target_side", "A or B"),
    ("ann,dam,i,fast,,,,,80,overall,0,1,A,100,,0,en", "target_side", "empty for DAM"),
    ("ann,vcmrt,i,fast,1,ban,dan,ban,80,,0,1,A,-5,50,0,en", "rt_ms", ">= 0"),
    ("ann,vcmrt,i,fast,1,ban,dan,ban,80,,0,1,A,fast,50,0,en", "rt_ms", "not a number"),
    ("ann,vcmrt,i,fast,1,ban,dan,ban,80,,0,1,A,100,inf,0,en", "choice_ms", ">= 0"),
    ("ann,vcmrt,i,fast,1,ban,dan,ban,80,,0,1,A,100,50,1.5,en", "replays", "not a whole number"),
])
def test_bad_trial_fields_name_line_and_column(tmp_path, line, column, what):
    header = TRIALS.splitlines()[0]
    with pytest.raises(ParameterError, match=rf"line 3, column {column}: .*{what}"):
        read_responses(_bad(tmp_path, line, header=header))
