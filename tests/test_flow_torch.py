"""The torch/kornia dense backend: known shifts (closed form), batching, and its use inside LipFlow."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch", reason="the torch backend needs the optional extra lipcal[torch] (torch)")
pytest.importorskip("kornia", reason="the torch backend needs the optional extra lipcal[torch] (kornia)")

import cv2  # noqa: E402

from lipcal.errors import ParameterError  # noqa: E402
from lipcal.flow_torch import TorchLipFlow, default_device, dense_flow  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def texture(rng, shape=(120, 160), sigma=2.5):
    img = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), sigma)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def shift(img, dx, dy):
    """Sub-pixel translation (content moves by +dx, +dy), bilinear, replicated border."""
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, img.shape[::-1], flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def test_batched_known_shifts(rng):
    a = texture(rng)
    shifts = [(0.5, -0.25), (3.0, 1.0), (-6.5, 4.0), (10.0, -7.0)]
    prev = np.stack([a] * len(shifts))
    nxt = np.stack([shift(a, dx, dy) for dx, dy in shifts])
    flow = dense_flow(prev, nxt, device="cpu")
    assert flow.shape == (len(shifts), *a.shape, 2) and flow.dtype == np.float32
    for f, (dx, dy) in zip(flow, shifts):
        # interior (away from the reflected border by more than the shift plus a window); a uniform shift of a
        # textured image is LK's exact case, limited by the bilinear interpolation of the 8-bit image (~0.05 px)
        med = np.median(f[30:90, 40:120].reshape(-1, 2), axis=0)
        assert med == pytest.approx([dx, dy], abs=0.1), (dx, dy, med)


def test_same_answer_alone_or_in_a_batch(rng):
    a, b = texture(rng, (48, 64)), texture(rng, (48, 64))
    pair = [shift(a, 2.0, 1.0), shift(b, -1.0, 3.0)]
    both = dense_flow(np.stack([a, b]), np.stack(pair), device="cpu")
    alone = dense_flow(a[None], pair[0][None], device="cpu")
    assert np.allclose(both[0], alone[0], atol=1e-4)


def test_bad_arguments():
    a = np.zeros((2, 32, 32), np.uint8)
    with pytest.raises(ParameterError, match="odd"):
        dense_flow(a, a, win=4)
    with pytest.raises(ParameterError, match="both be"):
        dense_flow(a, a[:1])
    with pytest.raises(ParameterError, match="batch"):
        TorchLipFlow([a[0]], batch=0)
    assert default_device() in ("cpu", "cuda")


def test_torch_lipflow_follows_a_moving_mouth(rng):
    # a textured "face" translating by a known sub-pixel amount per frame: the dense prediction the tracker
    # receives is that motion (the same closed-form case as above, through the batching and crop bookkeeping)
    base = texture(rng, (120, 160), 3.0)
    frames = [shift(base, 1.5 * k, -0.5 * k) for k in range(8)]
    pts = np.array([[55.0, 60.0], [105.0, 60.0], [80.0, 52.0], [80.0, 58.0], [80.0, 62.0], [80.0, 68.0]])
    tr = TorchLipFlow(frames, batch=5, device="cpu", head_compensation=False, edge_refine=False)
    tr.start(frames[0], pts)
    for k in range(1, 8):
        step = tr.update(frames[k])
    assert np.allclose(step.points, pts + [1.5 * 7, -0.5 * 7], atol=0.3)
    with pytest.raises(ParameterError, match="frame list"):
        tr.update(texture(rng, (120, 160)))


def test_track_video_backend_switch(tmp_path):
    from lipcal.track import track_video

    with pytest.raises(ParameterError, match="backend"):
        track_video(ROOT / "sample_videos" / "fast" / "video.mp4", backend="cuda")
