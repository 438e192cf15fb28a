"""Tests of tools/make_sample_videos.py and of the committed sample videos."""

import csv
import json
from pathlib import Path

import av
import numpy as np
import pytest

from lipcal.profile import default_profile, load_profile
from lipcal.synth.render import POINT_NAMES, face_layout

ROOT = Path(__file__).resolve().parents[1]
HEADER = (["frame", "t"] + [f"{n}_{c}" for n in POINT_NAMES for c in ("x", "y")]
          + ["head_dx", "head_dy", "upper_lip_mm", "lower_lip_mm", "width_mm"])
TRUTH_KEYS = {"rate", "text", "fps", "size", "mm_per_px", "profile", "regions", "utterances", "syllables",
              "gestures", "measured", "render"}


def _load_tool():
    import tools.make_sample_videos

    return tools.make_sample_videos


@pytest.fixture(scope="module")
def tool():
    return _load_tool()


@pytest.fixture(scope="module")
def small(tool, tmp_path_factory):
    """A short, small 'fast' sample (320x240, 2 s) made by the tool into a temporary folder."""
    out = tmp_path_factory.mktemp("samples")
    profile = tool.sample_profile()
    folder, result = tool.make_one("fast", 286.0, 3, out, profile=profile, size=(320, 240), seconds=2.0)
    return folder, result, profile


def _rows(path):
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        return header, np.array([[float(v) for v in row] for row in reader])


def test_sample_profile_is_not_the_default(tool):
    p, d = tool.sample_profile(), default_profile()
    assert p.strategy.label == "keep_velocity"
    for region in ("upper_lip", "lower_lip"):
        a, b = p.region(region), d.region(region)
        for name in ("xi", "wn", "s_ref", "v_ref"):
            # at least 10% away from the default, so fitting the default cannot pass by accident
            assert abs(getattr(a, name).mean / getattr(b, name).mean - 1) > 0.1, (region, name)
        assert abs(a.force.slope_at(250.0) / b.force.slope_at(250.0) - 1) > 0.1


def test_small_sample_files(small):
    folder, result, profile = small
    assert sorted(p.name for p in folder.iterdir()) == ["points.csv", "truth.json", "video.mp4"]
    truth = json.loads((folder / "truth.json").read_text("utf-8"))
    assert TRUTH_KEYS <= set(truth)
    assert truth["rate"] == 286.0 and truth["fps"] == 30.0 and truth["size"] == [320, 240]
    assert truth["mm_per_px"] == pytest.approx(face_layout((320, 240)).mm_per_px)
    assert truth["profile"] == profile.to_dict()
    for region in ("upper_lip", "lower_lip"):
        k = profile.kinematics(region, 286.0)
        r = truth["regions"][region]
        assert r["xi"] == pytest.approx(k.xi) and r["wn"] == pytest.approx(k.wn, rel=1e-6)
        assert r["s"] == pytest.approx(k.s, rel=1e-5) and r["v"] == pytest.approx(k.v, rel=1e-6)
        assert r["force_per_mass"] == pytest.approx(k.force_per_mass, rel=1e-9)
    assert truth["render"] == {"head_motion_px": 3.0, "noise_sd": 2.5, "crf": 23, "seed": truth["render"]["seed"],
                               "audio": True}
    with av.open(str(folder / "video.mp4")) as c:
        assert len(c.streams.audio) == 1
        n_video = sum(1 for _ in c.decode(video=0))
    header, rows = _rows(folder / "points.csv")
    assert header == HEADER
    assert len(rows) == n_video == result.n_frames == 60
    np.testing.assert_array_equal(rows[:, 0], np.arange(60))
    np.testing.assert_allclose(rows[:, 1], np.arange(60) / 30.0, atol=1e-6)


