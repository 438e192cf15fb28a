"""Tests of lipcal.tracking.video: streamed frames, timestamps, rotation, VFR, audio and bad files."""

from fractions import Fraction

import av
import numpy as np
import pytest

from lipcal.errors import NoAudioError, VideoError
from lipcal.tracking.video import iter_frames, probe, read_audio, write_video


def _pattern(i, h=48, w=64):
    img = np.zeros((h, w, 3), np.uint8)
    img[:8, :16] = 255                      # a bright block at the top-left: shows rotation
    img[20:28, 20 + i % 30:28 + i % 30] = 128
    return img


@pytest.fixture(scope="session")
def clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("video") / "clip.mp4"
    write_video(path, (_pattern(i) for i in range(24)), fps=24.0, crf=10)
    return path


def test_probe_and_frames(clip):
    info = probe(clip)
    assert (info.width, info.height, info.n_frames, info.rotation) == (64, 48, 24, 0)
    assert info.fps == pytest.approx(24.0)
    assert info.duration == pytest.approx(1.0, abs=1e-6)
    assert not info.has_audio and not info.vfr
    frames = list(iter_frames(clip))
    assert [f.index for f in frames] == list(range(24))
    np.testing.assert_allclose([f.t for f in frames], np.arange(24) / 24.0, atol=1e-6)
    assert frames[0].image.shape == (48, 64, 3)
    # H.264 at crf 10 keeps the pattern within a few grey levels.
    assert np.abs(frames[5].image.astype(int) - _pattern(5)).mean() < 3


def test_gray_frames_give_colour_on_demand(clip):
    f = next(iter_frames(clip, gray=True))
    assert f.image.shape == (48, 64) and f.bgr().shape == (48, 64, 3)
    assert abs(int(f.bgr()[2, 2].mean()) - 255) < 8


def test_stop(clip):
    assert len(list(iter_frames(clip, stop=5))) == 5


def _encode(path, frames, *, rate=24, rotation=None, pts=None, time_base=None, audio=None):
    c = av.open(str(path), "w")
    s = c.add_stream("libx264", rate=rate)
    s.width, s.height, s.pix_fmt = frames[0].shape[1], frames[0].shape[0], "yuv420p"
    if time_base is not None:
        s.time_base = time_base
    if rotation is not None:
        s.set_display_rotation(rotation)
    a = None
    if audio is not None:
        a = c.add_stream("pcm_s16le", rate=audio[1])
        a.layout = "mono"
    for i, img in enumerate(frames):
        vf = av.VideoFrame.from_ndarray(img, format="bgr24")
        if pts is not None:
            vf.pts, vf.time_base = pts[i], time_base
        for p in s.encode(vf):
            c.mux(p)
    for p in s.encode():
        c.mux(p)
    if a is not None:
        samples = (np.clip(audio[0], -1, 1) * 32767).astype(np.int16).reshape(1, -1)
        af = av.AudioFrame.from_ndarray(samples, format="s16", layout="mono")
        af.sample_rate, af.pts = audio[1], 0
        for p in a.encode(af):
            c.mux(p)
        for p in a.encode():
            c.mux(p)
    c.close()


def test_rotation_applied(tmp_path):
    # Display matrix rotation of 90 degrees counterclockwise (a phone held upright):
    # frames come out as np.rot90 of the stored picture, as ffmpeg's autorotate shows them.
    path = tmp_path / "rot.mkv"
    _encode(path, [_pattern(0)] * 3, rotation=90)
    info = probe(path)
    assert info.rotation == 90 and (info.width, info.height) == (48, 64)
    img = next(iter_frames(path)).image
    assert img.shape == (64, 48, 3)
    expect = np.rot90(_pattern(0), 1)
    assert np.abs(img.astype(int) - expect).mean() < 8


def test_variable_frame_rate_uses_timestamps(tmp_path):
    path = tmp_path / "vfr.mkv"
    pts = [0, 40, 80, 160, 200, 320, 360, 400]        # ms: gaps of 40, 80 and 120 ms
    _encode(path, [_pattern(i) for i in range(len(pts))], rate=25, pts=pts, time_base=Fraction(1, 1000))
    info = probe(path)
    assert info.vfr
    t = [f.t for f in iter_frames(path)]
    np.testing.assert_allclose(t, np.array(pts) / 1000.0, atol=1e-3)


def test_read_audio_resamples_to_mono(tmp_path):
    sr_in = 22050
    tt = np.arange(sr_in) / sr_in
    tone = 0.5 * np.sin(2 * np.pi * 440.0 * tt)
    path = tmp_path / "av.mkv"
    _encode(path, [_pattern(i) for i in range(24)], audio=(tone, sr_in))
    assert probe(path).has_audio
    x, sr = read_audio(path, sr=16000)
    assert sr == 16000 and x.dtype == np.float32
    assert x.size == pytest.approx(16000, abs=200)   # 1 s; the resampler's filter delay is a few ms
    spec = np.abs(np.fft.rfft(x[:16000] * np.hanning(min(16000, x.size))[: x[:16000].size]))
    peak = np.fft.rfftfreq(x[:16000].size, 1 / 16000)[np.argmax(spec)]
    assert peak == pytest.approx(440.0, abs=2.0)
    assert np.abs(x).max() == pytest.approx(0.5, abs=0.03)


def test_no_audio(clip):
    with pytest.raises(NoAudioError, match="no audio"):
        read_audio(clip)


@pytest.mark.parametrize("kind", ["random", "empty", "truncated", "truncated_faststart", "missing"])
def test_bad_files_raise_video_error(tmp_path, clip, rng, kind):
    path = tmp_path / f"{kind}.mp4"
    data = clip.read_bytes()
    if kind == "random":
        path.write_bytes(rng.bytes(4096))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "truncated_faststart":
        # moov (the index) before the data: the file opens, the frames run out.
        fs = tmp_path / "fs.mp4"
        c_in = av.open(str(clip))
        c_out = av.open(str(fs), "w", options={"movflags": "faststart"})
        s_out = c_out.add_stream_from_template(c_in.streams.video[0])
        for pkt in c_in.demux(c_in.streams.video[0]):
            if pkt.dts is None:
                continue
            pkt.stream = s_out
            c_out.mux(pkt)
        c_out.close()
        c_in.close()
        b = fs.read_bytes()
        path.write_bytes(b[: int(len(b) * 0.6)])
    for fn in (probe, lambda p: list(iter_frames(p))):
        with pytest.raises(VideoError) as err:
            fn(path)
        assert "\n" not in str(err.value)


def test_bgr_crop_matches_the_full_conversion(clip):
    # Converting only a region from the 4:2:0 planes must agree with FFmpeg's conversion of
    # the whole frame to within rounding and chroma interpolation (a few grey levels).
    f = list(iter_frames(clip, gray=True))[7]
    full = f.bgr()[13:41, 5:37].astype(int)
    crop = f.bgr_crop(5, 13, 37, 41).astype(int)
    assert crop.shape == full.shape
    assert np.abs(crop - full).mean() < 3
