"""Rhubarb Lip Sync cues: the shapes, the restricted shape sets, the truncated duration, JSON and TSV.

The formats are checked against Rhubarb's own documentation and source
(https://github.com/DanielSWolf/rhubarb-lip-sync): README.adoc, "Output formats",
shows the output for a recording of 'Hi' in TSV and JSON; rhubarb/src/exporters/
json-exporter.cpp and tsv-exporter.cpp write them; rhubarb/src/audio/audio-clip.cpp
truncates the clip to whole centiseconds; rhubarb/src/animation/animation-rules.cpp
(getBasicShape) replaces an extended shape left out by G -> A, H -> C, X -> A.
"""

import json
import re

import pytest

from lipcal.errors import ParameterError
from lipcal.synth import animate
from lipcal.synth.rhubarb import (
    BASIC_SHAPE_OF,
    format_rhubarb_json,
    format_rhubarb_tsv,
    mouth_cues,
    parse_extended_shapes,
    rhubarb_cues,
    rhubarb_json,
    rhubarb_tsv,
)

TEXT = "八百标兵奔北坡，炮兵并排北边跑。五女。飞来"

# README.adoc, "Output formats": the cues of a recording of 'Hi', its TSV and JSON, verbatim
HI_CUES = [{"start": 0.00, "end": 0.05, "value": "X"}, {"start": 0.05, "end": 0.27, "value": "D"},
           {"start": 0.27, "end": 0.31, "value": "C"}, {"start": 0.31, "end": 0.43, "value": "B"},
           {"start": 0.43, "end": 0.47, "value": "X"}]
HI_TSV = "0.00\tX\n0.05\tD\n0.27\tC\n0.31\tB\n0.43\tX\n0.47\tX\n"
HI_JSON = r"""{
  "metadata": {
    "soundFile": "C:\\Users\\Daniel\\Desktop\\av\\hi\\hi.wav",
    "duration": 0.47
  },
  "mouthCues": [
    { "start": 0.00, "end": 0.05, "value": "X" },
    { "start": 0.05, "end": 0.27, "value": "D" },
    { "start": 0.27, "end": 0.31, "value": "C" },
    { "start": 0.31, "end": 0.43, "value": "B" },
    { "start": 0.43, "end": 0.47, "value": "X" }
  ]
}
"""


@pytest.fixture(scope="module")
def anim():
    return animate(TEXT, rate=190)


def test_json_is_rhubarbs_documented_example():
    text = format_rhubarb_json(HI_CUES, duration=0.47, sound_file=r"C:\Users\Daniel\Desktop\av\hi\hi.wav")
    assert text == HI_JSON


def test_tsv_is_rhubarbs_documented_example():
    assert format_rhubarb_tsv(HI_CUES, duration=0.47) == HI_TSV
    # "its value is always a closed mouth (shape X or A, depending on your extendedShapes settings)"
    assert format_rhubarb_tsv(HI_CUES, duration=0.47, extended_shapes="GH").endswith("0.47\tA\n")


def test_duration_is_truncated_as_rhubarb_truncates_the_clip():
    a = animate("中国科大", rate=190)
    assert a.n_frames == 62 and a.duration == pytest.approx(2.0667, abs=1e-4)
    doc = json.loads(rhubarb_json(a))
    assert doc["metadata"]["duration"] == 2.06                 # not rounded up to 2.07: past the media
    assert doc["mouthCues"][-1]["end"] == 2.06
    assert all(c["end"] <= a.duration for c in doc["mouthCues"])
    assert rhubarb_tsv(a).splitlines()[-1] == "2.06\tX"


def test_cues_are_contiguous_and_in_rhubarbs_layout(anim):
    text = rhubarb_json(anim, sound_file="speech.wav")
    doc = json.loads(text)
    assert list(doc) == ["metadata", "mouthCues"] and list(doc["metadata"]) == ["soundFile", "duration"]
    cues = doc["mouthCues"]
    assert cues == mouth_cues(anim)
    assert cues[0]["start"] == 0.0 and cues[-1]["end"] == doc["metadata"]["duration"]
    for a, b in zip(cues, cues[1:]):
        assert a["end"] == b["start"] and a["value"] != b["value"]
    assert all(c["end"] > c["start"] and c["value"] in set("ABCDEFGHX") for c in cues)
    values = [c["value"] for c in cues]
    assert values[:2] == ["X", "A"] and values[-1] == "X"      # rest, then b closed, ..., rest
    assert {"F", "G", "H"} <= set(values)                      # wu/nü puckered, f, l
    # one cue per line, times with two decimals, as Rhubarb's JsonExporter writes them
    lines = [line for line in text.splitlines() if '"start"' in line]
    assert len(lines) == len(cues)
    assert all(re.fullmatch(r'    \{ "start": \d+\.\d\d, "end": \d+\.\d\d, "value": "[A-HX]" \},?', line)
               for line in lines)
    # the TSV holds the same cues: each start, then the end
    tsv = [line.split("\t") for line in rhubarb_tsv(anim).splitlines()]
    assert [(float(t), v) for t, v in tsv[:-1]] == [(c["start"], c["value"]) for c in cues]
    assert float(tsv[-1][0]) == cues[-1]["end"]


def _shape_at(cues):
    """The shape shown in each centisecond."""
    out = []
    for c in cues:
        out += [c["value"]] * (round(c["end"] * 100) - round(c["start"] * 100))
    return out


@pytest.mark.parametrize("extended", ["", "G", "H", "X", "GX", "HX", "GH"])
def test_a_restricted_shape_set_uses_rhubarbs_substitutes(anim, extended):
    full = _shape_at(mouth_cues(anim))
    cues = mouth_cues(anim, extended_shapes=extended)
    allowed = set("ABCDEF") | set(extended)
    assert {c["value"] for c in cues} <= allowed
    # cue by cue: the same timing, a shape left out replaced by its basic shape, equal neighbours merged
    assert _shape_at(cues) == [s if s in allowed else BASIC_SHAPE_OF[s] for s in full]
    assert all(a["value"] != b["value"] for a, b in zip(cues, cues[1:]))
    closed = rhubarb_tsv(anim, extended_shapes=extended).splitlines()[-1].split("\t")[1]
    assert closed == ("X" if "X" in extended else "A")


def test_extended_shapes_are_checked():
    assert parse_extended_shapes("hgx") == "GHX"
    for bad in ("ABC", "GHXZ", "I"):
        with pytest.raises(ParameterError, match="GHX"):
            parse_extended_shapes(bad)
    with pytest.raises(ParameterError, match="json, tsv"):
        rhubarb_cues(animate("八", rate=190), format="xml")


def test_sound_file_is_escaped_as_rhubarb_escapes_it():
    # escapeJsonString (rhubarb/src/tools/string-tools.cpp): quotes, backslashes and non-ASCII as \\uXXXX
    text = rhubarb_json(animate("八", rate=190), sound_file='语音 "1".wav')
    assert '"soundFile": "\\u8bed\\u97f3 \\"1\\".wav",' in text
    assert json.loads(text)["metadata"]["soundFile"] == '语音 "1".wav'
