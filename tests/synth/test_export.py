"""Curve exports: per-frame CSV, ARKit blendshapes in Live Link Face's layout, Rhubarb cues."""

import csv
import json
import re

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.synth import animate
from lipcal.synth import visemes as vz
from lipcal.synth.export import (
    ARKIT_NAMES,
    LIVE_LINK_ROTATIONS,
    arkit_weights,
    mouth_cues,
    write_arkit_csv,
    write_curves_csv,
    write_rhubarb_json,
)

TEXT = "八百标兵奔北坡，炮兵并排北边跑。五女。飞"

# Apple's ARFaceAnchor.BlendShapeLocation names (camelCase), for checking the 52 columns
APPLE = """eyeBlinkLeft eyeLookDownLeft eyeLookInLeft eyeLookOutLeft eyeLookUpLeft eyeSquintLeft eyeWideLeft
eyeBlinkRight eyeLookDownRight eyeLookInRight eyeLookOutRight eyeLookUpRight eyeSquintRight eyeWideRight
jawForward jawLeft jawRight jawOpen mouthClose mouthFunnel mouthPucker mouthLeft mouthRight mouthSmileLeft
mouthSmileRight mouthFrownLeft mouthFrownRight mouthDimpleLeft mouthDimpleRight mouthStretchLeft
mouthStretchRight mouthRollLower mouthRollUpper mouthShrugLower mouthShrugUpper mouthPressLeft mouthPressRight
mouthLowerDownLeft mouthLowerDownRight mouthUpperUpLeft mouthUpperUpRight browDownLeft browDownRight
browInnerUp browOuterUpLeft browOuterUpRight cheekPuff cheekSquintLeft cheekSquintRight noseSneerLeft
noseSneerRight tongueOut""".split()


@pytest.fixture(scope="session")
def anim():
    return animate(TEXT, rate=190)


@pytest.fixture(scope="session")
def files(anim, tmp_path_factory):
    d = tmp_path_factory.mktemp("curves")
    write_curves_csv(anim, d / "c.csv")
    write_arkit_csv(anim, d / "a.csv")
    write_rhubarb_json(anim, d / "r.json", sound_file="speech.wav")
    return d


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


def test_arkit_csv_is_live_link_face_layout(anim, files):
    lines = (files / "a.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:2] == ["Timecode", "BlendShapeCount"]
    shapes = header[2:2 + 52]
    assert [s[0].lower() + s[1:] for s in shapes] == [n for n in shapes_in_llf_order()]
    assert sorted(s[0].lower() + s[1:] for s in shapes) == sorted(APPLE)
    assert tuple(header[54:]) == LIVE_LINK_ROTATIONS
    assert len(lines) == anim.n_frames + 1
    codes = []
    for line in lines[1:]:
        cells = line.split(",")
        assert len(cells) == len(header) and cells[1] == "61"
        assert re.fullmatch(r"\d\d:\d\d:\d\d:\d\d\.\d\d\d", cells[0])
        values = np.array(cells[2:], dtype=float)
        assert np.all((values >= 0) & (values <= 1))
        codes.append(cells[0])
    assert codes[0] == "00:00:00:00.000" and codes[31] == "00:00:01:01.000"
    assert len(set(codes)) == len(codes)


def shapes_in_llf_order():
    return [s[0].lower() + s[1:] for s in ARKIT_NAMES]


def test_arkit_drives_the_mouth_only(anim, files):
    rows = list(csv.DictReader((files / "a.csv").read_text().splitlines()))
    driven = set(arkit_weights(anim))
    assert {"JawOpen", "MouthClose", "MouthFunnel", "MouthPucker", "MouthStretchLeft", "MouthUpperUpLeft",
            "MouthLowerDownLeft", "MouthSmileLeft", "MouthPressLeft", "MouthRollLower"} <= driven
    for name in ARKIT_NAMES:
        col = np.array([float(r[name]) for r in rows])
        if name in driven:
            continue
        assert np.all(col == 0.0), name
    for name in driven:
        if name.endswith("Left"):
            right = name[:-4] + "Right"
            assert [r[name] for r in rows] == [r[right] for r in rows]     # symmetric


def test_arkit_weights_follow_the_shapes(anim):
    w = arkit_weights(anim)
    frame = {}
    for s in anim.syllables:
        frame[s.text] = int(np.ceil(s.end * anim.fps)) - 1
    assert w["JawOpen"][frame["八"]] > 2 * w["JawOpen"][frame["兵"]]       # a opens more than ing
    assert w["MouthPucker"][frame["五"]] > 0.3 > w["MouthPucker"][frame["八"]]
    closure = anim.syllables[1]
    f = int(np.ceil(closure.initial_end * anim.fps)) - 1
    assert w["MouthPressLeft"][f] > 0                                     # b presses the lips
    fei = anim.syllables[-1]
    f = int(np.ceil(fei.initial_end * anim.fps)) - 1
    assert w["MouthRollLower"][f] > 0.3                                   # f tucks the lower lip
    assert w["MouthClose"].max() <= w["JawOpen"].max()
    assert np.all(w["MouthClose"] <= w["JawOpen"] + 1e-12)


def test_rhubarb_cues(anim, files):
    doc = json.loads((files / "r.json").read_text())
    assert set(doc) == {"metadata", "mouthCues"}
    assert doc["metadata"] == {"soundFile": "speech.wav", "duration": round(anim.duration, 2)}
    cues = doc["mouthCues"]
    assert cues[0]["start"] == 0.0 and cues[-1]["end"] == round(anim.duration, 2)
    for a, b in zip(cues, cues[1:]):
        assert a["end"] == b["start"] and a["value"] != b["value"]
    assert all(c["end"] > c["start"] and c["value"] in set("ABCDEFGHX") for c in cues)
    values = [c["value"] for c in cues]
    assert values[0] == "X" and values[-1] == "X" and values[1] == "A"   # rest, then b closed
    assert "F" in values and "G" in values                               # wu/nü puckered, f
    assert mouth_cues(anim) == cues


def test_outputs_are_byte_identical(anim, files, tmp_path):
    again = animate(TEXT, rate=190)
    write_curves_csv(again, tmp_path / "c.csv")
    write_arkit_csv(again, tmp_path / "a.csv")
    write_rhubarb_json(again, tmp_path / "r.json", sound_file="speech.wav")
    for name in ("c.csv", "a.csv", "r.json"):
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
