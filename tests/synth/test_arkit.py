"""ARKit blendshapes in Live Link Face's CSV: the columns, the labial-only shapes, the timecode.

The layout and the timecode are checked against what reads them: Epic's Live Link
Face Importer for Unreal (LiveLinkFaceImporterFactory.cpp: first columns ``Timecode``
and ``BlendShapeCount``, the timecode "hh:mm:ss:frame.zzz" with fractional frames,
the rate inferred as 60 when a frame number exceeds 30, else 30), and a Live Link
Face recording's timecode as a reader of them quotes it, ``07:44:57:02.944``
(github.com/WaterS-MoYu/Maya-Live-Link-CSV-Import, README: "Apple LiveLinkFace App
HH:MM:SS:Frame.MS format (like 07:44:57:02.944)").
"""

import csv
import re

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.synth import animate
from lipcal.synth.arkit import (
    ARKIT_NAMES,
    LIVE_LINK_ROTATIONS,
    arkit_csv,
    arkit_weights,
    labial_frames,
    parse_timecode,
    timecodes,
)

TEXT = "八百标兵奔北坡，炮兵并排北边跑。五女。飞"
LABIAL_SHAPES = ("MouthPressLeft", "MouthPressRight", "MouthRollLower", "MouthRollUpper")

# Apple's ARFaceAnchor.BlendShapeLocation names (camelCase), for checking the 52 columns
APPLE = """eyeBlinkLeft eyeLookDownLeft eyeLookInLeft eyeLookOutLeft eyeLookUpLeft eyeSquintLeft eyeWideLeft
eyeBlinkRight eyeLookDownRight eyeLookInRight eyeLookOutRight eyeLookUpRight eyeSquintRight eyeWideRight
jawForward jawLeft jawRight jawOpen mouthClose mouthFunnel mouthPucker mouthLeft mouthRight mouthSmileLeft
mouthSmileRight mouthFrownLeft mouthFrownRight mouthDimpleLeft mouthDimpleRight mouthStretchLeft
mouthStretchRight mouthRollLower mouthRollUpper mouthShrugLower mouthShrugUpper mouthPressLeft mouthPressRight
mouthLowerDownLeft mouthLowerDownRight mouthUpperUpLeft mouthUpperUpRight browDownLeft browDownRight
browInnerUp browOuterUpLeft browOuterUpRight cheekPuff cheekSquintLeft cheekSquintRight noseSneerLeft
noseSneerRight tongueOut""".split()


@pytest.fixture(scope="module")
def anim():
    return animate(TEXT, rate=190)


def unreal_seconds(code):
    """What Unreal's importer makes of a timecode, given the rate it inferred (ParseTimecode, InferFrameRate)."""
    h, m, s, frames = code.split(":")
    return int(h) * 3600 + int(m) * 60 + int(s), float(frames)


def unreal_times(codes):
    rate = 60 if any(unreal_seconds(c)[1] > 30.0 for c in codes) else 30
    return np.array([secs + frames / rate for secs, frames in map(unreal_seconds, codes)])


def test_csv_is_live_link_face_layout(anim):
    lines = arkit_csv(anim).splitlines()
    header = lines[0].split(",")
    assert header[:2] == ["Timecode", "BlendShapeCount"]
    shapes = header[2:2 + 52]
    assert tuple(shapes) == ARKIT_NAMES
    assert sorted(s[0].lower() + s[1:] for s in shapes) == sorted(APPLE)
    assert tuple(header[54:]) == LIVE_LINK_ROTATIONS
    assert len(lines) == anim.n_frames + 1
    for line in lines[1:]:
        cells = line.split(",")
        assert len(cells) == len(header) and cells[1] == "61"
        assert re.fullmatch(r"\d\d:\d\d:\d\d:\d\d\.\d\d\d", cells[0])
        values = np.array(cells[2:], dtype=float)
        assert np.all((values >= 0) & (values <= 1))


def test_arkit_drives_the_mouth_only(anim):
    rows = list(csv.DictReader(arkit_csv(anim).splitlines()))
    driven = set(arkit_weights(anim))
    assert {"JawOpen", "MouthClose", "MouthFunnel", "MouthPucker", "MouthStretchLeft", "MouthUpperUpLeft",
            "MouthLowerDownLeft", "MouthSmileLeft", "MouthPressLeft", "MouthRollLower"} <= driven
    for name in ARKIT_NAMES:
        if name not in driven:
            assert all(float(r[name]) == 0.0 for r in rows), name
    for name in driven:
        if name.endswith("Left"):
            right = name[:-4] + "Right"
            assert [r[name] for r in rows] == [r[right] for r in rows]     # symmetric


