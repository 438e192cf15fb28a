"""Tests of lipcal.tracking.refine: the landmark model's points moved onto the lip edges."""

import numpy as np
import pytest

from lipcal.tracking.landmarks import FaceMesh, LandmarkLips
from lipcal.tracking.refine import REFINE_GATE, refine_points
from lipcal.tracking.video import iter_frames
from tests.helpers import ROOT, SAMPLE_VIDEOS, sample_truth


@pytest.mark.parametrize("label", ["slow", "habitual", "fast"])
def test_refined_points_are_on_the_rendered_edges(label):
    # The renderer paints its lips' half-blend edge on its truth contour (to 0.2-0.3 px where the
    # contour bends: tests/synth/test_render.py), H.264 at crf 23 and 2.5 levels of noise add about
    # 0.1 px, and a half-blend crossing of a blurred step is unbiased: each point's mean error over
    # the first ten frames (the lips at rest) within 0.5 px. The landmark model's own points are
    # 1.5-4.5 px off there (measured: refined 0.05-0.44 px).
    folder = SAMPLE_VIDEOS / label
    truth = sample_truth(folder)
    err, err_lm = [], []
    with FaceMesh() as mesh:
        for fr in iter_frames(folder / "video.mp4", gray=True, stop=10):
            lips = mesh.find(fr.rgb())
            r = refine_points(fr.bgr(), fr.image, lips)
            assert r.refined.all()
            err.append(r.points - truth[fr.index])
            err_lm.append(lips.points - truth[fr.index])
    bias = np.linalg.norm(np.mean(err, axis=0), axis=1)
    assert np.all(bias < 0.5), bias
    assert np.linalg.norm(np.mean(err_lm, axis=0), axis=1).max() > 1.5


def test_refinement_keeps_within_its_gate_of_the_landmarks():
    with FaceMesh() as mesh:
        for fr in iter_frames(ROOT / "tests" / "data" / "grid" / "pwij3p.mpg", gray=True, stop=8):
            lips = mesh.find(fr.rgb())
            r = refine_points(fr.bgr(), fr.image, lips)
            moved = np.linalg.norm(r.points - lips.points, axis=1)
            assert np.all(moved <= REFINE_GATE * lips.mouth_width + 1e-9)
            assert np.all(moved[~r.refined] == 0)


def test_nothing_to_refine_keeps_the_landmarks():
    pts = np.array([[10, 20], [12, 20], [11, 19], [11, 20], [11, 20], [11, 21]], float)   # a 2 px "mouth"
    img = np.zeros((40, 40, 3), np.uint8)
    r = refine_points(img, img[..., 0], LandmarkLips(points=pts, contours={}))
    assert not r.refined.any() and np.array_equal(r.points, pts)
