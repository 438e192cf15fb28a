"""Curve exports: the per-frame CSV, the writers of every format, and ``lipcal synth``'s export options."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.synth import animate
from lipcal.synth import visemes as vz
from lipcal.synth.export import (
    arkit_csv,
    curves_csv,
    rhubarb_json,
    rhubarb_tsv,
    write_arkit_csv,
    write_curves_csv,
    write_rhubarb_json,
    write_rhubarb_tsv,
)

TEXT = "八百标兵奔北坡，炮兵并排北边跑。五女。飞"


@pytest.fixture(scope="session")
def anim():
    return animate(TEXT, rate=190)


@pytest.fixture(scope="session")
def files(anim, tmp_path_factory):
    d = tmp_path_factory.mktemp("curves")
    write_curves_csv(anim, d / "c.csv")
    write_arkit_csv(anim, d / "a.csv")
    write_rhubarb_json(anim, d / "r.json", sound_file="speech.wav")
    write_rhubarb_tsv(anim, d / "r.tsv", extended_shapes="GX")
    return d


def test_writers_write_the_formats_text(anim, files):
    assert (files / "c.csv").read_text(encoding="utf-8") == curves_csv(anim)
    assert (files / "a.csv").read_text(encoding="utf-8") == arkit_csv(anim)
    assert (files / "r.json").read_text(encoding="utf-8") == rhubarb_json(anim, sound_file="speech.wav")
    assert (files / "r.tsv").read_text(encoding="utf-8") == rhubarb_tsv(anim, extended_shapes="GX")


def test_curves_csv_round_trips(anim, files):
    rows = list(csv.DictReader((files / "c.csv").read_text(encoding="utf-8").splitlines()))
    assert list(rows[0]) == ["frame", "t", "upper_lip_mm", "lower_lip_mm", "width_mm", "protrusion_mm",
                             "viseme", "viseme_name"]
    assert len(rows) == anim.n_frames
    for col, arr in (("t", anim.t), ("upper_lip_mm", anim.upper_lip), ("lower_lip_mm", anim.lower_lip),
                     ("width_mm", anim.width), ("protrusion_mm", anim.protrusion)):
        # 4 decimals: half a unit in the last place is 5e-5 mm
        np.testing.assert_allclose([float(r[col]) for r in rows], arr, atol=5.001e-5)
    assert [int(r["viseme"]) for r in rows] == anim.viseme.tolist()
    assert all(vz.viseme_name(int(r["viseme"])) == r["viseme_name"] for r in rows)
    assert "-0.0000" not in (files / "c.csv").read_text()


def test_outputs_are_byte_identical(anim, files, tmp_path):
    again = animate(TEXT, rate=190)
    write_curves_csv(again, tmp_path / "c.csv")
    write_arkit_csv(again, tmp_path / "a.csv")
    write_rhubarb_json(again, tmp_path / "r.json", sound_file="speech.wav")
    write_rhubarb_tsv(again, tmp_path / "r.tsv", extended_shapes="GX")
    for name in ("c.csv", "a.csv", "r.json", "r.tsv"):
        assert (tmp_path / name).read_bytes() == (files / name).read_bytes()


def test_bad_input_leaves_no_file(tmp_path):
    target = tmp_path / "c.csv"
    target.write_text("old")
    with pytest.raises(ParameterError):
        write_curves_csv("not an animation", target)
    assert target.read_text() == "old"
    with pytest.raises(ParameterError):
        write_arkit_csv(animate("八", rate=190), tmp_path / "missing" / "a.csv")
    assert not (tmp_path / "missing").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.csv"]


# ------------------------------------------------------------ lipcal synth's export options
def synth(*args):
    from lipcal.cli import main

    return main(["synth", "--text", "中国科大", "--rate", "190", *map(str, args)])


def test_dash_writes_the_cues_to_standard_output(tmp_path, monkeypatch, capsysbinary):
    monkeypatch.chdir(tmp_path)
    assert synth("--cues", "-") == 0
    out, err = capsysbinary.readouterr()
    assert out.decode("utf-8") == rhubarb_json(animate("中国科大", rate=190))    # the export, nothing else
    assert b"standard output" in err                                              # the summary went to stderr
    assert list(tmp_path.iterdir()) == []                                         # no file named -
    assert synth("--cues", "-", "--cues-format", "tsv", "--extended-shapes", "") == 0
    out, _ = capsysbinary.readouterr()
    assert out.decode() == rhubarb_tsv(animate("中国科大", rate=190), extended_shapes="")
    assert synth("--curves", "-") == 0
    assert capsysbinary.readouterr().out.decode() == curves_csv(animate("中国科大", rate=190))
    assert synth("--arkit", "-", "--timecode", "10:00:00:00", "--curves", "c.csv") == 0
    out, err = capsysbinary.readouterr()
    assert out.decode() == arkit_csv(animate("中国科大", rate=190), start_timecode="10:00:00:00")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.csv"]


def test_cue_format_follows_the_name_unless_given(tmp_path, capsys):
    a = animate("中国科大", rate=190)
    assert synth("--cues", tmp_path / "c.tsv", "--cues", tmp_path / "c.tsv") == 0
    assert (tmp_path / "c.tsv").read_text() == rhubarb_tsv(a)
    assert synth("--cues", tmp_path / "c.txt", "--cues-format", "TSV") == 0
    assert (tmp_path / "c.txt").read_text() == rhubarb_tsv(a)
    assert synth("--cues", tmp_path / "c.json", "--extended-shapes", "GH") == 0
    assert {c["value"] for c in json.loads((tmp_path / "c.json").read_text())["mouthCues"]} <= set("ABCDEFGH")
    assert "-> " + str(tmp_path / "c.json") in capsys.readouterr().out


@pytest.mark.parametrize("args, needle", [
    (["--arkit", "a.csv", "--timecode", "25:61:00:00"], "HH:MM:SS:FF"),
    (["--arkit", "a.csv", "--timecode", "10:00:00:30"], "FF < 30"),
    (["--cues", "c.json", "--extended-shapes", "GHI"], "extended"),
    (["--cues", "c.json", "--cues-format", "xml"], "json, tsv"),
    (["--curves", "c.csv", "--timecode", "10:00:00:00"], "give --arkit"),
    (["--curves", "c.csv", "--extended-shapes", "GX"], "give --cues"),
    (["--curves", "-", "--cues", "-"], "standard output"),
    (["-o", "-"], "-o cannot write to standard output"),
    (["--gif", "-", "--curves", "c.csv"], "--gif cannot write to standard output"),
])
def test_bad_export_options_are_one_line_and_write_nothing(tmp_path, monkeypatch, capsys, args, needle):
    monkeypatch.chdir(tmp_path)
    assert synth("-o", "v.mp4", *args) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lipcal: error: ") and needle in lines[0], captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    assert not any(Path(tmp_path).iterdir())                    # no video rendered first, no half file
