"""Tests of the renderer (lipcal/synth/render.py), on small frames."""

import sys

import av
import cv2
import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.synth.render import (
    POINT_NAMES,
    demo_animation,
    face_layout,
    head_motion,
    polygon_coverage,
    render_frames,
    render_video,
    write_gif,
)

SIZE = (320, 240)


@pytest.fixture(scope="module")
def anim():
    return demo_animation(1.0)          # 30 frames: open at 0.2 s and 0.6 s, closed at 0, 0.4, 0.8 s


@pytest.fixture(scope="module")
def clean(anim):
    return list(render_frames(anim, size=SIZE))


def _rg(img):
    return img[..., 0].astype(float) - img[..., 1].astype(float)    # lips ~ 86, skin ~ 36


def test_frames_and_points(anim, clean):
    assert len(clean) == anim.n_frames
    lay = face_layout(SIZE)
    for fr in clean:
        assert fr.image.shape == (SIZE[1], SIZE[0], 3) and fr.image.dtype == np.uint8
        assert fr.points.shape == (6, 2) and np.all(np.isfinite(fr.points))
        np.testing.assert_array_equal(fr.head, 0.0)
    # rest frame: corners 50 mm apart, inner points together (lips closed)
    p0 = clean[0].points
    assert (p0[1, 0] - p0[0, 0]) * lay.mm_per_px == pytest.approx(50.0, abs=1e-6)
    np.testing.assert_allclose(p0[3], p0[4])
    # points move as the animation asks (the muscle model's tolerance 0.05 mm)
    for i in (6, 18):
        d = (clean[i].points - p0) * lay.mm_per_px
        assert -d[3, 1] == pytest.approx(anim.upper_lip[i], abs=0.05)
        assert d[4, 1] == pytest.approx(anim.lower_lip[i], abs=0.05)
        assert d[1, 0] - d[0, 0] == pytest.approx(anim.width[i], abs=0.05)


def test_lip_edges_are_where_the_points_say(clean):
    # The lip/skin boundary (halfway between lip and skin colour along the midline) lies
    # within 1 px of the outer points: the painted lips' edge is blurred by 0.35 mm
    # (0.4 px here) and the warp interpolates a 1 mm mesh; the upper point sits in the
    # Cupid's bow dip, whose blurred edge reads up to half a pixel high.
    for fr in clean[::3]:
        rg = _rg(fr.image)
        x = int(round(fr.points[2, 0]))
        col = rg[:, x]
        for k, first in ((2, True), (5, False)):
            y0 = int(fr.points[k, 1]) - 8
            seg = col[y0:y0 + 16]
            idx = np.nonzero(seg > 61)[0]
            j = idx[0] if first else idx[-1]
            if first:
                yc = y0 + j - 1 + (61 - seg[j - 1]) / (seg[j] - seg[j - 1])
            else:
                yc = y0 + j + (seg[j] - 61) / (seg[j] - seg[j + 1])
            assert yc == pytest.approx(fr.points[k, 1], abs=1.0)


def _half_blend(img, p, d, inside, outside):
    """Where the colour along ``p + s d`` (s in px, outward) is half-way from its value ``inside`` px in to
    its value ``outside`` px out: the edge of a blend of two colours (linear in the blend)."""
    s = np.arange(-inside, outside + 1e-9, 0.05)
    q = p + s[:, None] * d
    prof = cv2.remap(img.astype(np.float32), q[:, 0:1].astype(np.float32), q[:, 1:2].astype(np.float32),
                     cv2.INTER_LINEAR)[:, 0].astype(np.float64)
    lip, skin = prof[0], prof[-1]
    rel = ((prof - skin) @ (lip - skin)) / ((lip - skin) @ (lip - skin))
    j = int(np.nonzero(rel < 0.5)[0][0])
    return s[j - 1] + 0.05 * (rel[j - 1] - 0.5) / (rel[j - 1] - rel[j])


def test_painted_lips_edges_lie_on_the_truth_points():
    # The painted lips' edge (half the lip colour blended into the skin's) lies on the truth contour:
    # the outer points on the middle column within 0.3 px (measured 0.04-0.25: the upper point sits
    # in the Cupid's bow's dip, whose blurred edge reads a little high) and the corners along the
    # corner line within 0.45 px (measured 0.25-0.37: the contact line darkens the tip, so its
    # colour is no blend of two). OpenCV's anti-aliased fill, used before, painted the lips
    # 0.84-1.05 px fuller at the outer points and 0.56-0.67 px at the corners. 640x480, no noise or motion.
    frames = list(render_frames(demo_animation(0.5), size=(640, 480)))
    for fr in frames[::3]:
        p = fr.points
        u = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
        down = np.array([-u[1], u[0]])
        edges = [_half_blend(fr.image, p[2], -down, 4.0, 6.0), _half_blend(fr.image, p[5], down, 4.0, 6.0),
                 _half_blend(fr.image, p[0], -u, 4.0, 5.0), _half_blend(fr.image, p[1], u, 4.0, 5.0)]
        assert np.all(np.abs(edges[:2]) <= 0.3) and np.all(np.abs(edges[2:]) <= 0.45), (fr.index, np.round(edges, 2))


