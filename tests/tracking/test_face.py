"""Tests of lipcal.tracking.face: the face box, lip segmentation to six points, and --init files."""

import json

import cv2
import numpy as np
import pytest

from lipcal.errors import ExposureError, NoFaceFoundError, ParameterError
from lipcal.tracking.face import (
    LEVEL_TOLERANCE,
    MAX_CLIPPED,
    MIN_GREY_SPAN,
    POINT_NAMES,
    Exposure,
    check_exposure,
    detect_faces,
    exposure_ok,
    find_lips,
    load_points,
    match_level,
    measure_exposure,
    mouth_exposure,
    save_points,
)
from tests.helpers import SAMPLE_VIDEOS
from tests.helpers.synthface import SynthFace


def test_find_lips_on_a_synthetic_face():
    # The segmentation works on whole pixels of a blurred pseudo-hue, so edges are good to
    # about 1.5 px; the corners, where the lips taper to nothing, to about 4 px.
    face = SynthFace(size=(320, 240), seed=1)
    img = face.frame(0.0, 0.0, 0.0)
    det = find_lips(img)
    err = np.abs(det.points - face.truth(0.0, 0.0, 0.0))
    assert np.all(err[[0, 1], 0] < 4.0), err
    assert np.all(err[2:, 1] < 1.5), err
    assert 0.5 < det.score <= 1.0


def test_no_face_in_a_blank_frame():
    with pytest.raises(NoFaceFoundError, match="--init"):
        find_lips(np.full((240, 320, 3), 128, np.uint8))


def test_points_file_round_trip(tmp_path):
    pts = SynthFace().points0
    path = tmp_path / "init.json"
    save_points(pts, path)
    data = json.loads(path.read_text())
    assert data["frame"] == 0 and list(data["points"]) == list(POINT_NAMES)
    np.testing.assert_allclose(load_points(path), pts)
    path.write_text(json.dumps([[float(x), float(y)] for x, y in pts]))  # a plain list works too
    np.testing.assert_allclose(load_points(path), pts)


@pytest.mark.parametrize("content, match", [
    ("not json", "not a JSON"),
    ('{"frame": 3, "points": []}', "frame 0"),
    ('{"points": {"left_corner": [1, 2]}}', "lack"),
    ('{"points": [[1, 2], [3, 4]]}', "six"),
    ('{"points": [[5, 1], [1, 1], [2, 2], [2, 3], [2, 3], [2, 4]]}', "left of"),
])
def test_bad_points_files(tmp_path, content, match):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(ParameterError, match=match):
        load_points(path)


def test_grey_texture_that_fools_the_cascade_has_no_lips(tmp_path):
    # Regression: in this grey texture (tools/make_badinput.py's no-face video) the Haar
    # cascade sees a "face", and the lip test, whose Fisher ratio of the pseudo-hue is
    # scale-free, passed: grey pixels have R = G, so the pseudo-hue R/(R+G+1) only wobbles by
    # ~1e-4 with brightness. Real lips exceed the skin around them by 0.03-0.1
    # (MIN_HUE_CONTRAST's docstring): every frame of the grey video must be refused.
    from lipcal.tracking.video import iter_frames
    from tools.make_badinput import make_no_face

    video = make_no_face(tmp_path, seconds=1.0)
    frames = 0
    for fr in iter_frames(video):
        frames += 1
        with pytest.raises(NoFaceFoundError):
            find_lips(fr.image)
    assert frames == 30


# ---------------------------------------------------------------- exposure
def test_measure_exposure_on_a_ramp():
    # One column per grey level 0..100: the 2nd and 98th percentiles of a uniform ramp lie at
    # 2% and 98% of its length (linear interpolation), so the span is 0.96 x 100 = 96 levels.
    img = np.tile(np.arange(101, dtype=np.uint8), (10, 1))
    e = measure_exposure(img, (0, 0, 101, 10))
    assert e.grey_span == pytest.approx(96.0) and e.clipped == 0.0
    # 0..255: the levels 250-255 (6 of 256 columns) count as clipped.
    img = np.tile(np.arange(256, dtype=np.uint8), (4, 1))
    assert measure_exposure(img, (0, 0, 256, 4)).clipped == pytest.approx(6 / 256)
    with pytest.raises(ParameterError, match="no pixels"):
        measure_exposure(img, (300, 0, 310, 4))