def test_arkit_weights_follow_the_shapes(anim):
    w = arkit_weights(anim)
    frame = {s.text: int(np.ceil(s.end * anim.fps)) - 1 for s in anim.syllables}
    assert w["JawOpen"][frame["八"]] > 2 * w["JawOpen"][frame["兵"]]       # a opens more than ing
    assert w["MouthPucker"][frame["五"]] > 0.3 > w["MouthPucker"][frame["八"]]
    closure = anim.syllables[1]
    assert w["MouthPressLeft"][int(np.ceil(closure.initial_end * anim.fps)) - 1] > 0   # b presses the lips
    fei = anim.syllables[-1]
    assert w["MouthRollLower"][int(np.ceil(fei.initial_end * anim.fps)) - 1] > 0.3    # f tucks the lower lip
    assert np.all(w["MouthClose"] <= w["JawOpen"] + 1e-12)


def test_press_and_roll_only_inside_labial_segments(anim):
    # 中国科大 has no b p m f: its lips close at rest after the last syllable, with no press or roll
    w = arkit_weights(animate("中国科大", rate=190))
    for name in LABIAL_SHAPES:
        assert np.all(w[name] == 0.0), name
    # elsewhere they are 0 outside the b p m f segments (the rest closures between phrases included) ...
    w, inside = arkit_weights(anim), labial_frames(anim)
    for name in LABIAL_SHAPES:
        assert np.all(w[name][~inside] == 0.0), name
    # ... and still drive the closures: each b p m presses, f rolls the lower lip
    for k, syl in enumerate(anim.syllables):
        span = inside & (anim.t < syl.initial_end) & (anim.t >= (anim.syllables[k - 1].end if k else 0.0))
        if syl.initial in ("b", "p", "m"):
            assert w["MouthPressLeft"][span].max() > 0.5, syl.text
        elif syl.initial == "f":
            assert w["MouthRollLower"][span].max() > 0.3, syl.text
    # the segment starts at the closing target, which leads the acoustic onset
    first = anim.syllables[0]
    assert inside[int(np.floor(first.start * anim.fps)) - 1]


def test_timecode_as_live_link_face_writes_it():
    # frame and thousandths of a frame within the second: a recording's timecode reads back as written
    assert timecodes(1, 60.0, start="07:44:57:02.944") == ["07:44:57:02.944"]
    codes = timecodes(33, 30.0)
    assert codes[:2] == ["00:00:00:00.000", "00:00:00:01.000"] and codes[31] == "00:00:01:01.000"
    assert timecodes(2, 30.0, start="10:00:00:00") == ["10:00:00:00.000", "10:00:00:01.000"]
    assert timecodes(2, 30.0, start="23:59:59:29.5") == ["23:59:59:29.500", "00:00:00:00.500"]   # wraps at 24 h


@pytest.mark.parametrize("fps", [24.0, 25.0, 29.97, 30.0, 50.0, 60.0])
@pytest.mark.parametrize("start", [None, "10:00:00:00", "07:44:57:02.944"])
def test_unreals_importer_reads_the_frame_times(fps, start):
    a = animate("八百标兵", rate=190, fps=fps)
    codes = [line.split(",")[0] for line in arkit_csv(a, start_timecode=start).splitlines()[1:]]
    rate = 60 if fps > 30 else 30
    t0 = 0.0 if start is None else parse_timecode(start, rate=rate) / 1000 / rate
    # to the thousandth of a timecode frame the file holds
    np.testing.assert_allclose(unreal_times(codes) - t0, a.t, atol=0.5e-3 / rate + 1e-9)


@pytest.mark.parametrize("bad", ["25:00:00:00", "10:00:00", "10:00:60:00", "10:00:00:30", "aa:bb:cc:dd",
                                 "10:00:00;00", "10:00:00:00.1234", "", "1:2:3:4"])
def test_a_timecode_that_does_not_parse_is_refused(bad):
    with pytest.raises(ParameterError, match="HH:MM:SS:FF"):
        arkit_csv(animate("八", rate=190), start_timecode=bad)


def test_a_60_fps_timecode_takes_frames_up_to_59():
    assert timecodes(1, 60.0, start="10:00:00:45") == ["10:00:00:45.000"]
    with pytest.raises(ParameterError, match="FF < 30"):
        timecodes(1, 30.0, start="10:00:00:45")
