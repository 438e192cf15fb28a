"""Same seed, same output (``lipcal fit --seed``, ``lipcal synth``), and ``lipcal fit`` on bad input."""

import hashlib
import json

import numpy as np
import pytest

from .conftest import assert_user_error, lipcal


def _profile_without_clock(path):
    d = json.loads(path.read_text(encoding="utf-8"))
    d.get("provenance", {}).pop("created", None)      # the wall-clock time of the run, by design
    return d


def test_fit_same_seed_same_profile(corpus, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for out in (a, b):
        run = lipcal("fit", corpus["base"], "--text", "八百标兵奔北坡", "-o", out, "--seed", "3")
        assert run.rc == 0, run.stderr[-1500:]
    assert _profile_without_clock(a) == _profile_without_clock(b)
    assert lipcal("profile", "check", a).rc == 0


def _frames_digest(folder):
    h = hashlib.sha256()
    for png in sorted(folder.glob("frame_*.png")):
        h.update(png.read_bytes())
    return h.hexdigest()


def _decoded(path):
    import av

    with av.open(str(path)) as c:
        return np.stack([f.to_ndarray(format="rgb24").astype(np.int16) for f in c.decode(video=0)])


def _synth_three(tmp_path, size, runs=(("a", "5"), ("b", "5"), ("c", "6"))):
    # 320x240: at 160x120 PyAV's libx264 output was seen to differ between processes (see the report)
    args = ["synth", "--text", "八百", "--size", size, "--head-motion", "2", "--noise", "3"]
    outs = {}
    for name, seed in runs:
        d = tmp_path / f"{size}_{name}"
        d.mkdir()
        run = lipcal(*args, "--seed", seed, "-o", d / "v.mp4", "--curves", d / "c.csv", "--arkit", d / "k.csv",
                     "--cues", d / "q.json", "--png", d / "png")
        assert run.rc == 0, run.stderr
        outs[name] = d
    return outs


def test_synth_same_seed_same_output(tmp_path):
    outs = _synth_three(tmp_path, "320x240")
    for f in ("c.csv", "k.csv", "q.json"):
        assert (outs["a"] / f).read_bytes() == (outs["b"] / f).read_bytes()
    # Curves do not depend on the render seed; the pictures (noise, head motion) do.
    assert (outs["a"] / "c.csv").read_bytes() == (outs["c"] / "c.csv").read_bytes()
    # The rendered frames are the same to the bit for the same seed ...
    da, db, dc = (_frames_digest(outs[n] / "png") for n in "abc")
    assert da == db and da != dc
    # ... and each video is those frames to within the H.264 encoder's error. libx264 here is
    # not bit-reproducible from process to process (the same frames decoded 0.9 levels apart
    # on average, about half the runs, at 320x240), so the videos of one seed are compared
    # through their frames: each within 5 levels on average (crf 23 smooths away most of the
    # sensor noise, sd 3, whose mean absolute value is 2.4 levels; measured 3.45), while
    # another seed's video is about 10.7 levels from them.
    import cv2

    frames = np.stack([cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB).astype(np.int16)
                       for p in sorted((outs["a"] / "png").glob("frame_*.png"))])
    va, vb, vc = (_decoded(outs[n] / "v.mp4") for n in "abc")
    assert va.shape == vb.shape == vc.shape == frames.shape
    err_a, err_b, other = (np.abs(v - frames).mean() for v in (va, vb, vc))
    assert err_a < 5 and err_b < 5 and other > 2 * max(err_a, err_b), (err_a, err_b, other)


# --------------------------------------------------------------- fit's bad input
@pytest.mark.parametrize("case, needles", [
    ("empty", ("empty",)), ("truncated_50", ("video",)), ("random", ("not a readable video",)),
])
def test_fit_refuses_a_file_that_is_not_a_video(corpus, sentinel, case, needles):
    assert_user_error(lipcal("fit", corpus[case], "--text", "八百标兵奔北坡", "-o", sentinel), *needles)
    assert sentinel.read_bytes() == b"previous result\n"


def test_fit_without_audio_or_text_says_give_text(corpus, sentinel):
    assert_user_error(lipcal("fit", corpus["video_only"], "-o", sentinel), "no audio", "--text", "--utterances")
    assert sentinel.read_bytes() == b"previous result\n"


def test_fit_one_frame_is_not_enough(corpus, sentinel):
    line = assert_user_error(lipcal("fit", corpus["one_frame"], "--text", "八百", "-o", sentinel))
    assert any(w in line for w in ("frame", "gesture", "too short", "not enough")), line
    assert sentinel.read_bytes() == b"previous result\n"