def test_points_agree_with_truth_curves(small):
    folder, result, _ = small
    truth = json.loads((folder / "truth.json").read_text("utf-8"))
    _, rows = _rows(folder / "points.csv")
    pts = rows[:, 2:14].reshape(-1, 6, 2)
    head = rows[:, 14:16]
    np.testing.assert_allclose(pts, result.points, atol=1e-4)          # 4 decimals in the CSV
    face = pts - head[:, None, :]
    rest = face[0]                                                      # frame 0 is in the lead-in rest
    assert rows[0, 16:19] == pytest.approx([0, 0, 0])
    d_mm = (face - rest) * truth["mm_per_px"]
    # the muscle model meets the requested curves within 0.05 mm (tests/test_synth_muscles.py)
    np.testing.assert_allclose(-d_mm[:, 3, 1], rows[:, 16], atol=0.05)
    np.testing.assert_allclose(-d_mm[:, 2, 1], rows[:, 16], atol=0.05)
    np.testing.assert_allclose(d_mm[:, 4, 1], rows[:, 17], atol=0.05)
    np.testing.assert_allclose(d_mm[:, 5, 1], rows[:, 17], atol=0.05)
    np.testing.assert_allclose(d_mm[:, 1, 0] - d_mm[:, 0, 0], rows[:, 18], atol=0.05)
    assert np.abs(head).max() == pytest.approx(3.0, abs=1e-3)


def test_truth_timing_and_measured(small, tool):
    folder, _, _ = small
    truth = json.loads((folder / "truth.json").read_text("utf-8"))
    syl = truth["syllables"]
    assert [s["index"] for s in syl] == list(range(len(syl)))
    for u in truth["utterances"]:
        assert u["rate"] == pytest.approx(60 * u["syllables"] / (u["end"] - u["start"]))
    assert sum(u["syllables"] for u in truth["utterances"]) == len(syl)
    steps = [abs(g["target"] - g["start_target"]) for g in truth["gestures"]
             if g["region"] == "lower_lip" and g["kind"] == "opening"]
    assert truth["measured"]["lower_lip"]["s"] == pytest.approx(np.mean(steps))


def test_concatenated_utterances_are_a_pause_apart(tool):
    anim = tool.make_animation(tool.sample_profile(), 286.0, 2)
    utts = tool.utterances(anim)
    assert len(utts) == 2
    assert utts[1]["start"] - utts[0]["end"] == pytest.approx(2 * tool.REST_S, abs=1.5 / anim.fps)
    assert anim.t[-1] == pytest.approx((anim.n_frames - 1) / anim.fps)
    assert [s.index for s in anim.syllables] == list(range(28))


def test_deterministic(tool, tmp_path):
    profile = tool.sample_profile()
    a, _ = tool.make_one("slow", 117.0, 1, tmp_path / "a", profile=profile, size=(160, 120), seconds=1.0)
    b, _ = tool.make_one("slow", 117.0, 1, tmp_path / "b", profile=profile, size=(160, 120), seconds=1.0)
    for name in ("points.csv", "truth.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes()


@pytest.mark.parametrize("label, rate", [("slow", 117.0), ("habitual", 190.0), ("fast", 286.0)])
def test_committed_sample_videos(sample_videos, label, rate):
    folder = sample_videos / label
    truth = json.loads((folder / "truth.json").read_text("utf-8"))
    assert truth["rate"] == rate and truth["size"] == [640, 480] and truth["fps"] == 30.0
    header, rows = _rows(folder / "points.csv")
    assert header == HEADER and len(rows) == truth["n_frames"]
    assert 8.0 <= len(rows) / 30.0 <= 13.0
    with av.open(str(folder / "video.mp4")) as c:
        vs = c.streams.video[0]
        assert (vs.codec_context.width, vs.codec_context.height) == (640, 480)
        assert vs.codec_context.name == "h264" and vs.frames == len(rows)
        assert c.streams.audio[0].codec_context.name == "aac"
    assert (folder / "video.mp4").stat().st_size < 2_000_000
    assert load_profile(sample_videos / "profile.json").to_dict() == truth["profile"]