def test_edge_profile_is_half_on_the_boundary_also_at_a_tip():
    from lipcal.synth.render import edge_profile, polygon_distance

    tri = np.array([[5.0, 10.0], [30.0, 4.0], [30.0, 16.0]])       # a sharp tip at (5, 10)
    a = edge_profile(polygon_distance((20, 40), tri, margin=4.0), 1.0)
    assert a[10, 5] == pytest.approx(0.5, abs=1e-6)
    assert a[10, 4] < 0.5 < a[10, 6]
    assert a[10, 20] == pytest.approx(1.0, abs=1e-3) and a[0, 0] == 0.0


@pytest.mark.parametrize("y0, x0", [(10.0, 5.0), (10.25, 5.5), (10.4, 4.8), (10.5, 5.3), (10.9, 6.1)])
def test_polygon_coverage_is_the_area_inside(y0, x0):
    # A rectangle 20.5 px wide, 7.75 px tall at sub-pixel offsets: each pixel's value is the
    # share of its area inside, to the fine grid's 1/16 px (OpenCV's LINE_AA fill was off by
    # up to 0.7 px and in 0.5 px steps).
    w, h = 20.5, 7.75
    m = polygon_coverage((30, 40), [[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]])
    ys = np.arange(30)[:, None]
    xs = np.arange(40)[None, :]
    exact = (np.clip(np.minimum(ys + 0.5, y0 + h) - np.maximum(ys - 0.5, y0), 0, 1)
             * np.clip(np.minimum(xs + 0.5, x0 + w) - np.maximum(xs - 0.5, x0), 0, 1))
    # each edge to 1/16 px; a pixel two edges cross, to 1/8; plus the uint8 fine mask's 1/255
    assert np.abs(m - exact)[:, 12:20].max() <= 1 / 16 + 1 / 255
    assert np.abs(m - exact).max() <= 1 / 8 + 1 / 255
    assert m.sum() == pytest.approx(w * h, abs=2 * (w + h) / 16)


def test_polygon_coverage_of_a_slanted_edge():
    # A half-plane below the line y = 10 + 0.3 (x - 20): along each column, the coverage's
    # 50% crossing is the line, to 1/16 px.
    m = polygon_coverage((30, 40), [[0.0, 4.0], [40.0, 16.0], [40.0, 30.0], [0.0, 30.0]])
    for x in range(5, 35, 3):
        col = m[:, x]
        y_line = 4.0 + 0.3 * x
        covered = col.sum()                      # rows y_line .. 29.5 covered
        assert 29.5 - covered == pytest.approx(y_line, abs=1 / 16 + 2 / 255)
    assert polygon_coverage((10, 10), [[30, 30], [40, 30], [40, 40]]).sum() == 0.0


