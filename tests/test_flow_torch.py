"""The torch dense backend: OpenCV's DIS reproduced stage by stage, batching, and tracks that agree with OpenCV's."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch", reason="the torch backend needs the optional extra lipcal[torch] (torch)")

import cv2  # noqa: E402

from lipcal import flow_torch as FT  # noqa: E402
from lipcal.errors import ParameterError  # noqa: E402
from lipcal.flow import LipFlow  # noqa: E402
from lipcal.flow_torch import TorchLipFlow, default_device, dense_flow  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FAST = ROOT / "sample_videos" / "fast" / "video.mp4"


def texture(rng, shape=(60, 80), sigma=2.0):
    img = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), sigma)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def shift(img, dx, dy):
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, img.shape[::-1], flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def test_pyramid_and_warp_are_opencvs(rng):
    # integer arithmetic (area pyramid of uint8, Sobel of uint8) and OpenCV 5's float bilinear warp: exact
    torch = FT._load()
    for h, w in [(60, 80), (61, 81), (60, 81), (43, 57)]:
        a = texture(rng, (h, w))
        ours = FT.area_half(torch.tensor(a[None]).float(), h // 2, w // 2)[0].numpy()
        assert np.array_equal(ours, cv2.resize(a, (w // 2, h // 2), interpolation=cv2.INTER_AREA))
        gx, gy = FT.sobel3(torch.tensor(a[None]).float())
        rx, ry = cv2.spatialGradient(a)
        assert np.array_equal(gx[0].numpy(), rx) and np.array_equal(gy[0].numpy(), ry)
    src = (rng.random((30, 40)) * 255).astype(np.float32)
    yy, xx = np.mgrid[0:30, 0:40].astype(np.float32)
    mx, my = xx + rng.uniform(-3, 3, src.shape).astype(np.float32), yy + rng.uniform(-3, 3, src.shape).astype(np.float32)
    ours = FT.remap_replicate(torch.tensor(src[None]), torch.tensor(mx[None]), torch.tensor(my[None]))[0].numpy()
    assert np.allclose(ours, cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), atol=1e-4)


def test_variational_refinement_is_opencvs(rng):
    # the same float32 operations in the same order: equal to float rounding (values ~1 px, rounding ~1e-6)
    torch = FT._load()
    for h, w in [(42, 45), (30, 40)]:
        a = texture(rng, (h, w))
        b = shift(a, 0.7, -0.4)
        f0 = rng.uniform(-0.5, 0.5, (h, w, 2)).astype(np.float32)
        vr = cv2.VariationalRefinement_create()
        vr.setAlpha(20.0), vr.setDelta(5.0), vr.setGamma(10.0), vr.setSorIterations(5), vr.setFixedPointIterations(5)
        u, v = f0[..., 0].copy(), f0[..., 1].copy()
        vr.calcUV(a, b, u, v)
        tu, tv = FT.variational_refinement(torch.tensor(a[None]).float(), torch.tensor(b[None]).float(),
                                           torch.tensor(f0[None, ..., 0].copy()), torch.tensor(f0[None, ..., 1].copy()))
        assert np.abs(u - f0[..., 0]).max() > 0.05  # it did refine
        assert np.allclose(tu[0].numpy(), u, atol=1e-3) and np.allclose(tv[0].numpy(), v, atol=1e-3)


def test_dense_flow_is_opencvs_dis(rng):
    # The whole DIS against OpenCV's own field on the same pair: the same float32 operations in the same order, so
    # equal to float rounding (1e-5 px here; ~1e-6 relative rounding of flows of a few px, amplified at most by a
    # patch's stopping test, which stays far below the tracker's 0.1 px goal).
    a = texture(rng, (60, 80))
    pairs = [shift(a, 2.3, -1.2), shift(a, -6.5, 3.0)]
    ours = dense_flow(np.stack([a, a]), np.stack(pairs), device="cpu")
    assert ours.shape == (2, 60, 80, 2) and ours.dtype == np.float32
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    for f, b in zip(ours, pairs):
        err = np.linalg.norm(f - dis.calc(a, b, None), axis=2)
        assert err.max() < 1e-3, err.max()


def test_dense_flow_is_opencvs_dis_over_scales():
    # a crop of the fast sample's mouth in motion (up to ~10 px): 3 pyramid scales, so also the upscaling between them
    from lipcal.video import iter_frames

    fr = [np.ascontiguousarray(f.image[230:401, 230:411]) for f in iter_frames(FAST, gray=True) if f.index in (30, 31)]
    ours = dense_flow(fr[0][None], fr[1][None], device="cpu")[0]
    ref = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(fr[0], fr[1], None)
    assert np.linalg.norm(ref, axis=2).max() > 5.0
    err = np.linalg.norm(ours - ref, axis=2)
    assert np.quantile(err, 0.99) < 1e-3 and err.max() < 0.01, (np.quantile(err, 0.99), err.max())


def test_same_answer_alone_or_in_a_batch(rng):
    a, b = texture(rng, (48, 64)), texture(rng, (48, 64))
    pair = [shift(a, 2.0, 1.0), shift(b, -1.0, 3.0)]
    both = dense_flow(np.stack([a, b]), np.stack(pair), device="cpu")
    alone = dense_flow(b[None], pair[1][None], device="cpu")
    assert np.allclose(both[1], alone[0], atol=1e-4)


def test_bad_arguments():
    a = np.zeros((2, 32, 32), np.uint8)
    with pytest.raises(ParameterError, match="both be"):
        dense_flow(a, a[:1])
    with pytest.raises(ParameterError, match="at least"):
        dense_flow(a[:, :8, :8], a[:, :8, :8])
    with pytest.raises(ParameterError, match="batch"):
        TorchLipFlow([a[0]], batch=0)
    assert default_device() in ("cpu", "cuda")


@pytest.fixture(scope="module")
def clip():
    """Frames 12-23 of the fast sample (its first opening gestures, up to ~10 px per frame; where the old dense LK
    backend was furthest from OpenCV's) and the true points of frame 12."""
    from lipcal.video import iter_frames

    frames = [fr.image for fr in iter_frames(FAST, gray=True) if fr.index < 24][12:]
    rows = np.loadtxt(ROOT / "sample_videos" / "fast" / "points.csv", delimiter=",", skiprows=1, max_rows=13)
    return frames, rows[12, 2:14].reshape(6, 2)


def test_backends_agree_on_a_moving_mouth(clip):
    # Both trackers from the same start, fed the same frames: the dense step is the only difference, and it is the
    # same computation, so the points agree to a small fraction of a pixel in every frame (the goal: 0.1 px).
    frames, pts = clip
    cv_, th = LipFlow(), TorchLipFlow(frames, batch=4, device="cpu")
    cv_.start(frames[0], pts)
    th.start(frames[0], pts)
    worst = 0.0
    for f in frames[1:]:
        a, b = cv_.update(f), th.update(f)
        worst = max(worst, float(np.linalg.norm(a.points - b.points, axis=1).max()))
    assert worst < 0.1, worst
    # the dense step runs where LK from the motion model fails its check (LipFlow.dense_fallback), the same frames
    assert 0 < th.n_dense_ == cv_.n_dense_ == th.pairs_used_ <= len(frames) - 1 and th.pairs_computed_ >= th.pairs_used_
    with pytest.raises(ParameterError, match="frame list"):
        th.update(np.zeros_like(frames[0]))


def test_track_video_backend_switch():
    from lipcal.track import track_video

    with pytest.raises(ParameterError, match="backend"):
        track_video(FAST, backend="cuda")
