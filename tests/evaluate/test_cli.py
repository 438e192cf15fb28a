"""The ``lipcal eval`` command: make, score, objective."""

import csv
import json

import pytest

from lipcal.cli import main
from lipcal.synth import animate

RESPONSES = """\
viewer,test,item,rate,syllables,target,foil,chosen,rating,feature
ann,vcmrt,i1,habitual,1,ban,dan,ban,80,
ann,vcmrt,i2,habitual,1,zai,zhai,zhai,90,
ann,dam,d1,habitual,,,,,70,overall
bob,dam,d1,habitual,,,,,80,overall
"""


def test_score_writes_json_and_table(tmp_path, capsys):
    src = tmp_path / "r.csv"
    src.write_text(RESPONSES, encoding="utf-8")
    out = tmp_path / "scores.json"
    assert main(["eval", "score", str(src), "-o", str(out), "--table"]) == 0
    d = json.loads(out.read_text())
    # ban/dan right (weight 4, 80), zai/zhai wrong (weight 2): 320 / 6
    assert d["vcmrt"]["habitual"]["1"] == pytest.approx(320 / 6)
    assert d["dam"]["habitual"]["overall"]["mean"] == pytest.approx(75.0)
    printed = capsys.readouterr().out
    assert "Table 1" in printed and "92.9" in printed and "53.3" in printed


def test_score_rejects_bad_rows_with_exit_2(tmp_path, capsys):
    src = tmp_path / "bad.csv"
    src.write_text(RESPONSES + "ann,vcmrt,i3,habitual,1,ban,dan,ban,101,\n", encoding="utf-8")
    out = tmp_path / "scores.json"
    assert main(["eval", "score", str(src), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "line 6, column rating" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_objective_trajectory_and_machine(tmp_path, capsys):
    anim = animate("八百标兵", rate=190.0)
    pts = tmp_path / "points.csv"
    with open(pts, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "t", "upper_lip_mm", "lower_lip_mm", "width_mm"])
        for i in range(anim.n_frames):
            w.writerow([i, anim.t[i], anim.upper_lip[i], anim.lower_lip[i], anim.width[i]])
    (tmp_path / "truth.json").write_text(json.dumps({"text": "八百标兵", "rate": 190.0}), encoding="utf-8")
    out = tmp_path / "objective.json"
    assert main(["eval", "objective", "--tracks", str(pts), "--machine", "--items", "ba/da,zai/zhai",
                 "--n-double", "1", "--n-triple", "0", "--rates", "habitual=190", "--tokens", "2",
                 "-o", str(out)]) == 0
    d = json.loads(out.read_text())
    # the same text, rate and profile as the "tracked" curves: identical after alignment
    assert d["trajectory"]["lip_vertex_error_mm"] == pytest.approx(0.0, abs=1e-9)
    assert d["trajectory"]["correlation"]["lower_lip"] == pytest.approx(1.0)
    assert set(d["machine_vcmrt"]["vcmrt"]["habitual"]) == {"1", "2"}
    assert len(d["machine_vcmrt"]["items"]) == 3
    assert "hardest items" in capsys.readouterr().out


def test_objective_needs_something_to_do(capsys):
    assert main(["eval", "objective"]) == 2
    assert "--tracks" in capsys.readouterr().err


def test_make_a_small_study(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["eval", "make", "-o", str(out), "--items", "ban/dan", "--n-double", "0", "--n-triple", "0",
                 "--rates", "fast=286", "--seed", "7"]) == 0
    assert (out / "index.html").is_file() and (out / "study-data.js").is_file()
    # VCMRT ref + 2 members, DAM ref + synthetic; the same again for the practice trial of each test
    assert len(list((out / "stimuli").glob("*.mp4"))) == 2 * (3 + 2)
    printed = capsys.readouterr().out
    assert "study seed 7" in printed and "(2 practice)" in printed and "page in en" in printed
    assert main(["eval", "make", "-o", str(out), "--items", "ban/dan", "--rates", "fast=286"]) == 2
    assert main(["eval", "make", "-o", str(tmp_path / "x"), "--items", "ban-dan"]) == 2


@pytest.mark.parametrize("args, needle", [(["--lang", "fr"], "unknown interface language 'fr'; use one of en"),
                                          (["--lang", ""], "unknown interface language"),
                                          (["--practice", "4"], "practice trials per test must be a whole "
                                                                "number 0-3")])
def test_make_refuses_a_bad_language_or_practice_in_one_line(tmp_path, capsys, args, needle):
    out = tmp_path / "study"
    assert main(["eval", "make", "-o", str(out), "--items", "ban/dan", "--n-double", "0", "--n-triple", "0",
                 "--rates", "fast=286", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lipcal: error: ") and needle in err[0], err
    assert list(tmp_path.iterdir()) == []                     # nothing rendered, nothing left


def test_objective_tracks_a_video(tmp_path):
    from lipcal.synth.render import render_video

    anim = animate("八百标兵", rate=190.0)
    video = tmp_path / "video.mp4"
    res = render_video(anim, video, size=(640, 480))
    (tmp_path / "truth.json").write_text(json.dumps({"text": "八百标兵", "rate": 190.0,
                                                    "mm_per_px": res.mm_per_px}), encoding="utf-8")
    out = tmp_path / "objective.json"
    assert main(["eval", "objective", "--video", str(video), "-o", str(out)]) == 0
    d = json.loads(out.read_text())["trajectory"]
    assert d["mm_per_px"] == pytest.approx(res.mm_per_px)      # the scale from truth.json
    assert d["text"] == "八百标兵" and d["rate"] == 190.0
    # the tracker follows the rendered lips: lower-lip gestures of ~6 mm against its sub-mm error
    assert d["correlation"]["lower_lip"] > 0.8
    assert d["lip_vertex_error_mm"] < 2.0