def test_check_exposure_at_its_bounds():
    roi = (0, 0, 10, 10)
    assert check_exposure(Exposure(MIN_GREY_SPAN, MAX_CLIPPED, roi)).grey_span == MIN_GREY_SPAN  # bounds pass
    with pytest.raises(ExposureError, match=r"too dark.*only 23 grey levels \(at least 24.*record again") as err:
        check_exposure(Exposure(MIN_GREY_SPAN - 1, 0.0, roi))
    assert (err.value.measure, err.value.value, err.value.limit) == ("grey_span", MIN_GREY_SPAN - 1, MIN_GREY_SPAN)
    assert isinstance(err.value, NoFaceFoundError)    # "no lips to trust": a tracker keeps searching
    with pytest.raises(ExposureError, match=r"blown out: 71% .*at most 70%.*record again"):
        check_exposure(Exposure(100.0, MAX_CLIPPED + 0.01, roi))
    # With given points only clipping counts (tracking needs the lips' edges, not their colour).
    check_exposure(Exposure(MIN_GREY_SPAN - 1, 0.0, roi), grey_span=False)


def _gain(img, g):
    return np.clip(np.round(img.astype(np.float64) * g), 0, 255).astype(np.uint8)


def test_dim_face_is_refused_below_the_grey_span_bound():
    # The clean synthetic face's mouth region spans S0 levels; light scales grey levels
    # linearly, so a gain g gives g * S0 (to within a level of rounding). Gains putting that
    # clearly below / above MIN_GREY_SPAN are refused / accepted, the accepted points as good
    # as on the clean frame (1.5 px, test_find_lips_on_a_synthetic_face's edge tolerance).
    img = SynthFace(size=(320, 240), seed=1).frame(0.0, 0.0, 0.0)
    clean = find_lips(img)
    s0 = measure_exposure(img, clean.roi).grey_span
    low, high = 0.75 * MIN_GREY_SPAN / s0, 1.5 * MIN_GREY_SPAN / s0
    with pytest.raises(ExposureError, match="too dark") as err:
        find_lips(_gain(img, low))
    assert err.value.value == pytest.approx(low * s0, abs=1.5)
    det = find_lips(_gain(img, high))
    assert np.abs(det.points[2:, 1] - clean.points[2:, 1]).max() < 1.5


def test_blown_out_face_is_refused_and_given_points_are_judged_too():
    # Gain x3, clipped: every pixel above 250 / 3 = 83 grey levels saturates, i.e. 94% of the
    # skin around the mouth (median 158 levels on the synthetic face) and much of the lips
    # (median 111): far above MAX_CLIPPED (0.7) of the region.
    face = SynthFace(size=(320, 240), seed=1)
    img = face.frame(0.0, 0.0, 0.0)
    with pytest.raises(ExposureError, match="blown out") as err:
        find_lips(_gain(img, 3.0))
    assert err.value.value > MAX_CLIPPED
    pts = face.truth(0.0, 0.0, 0.0)
    assert exposure_ok(mouth_exposure(img, pts))
    assert not exposure_ok(mouth_exposure(_gain(img, 3.0), pts))
    dark = mouth_exposure(_gain(img, 0.1), pts)
    assert exposure_ok(dark, grey_span=False) and not exposure_ok(dark)
    assert mouth_exposure(img, pts + 1000.0) is None and exposure_ok(None)  # lips outside: nothing to judge


def test_match_level_undoes_a_change_of_light():
    # Halving the light halves every grey level (to within rounding); the mouth region's median
    # then differs by 50% > LEVEL_TOLERANCE, and the gain (median ratio, ~2) brings each pixel
    # back: within 1 level from the halved pixel's rounding (0.5, doubled), plus the gain's own
    # error, the dim median's rounding over the median (0.5 / ~79, times a pixel's up-to-220
    # levels: 1.4), plus the output's rounding (0.5): 3 levels.
    face = SynthFace(size=(320, 240), seed=1)
    gray = cv2.cvtColor(face.frame(0.0, 0.0, 0.0), cv2.COLOR_BGR2GRAY)
    pts = face.truth(0.0, 0.0, 0.0)
    ref = mouth_exposure(gray, pts)
    dim = _gain(gray, 0.5)
    back = match_level(dim, mouth_exposure(dim, pts), ref)
    assert np.abs(back.astype(int) - gray.astype(int)).max() <= 3
    # A change within the tolerance (the mouth opening moves the median by up to 5%) is left alone.
    same = _gain(gray, 1.0 - 0.5 * LEVEL_TOLERANCE)
    assert match_level(same, mouth_exposure(same, pts), ref) is same


