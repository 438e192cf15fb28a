"""Tests of lipcal.tracking.importers: tracks from other tools' CSVs give the displacements lipcal's would.

Ground truth: the fast sample's true points (points.csv). Written out in each tool's
layout (OpenFace 2.0's 68 points, MediaPipe's mesh, normalised or not) with a head
that moves rigidly, they must read back as the same lip displacements: the head's
motion removed from the rigid landmarks, to well under the 0.05 mm (0.14 px) of
tracking noise the gesture fits assume.
"""

import csv

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.tracking.importers import read_tracks
from lipcal.tracking.points import IBUG68_INDEX, MEDIAPIPE_INDEX, POINT_NAMES
from tests.helpers import SAMPLE_VIDEOS, sample_truth

FAST = SAMPLE_VIDEOS / "fast"
pytestmark = pytest.mark.skipif(not (FAST / "points.csv").exists(), reason="sample videos not present")


@pytest.fixture(scope="module")
def truth():
    pts = sample_truth(FAST)
    n = pts.shape[0]
    t = np.arange(n) / 30.0
    # a rigid head: the face turns by up to 3 degrees and drifts by up to 6 px
    ang = np.deg2rad(3.0) * np.sin(2 * np.pi * t / 5.0)
    shift = np.stack([6.0 * np.sin(2 * np.pi * t / 7.0), 4.0 * np.cos(2 * np.pi * t / 6.0)], axis=1)
    rigid0 = np.array([[320.0, 200.0], [320.0, 215.0], [320.0, 230.0], [320.0, 245.0], [305.0, 255.0],
                       [320.0, 258.0], [335.0, 255.0], [270.0, 190.0], [295.0, 192.0], [345.0, 192.0],
                       [370.0, 190.0]])
    centre = np.array([320.0, 240.0])

    def move(p, i):
        c, s = np.cos(ang[i]), np.sin(ang[i])
        return (p - centre) @ np.array([[c, s], [-s, c]]) + centre + shift[i]

    lips = np.stack([move(pts[i], i) for i in range(n)])
    rigid = np.stack([move(rigid0, i) for i in range(n)])
    return t, pts, lips, rigid


def _write(path, header, rows):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def _reference(pts):
    """The displacements of the true points with no head motion (lipcal's own definition)."""
    from lipcal.tracking.track import lip_displacements

    eye = np.tile(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), (pts.shape[0], 1, 1))
    return lip_displacements(pts, eye)


def test_openface_csv_with_a_moving_head(tmp_path, truth):
    t, pts, lips, rigid = truth
    rigid_ids = (27, 28, 29, 30, 31, 33, 35, 36, 39, 42, 45)
    header = ["frame", " face_id", " timestamp", " confidence", " success"] + \
        [f" x_{i}" for i in range(68)] + [f" y_{i}" for i in range(68)]
    rows = []
    for i in range(len(t)):
        xy = np.full((68, 2), 100.0)
        for k, name in enumerate(POINT_NAMES):
            xy[IBUG68_INDEX[name]] = lips[i, k]
        for k, j in enumerate(rigid_ids):
            xy[j] = rigid[i, k]
        rows.append([i + 1, 0, f"{t[i]:.3f}", 0.98, 1] + [f"{v:.3f}" for v in xy[:, 0]]
                    + [f"{v:.3f}" for v in xy[:, 1]])
    _write(tmp_path / "openface.csv", header, rows)
    tr = read_tracks(tmp_path / "openface.csv")
    up, lo, width = _reference(pts)
    assert tr.n_frames == len(t) and tr.fps == pytest.approx(30.0, rel=1e-3) and tr.frame[0] == 0
    np.testing.assert_allclose(tr.lower_lip_px, lo, atol=0.05)
    np.testing.assert_allclose(tr.upper_lip_px, up, atol=0.05)
    assert np.all(tr.conf == pytest.approx(0.98))


def test_mediapipe_mesh_csv_normalised_to_the_frame(tmp_path, truth):
    t, pts, lips, rigid = truth
    rigid_ids = (6, 168, 197, 195, 5, 4, 33, 133, 362, 263)
    header = ["frame"] + [f"{a}_{i}" for i in range(468) for a in "xyz"]
    rows = []
    for i in range(len(t)):
        xy = np.full((468, 2), 100.0)
        for k, name in enumerate(POINT_NAMES):
            xy[MEDIAPIPE_INDEX[name]] = lips[i, k]
        for k, j in enumerate(rigid_ids):
            xy[j] = rigid[i, k]
        xy = xy / [640.0, 480.0]
        rows.append([i] + [f"{v:.7f}" for p in xy for v in (*p, 0.0)])
    _write(tmp_path / "mesh.csv", header, rows)
    with pytest.raises(ParameterError, match="normalised"):
        read_tracks(tmp_path / "mesh.csv", fps=30.0)
    tr = read_tracks(tmp_path / "mesh.csv", fps=30.0, frame_size=(640, 480))
    _, lo, _ = _reference(pts)
    np.testing.assert_allclose(tr.lower_lip_px, lo, atol=0.05)
    np.testing.assert_allclose(tr.t, t, atol=1e-9)


def test_points_csv_keeps_missing_frames_flagged(tmp_path):
    rows = (FAST / "points.csv").read_text().splitlines()
    header = rows[0].split(",")
    body = [r.split(",") for r in rows[1:20]]
    body[5][header.index("upper_inner_y")] = ""          # one frame without one point
    _write(tmp_path / "p.csv", header, body)
    tr = read_tracks(tmp_path / "p.csv")
    assert tr.conf[5].min() == 0.0 and tr.conf[4].min() == 1.0 and not tr.valid[5]
    assert np.all(np.isfinite(tr.points))


@pytest.mark.parametrize("text, what", [
    ("frame,a,b\n0,1,2\n", "not a lip tracks CSV lipcal knows"),
    ("frame,x_48,y_48,x_67,y_67\n", "no rows"),
])
def test_unknown_or_empty_files_say_what_is_expected(tmp_path, text, what):
    (tmp_path / "t.csv").write_text(text)
    with pytest.raises(ParameterError, match=what):
        read_tracks(tmp_path / "t.csv")
