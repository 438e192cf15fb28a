"""Tests of lipcal.face: the face box, lip segmentation to six points, and --init files."""

import json

import numpy as np
import pytest

from lipcal.errors import NoFaceFoundError, ParameterError
from lipcal.face import POINT_NAMES, find_lips, load_points, save_points
from synthface import SynthFace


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
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
    from make_badinput import make_no_face

    from lipcal.video import iter_frames

    video = make_no_face(tmp_path, seconds=1.0)
    frames = 0
    for fr in iter_frames(video):
        frames += 1
        with pytest.raises(NoFaceFoundError):
            find_lips(fr.image)
    assert frames == 30