@pytest.fixture(scope="module")
def open_mouth():
    """The synthesizer's face at 320x240: frame 0 at rest and frame 18, the widest-open 'a' of 八
    (outer height 46.8 px against 24.8 px at rest). Returns [(bgr image, true points), ...]."""
    from itertools import islice

    from lipcal.synth import animate, render_frames

    frames = render_frames(animate("八百标兵", fps=30.0), size=(320, 240), noise_sd=1.5, seed=3)
    got = {f.index: (np.ascontiguousarray(f.image[..., ::-1]), f.points) for f in islice(frames, 19)}
    return [got[0], got[18]]


def test_find_lips_finds_an_open_mouth_whole(open_mouth):
    # On an open mouth the lips are two blobs with the dark, red (high pseudo-hue) oral cavity
    # between: before, the cavity alone won on its uniform colour and the "mouth" came out a
    # third of its true height (12-15 px found on sample mouths 82-89 px open, points up to 40 px
    # off). The whole mouth must be found: its outer height within 10% (the gap between a found
    # lip and the whole mouth is 60% or more), corners and outer edges within 2.5 px (edges are
    # placed at the half-contrast point of the pseudo-hue, blurred over ~2 px by the camera and
    # the 4:2:0 chroma; measured on the sample videos: corners p95 1.0 px, outer edges p95 2.5 px).
    for img, truth in open_mouth:
        det = find_lips(img)
        err = np.linalg.norm(det.points - truth, axis=1)
        height, true_height = det.points[5, 1] - det.points[2, 1], truth[5, 1] - truth[2, 1]
        assert abs(height / true_height - 1.0) < 0.1, (height, true_height)
        assert np.all(err[[0, 1, 2, 5]] < 2.5), err


def test_find_lips_corners_not_inside_the_mouth(open_mouth):
    # The mask's corner sat ~4 px inside the true one at rest (the lips taper to a wedge whose
    # blurred colour falls below the region's percentile threshold), making a mouth-width mm
    # scale 5.5% too large; at the half-contrast point the width is within 2% (2.6 px of a
    # 137 px mouth at 640x480, here 1.4 px of 69 px).
    img, truth = open_mouth[0]
    det = find_lips(img)
    width, true_width = det.points[1, 0] - det.points[0, 0], truth[1, 0] - truth[0, 0]
    assert abs(width / true_width - 1.0) < 0.02, (width, true_width)


@pytest.fixture(scope="module")
def sample_faces():
    """Frame 40 of each sample video at half size (320x240 BGR): three faces, found in ~0.1 s each."""

    from lipcal.tracking.video import iter_frames

    root = SAMPLE_VIDEOS
    return [cv2.resize(next(f.image for f in iter_frames(root / name / "video.mp4") if f.index == 40), (320, 240),
                       interpolation=cv2.INTER_AREA) for name in ("slow", "fast", "habitual")]


def test_faces_found_in_threads_side_by_side_are_those_found_alone(sample_faces):
    # OpenCV's CascadeClassifier keeps its working buffers in the object: with one classifier for
    # the process, three threads finding these faces at once got other boxes and lip points in 10
    # of 10 rounds (up to 1 px off here, 7 px with 4 threads). With one classifier per thread the
    # detection is the same computation as alone, so the results are equal to the last bit.
    import threading

    alone = [(detect_faces(img), find_lips(img)) for img in sample_faces]
    n = len(sample_faces)
    for _ in range(3):
        got, start = {}, threading.Barrier(n)

        def work(t):
            start.wait()  # all at once
            for k in range(n):
                i = (k + t) % n  # each thread on another face at any moment
                got[t, i] = (detect_faces(sample_faces[i]), find_lips(sample_faces[i]))

        threads = [threading.Thread(target=work, args=(t,)) for t in range(n)]
        for th in threads:
            th.start()
        for th in threads:
            th.join(60)
        assert len(got) == n * n
        for (t, i), (boxes, det) in got.items():
            assert boxes == alone[i][0] and det.face == alone[i][1].face, (t, i)
            assert np.array_equal(det.points, alone[i][1].points), (t, i, det.points - alone[i][1].points)
