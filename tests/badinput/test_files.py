"""Files that are not (whole) videos: refused with one line and exit 2; a previous output stays as it was."""

import pytest

from .conftest import assert_user_error, lipcal

# (case, words the message must hold: the problem named)
NOT_VIDEOS = [
    ("empty", ("empty",)),
    ("random", ("not a readable video",)),
    ("truncated_10", ("video",)),
    ("truncated_50", ("video",)),
    ("truncated_90", ("video",)),
]


@pytest.mark.parametrize("case, needles", NOT_VIDEOS)
def test_track_refuses_a_file_that_is_not_a_video(corpus, sentinel, case, needles):
    line = assert_user_error(lipcal("track", corpus[case], "-o", sentinel), corpus[case].name, *needles)
    assert "give" in line or "copy" in line        # ... and says what to do
    assert sentinel.read_bytes() == b"previous result\n"


@pytest.mark.parametrize("case", ["empty", "random", "truncated_50"])
def test_rate_refuses_a_file_that_is_not_a_video(corpus, case):
    assert_user_error(lipcal("rate", corpus[case]), corpus[case].name)


def test_png_named_mp4_is_refused_as_a_still_image(corpus, sentinel):
    # A still photograph is not a recording of speech: lipcal should say so rather than
    # write a one-row tracks file that no later step can use.
    assert_user_error(lipcal("track", corpus["png"], "-o", sentinel), "picture.mp4", "image")
    assert sentinel.read_bytes() == b"previous result\n"


def test_audio_only_file_track_refused_rate_measured(corpus, sentinel):
    assert_user_error(lipcal("track", corpus["audio_only"], "-o", sentinel), "no video track")
    assert sentinel.read_bytes() == b"previous result\n"
    # The speech rate needs only the audio: it is measured (7 syllables, 八百标兵奔北坡).
    run = lipcal("rate", corpus["audio_only"], "--json")
    assert run.rc == 0, run.stderr
    import json

    rep = json.loads(run.stdout)
    assert sum(u["syllables"] for u in rep["utterances"]) == 7


def test_video_without_audio(corpus):
    video = corpus["video_only"]
    line = assert_user_error(lipcal("rate", video), "no audio")
    assert "--text" in line and "--rates" in line       # the two ways out are named
    import json

    # With the transcript: 7 syllables over the file's duration (no audio to time them).
    run = lipcal("rate", video, "--text", "八百标兵奔北坡", "--json")
    assert run.rc == 0, run.stderr
    rep = json.loads(run.stdout)
    assert [u["syllables"] for u in rep["utterances"]] == [7]
    # With the rate given: taken as it is.
    run = lipcal("rate", video, "--rates", "190", "--json")
    assert run.rc == 0, run.stderr
    assert [u["rate"] for u in json.loads(run.stdout)["utterances"]] == [190.0]
    # Tracking needs no audio.
    assert lipcal("track", video, "-o", video.with_suffix(".csv")).rc == 0


def test_missing_file(tmp_path, sentinel):
    assert_user_error(lipcal("track", tmp_path / "nope.mp4", "-o", sentinel), "nope.mp4", "no such file")
    assert sentinel.read_bytes() == b"previous result\n"