def test_oral_cavity_edges_are_where_the_inner_points_say(anim, monkeypatch):
    # The cavity is blended with the coverage of the polygon between the inner contours. On
    # the middle column that coverage spans exactly the inner points (the sample videos'
    # truth): to the fine grid's 1/16 px, plus the contours' sag across one pixel's width
    # at their middle vertex (under 0.01 px). OpenCV's LINE_AA fill, used before, put the
    # lower edge 0.5-0.9 px low.
    import lipcal.synth.render as R

    seen = []
    original = R.polygon_coverage

    def spy(shape, polygon, **kw):
        a = original(shape, polygon, **kw)
        seen.append((a, np.asarray(polygon, float)))
        return a

    monkeypatch.setattr(R, "polygon_coverage", spy)
    checked = 0
    for fr in render_frames(anim, size=SIZE):
        if fr.points[4, 1] - fr.points[3, 1] < 3.0:
            continue
        a, poly = seen[-1]
        m = len(poly) // 2                       # upper inner contour left to right, then the lower right to left
        off = fr.points[3] - poly[m // 2]        # the mask's origin in the image (whole px)
        np.testing.assert_allclose(off, np.round(off), atol=1e-9)
        np.testing.assert_allclose(fr.points[4] - off, poly[m + m // 2], atol=1e-9)
        col = a[:, int(round(fr.points[3, 0] - off[0]))]
        rows = np.nonzero(col > 0)[0]
        top, bot = rows[0], rows[-1]
        y_upper = top + 0.5 - col[top] + off[1]
        y_lower = bot - 0.5 + col[bot] + off[1]
        assert y_upper == pytest.approx(fr.points[3, 1], abs=1 / 16 + 0.01)
        assert y_lower == pytest.approx(fr.points[4, 1], abs=1 / 16 + 0.01)
        checked += 1
    assert checked >= 6


def test_oral_cavity_only_when_lips_part(anim, clean):
    lum = lambda img: img.astype(float).mean(axis=2)      # noqa: E731
    i_open = int(np.argmax(anim.aperture))
    fr = clean[i_open]
    x = int(round(fr.points[3, 0])) + 12                    # beside the midline (between teeth gaps)
    y_top, y_bot = fr.points[3, 1], fr.points[4, 1]
    rows = slice(int(np.ceil(y_top + 1)), int(np.floor(y_bot - 1)))
    # between the inner points: dark cavity or neutral teeth, never the red of the lips
    assert np.all(_rg(fr.image)[rows, x] < 60)
    assert lum(fr.image)[rows, x].min() < 60, "the oral cavity shows between the lips"
    closed = clean[0]
    band = _rg(closed.image)[int(closed.points[3, 1]) - 2:int(closed.points[3, 1]) + 3,
                             int(closed.points[3, 0]) + 10]
    assert band.min() > 30, "closed lips: no cavity at the mouth line"


def test_head_motion_moves_image_and_points(anim, clean):
    moved = list(render_frames(anim, size=SIZE, head_motion_px=3.0, seed=4))
    heads = np.array([f.head for f in moved])
    assert np.abs(heads).max() == pytest.approx(3.0)
    for i in (0, 10, 20):
        np.testing.assert_allclose(moved[i].points - clean[i].points, np.broadcast_to(heads[i], (6, 2)))
        a = clean[i].image.mean(axis=2).astype(np.float64)
        b = moved[i].image.mean(axis=2).astype(np.float64)
        win = cv2.createHanningWindow(a.shape[::-1], cv2.CV_64F)
        (dx, dy), _ = cv2.phaseCorrelate(a, b, win)
        # phase correlation of a bilinear shift: within 0.15 px
        assert dx == pytest.approx(heads[i, 0], abs=0.15)
        assert dy == pytest.approx(heads[i, 1], abs=0.15)


def test_head_motion_is_smooth():
    h = head_motion(300, fps=30.0, amplitude_px=3.0, seed=2)
    assert np.abs(np.diff(h, axis=0)).max() < 0.3           # at most 9 px/s
    np.testing.assert_array_equal(h, head_motion(300, fps=30.0, amplitude_px=3.0, seed=2))
    np.testing.assert_array_equal(head_motion(5, fps=30.0, amplitude_px=0.0), 0.0)


def test_noise_and_determinism(anim, clean):
    a = list(render_frames(anim, size=SIZE, noise_sd=3.0, seed=1))
    b = list(render_frames(anim, size=SIZE, noise_sd=3.0, seed=1))
    for fa, fb in zip(a, b):
        np.testing.assert_array_equal(fa.image, fb.image)
    diff = a[5].image.astype(float) - clean[5].image.astype(float)
    # rounded Gaussian noise of sd 3, clipped only at saturated pixels: sd within 10%
    assert diff.std() == pytest.approx(3.0, rel=0.1)
    assert abs(diff.mean()) < 0.2


def test_render_video_roundtrip(tmp_path, anim):
    calls = []
    res = render_video(anim, tmp_path / "v.mp4", size=SIZE, head_motion_px=2.0, noise_sd=2.0, seed=3,
                       progress=lambda done, total: calls.append((done, total)))
    assert res.path.exists() and res.n_frames == anim.n_frames and res.fps == anim.fps
    assert res.points.shape == (anim.n_frames, 6, 2) and res.head.shape == (anim.n_frames, 2)
    assert res.mm_per_px == pytest.approx(face_layout(SIZE).mm_per_px)
    assert calls[-1] == (anim.n_frames, anim.n_frames) and len(calls) == anim.n_frames
    with av.open(str(res.path)) as c:
        vs = c.streams.video[0]
        assert (vs.codec_context.width, vs.codec_context.height) == SIZE
        assert vs.codec_context.name == "h264"
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == anim.n_frames
    ref = next(iter(render_frames(anim, size=SIZE, head_motion_px=2.0, noise_sd=2.0, seed=3))).image
    # H.264 at crf 23 of a noisy frame: mean absolute error a few levels
    assert np.abs(frames[0].astype(float) - ref).mean() < 4.0
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]


def test_render_video_fps_resampling(tmp_path, anim):
    res = render_video(anim, tmp_path / "v.mp4", size=SIZE, fps=15.0)
    assert res.n_frames == 15 and res.fps == 15.0


def test_interrupted_render_leaves_nothing(tmp_path, anim):
    def stop(done, total):
        if done == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_video(anim, tmp_path / "v.mp4", size=SIZE, progress=stop)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(sys.platform != "linux", reason="espeak-ng from Debian")
def test_render_video_with_audio(tmp_path):
    from lipcal.synth import animate
    from lipcal.synth.audio import speech_available

    if not speech_available():
        pytest.skip("espeak-ng is not installed")
    a = animate("八百", rate=190)
    res = render_video(a, tmp_path / "v.mp4", size=SIZE, audio=True)
    with av.open(str(res.path)) as c:
        assert len(c.streams.audio) == 1
        aud = c.streams.audio[0]
        assert aud.codec_context.name == "aac"
        n = sum(f.samples for f in c.decode(audio=0))
        assert n / aud.codec_context.sample_rate == pytest.approx(a.duration, abs=0.1)


def test_write_gif(tmp_path, anim):
    write_gif(render_frames(anim, size=SIZE), tmp_path / "a.gif", every=3, width=160)
    with av.open(str(tmp_path / "a.gif")) as c:
        assert sum(1 for _ in c.decode(video=0)) == 10


def test_point_names_contract():
    assert POINT_NAMES == ("left_corner", "right_corner", "upper_outer", "upper_inner", "lower_inner",
                           "lower_outer")


@pytest.mark.parametrize("kw, match", [
    (dict(size=(321, 240)), "even"),
    (dict(size=(40, 30)), "within"),
    (dict(size=(1000, 200)), "aspect"),
    (dict(noise_sd=-1.0), "noise_sd"),
    (dict(fps=0.0), "fps"),
    (dict(head_motion_px=float("nan")), "head_motion_px"),
])
def test_bad_render_options(anim, kw, match):
    with pytest.raises(ParameterError, match=match):
        list(render_frames(anim, **kw))


def test_bad_video_options(tmp_path, anim):
    with pytest.raises(ParameterError, match="crf"):
        render_video(anim, tmp_path / "v.mp4", crf=99)
    with pytest.raises(ParameterError, match="mp4"):
        render_video(anim, tmp_path / "v.avi")
    with pytest.raises(ParameterError, match="does not exist"):
        render_video(anim, tmp_path / "nope" / "v.mp4")
    with pytest.raises(ParameterError, match="Animation"):
        render_video("text", tmp_path / "v.mp4")


# ------------------------------------------------------------------ the CLI
def test_cli_synth_writes_everything(tmp_path, capsys):
    from lipcal.cli import main

    out = tmp_path / "o.mp4"
    rc = main(["synth", "--text", "八百标兵", "--rate", "190", "-o", str(out), "--size", "320x240",
               "--curves", str(tmp_path / "c.csv"), "--cues", str(tmp_path / "c.json"),
               "--gif", str(tmp_path / "o.gif"), "--head-motion", "2", "--noise", "2"])
    assert rc == 0
    assert "4 syllables at 190 syllables/min" in capsys.readouterr().out
    for name in ("o.mp4", "c.csv", "c.json", "o.gif"):
        assert (tmp_path / name).stat().st_size > 0
    with av.open(str(out)) as c:
        assert c.streams.video[0].codec_context.width == 320


def test_cli_synth_errors(tmp_path, capsys):
    from lipcal.cli import main

    assert main(["synth", "--text", "八百"]) == 2
    assert "nothing to write" in capsys.readouterr().err
    assert main(["synth", "--text", "八百", "-o", str(tmp_path / "o.mp4"), "--rate", "900"]) == 2
    assert "valid range" in capsys.readouterr().err
    assert main(["synth", "--text", "八百", "-o", str(tmp_path / "o.mp4"), "--size", "322x241"]) == 2
    assert "even" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_cli_synth_interrupted_leaves_nothing(tmp_path, monkeypatch):
    from lipcal import cli

    write = cli._write_output

    def boom(path, data):       # Ctrl-C while the cues are written: the video and curves are done
        if str(path).endswith("c.json"):
            raise KeyboardInterrupt
        write(path, data)

    monkeypatch.setattr(cli, "_write_output", boom)
    rc = cli.main(["synth", "--text", "八百", "-o", str(tmp_path / "o.mp4"), "--size", "160x120",
                   "--curves", str(tmp_path / "c.csv"), "--cues", str(tmp_path / "c.json")])
    assert rc == 130
    assert list(tmp_path.iterdir()) == []


def test_write_png_frames(tmp_path, anim):
    from lipcal.synth.render import write_png_frames

    n = write_png_frames(render_frames(anim, size=SIZE), tmp_path, every=10)
    assert n == 3
    img = cv2.imread(str(tmp_path / "frame_00010.png"))[:, :, ::-1]
    ref = list(render_frames(anim, size=SIZE))[10].image
    np.testing.assert_array_equal(img, ref)                     # PNG is lossless
    with pytest.raises(ParameterError, match="does not exist"):
        write_png_frames([], tmp_path / "nope")
