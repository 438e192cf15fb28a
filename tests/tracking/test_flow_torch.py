"""The torch dense backend: OpenCV's DIS reproduced stage by stage, batching, and tracks that agree with OpenCV's."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch", reason="the torch backend needs the optional extra lipcal[torch] (torch)")
pytest.importorskip("kornia", reason="the torch backend needs the optional extra lipcal[torch] (kornia)")

import cv2  # noqa: E402

from lipcal.errors import ParameterError  # noqa: E402
from lipcal.tracking import batch  # noqa: E402
from lipcal.tracking import flow_torch as FT  # noqa: E402
from lipcal.tracking.flow import LipFlow  # noqa: E402
from lipcal.tracking.flow_torch import TorchLipFlow, default_device, dense_flow  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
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
    mx = xx + rng.uniform(-3, 3, src.shape).astype(np.float32)
    my = yy + rng.uniform(-3, 3, src.shape).astype(np.float32)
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
    from lipcal.tracking.video import iter_frames

    fr = [np.ascontiguousarray(f.image[230:401, 230:411]) for f in iter_frames(FAST, gray=True) if f.index in (30, 31)]
    ours = dense_flow(fr[0][None], fr[1][None], device="cpu")[0]
    ref = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(fr[0], fr[1], None)
    assert np.linalg.norm(ref, axis=2).max() > 5.0
    err = np.linalg.norm(ours - ref, axis=2)
    assert np.quantile(err, 0.99) < 1e-3 and err.max() < 0.01, (np.quantile(err, 0.99), err.max())


SMALL_CROPS = [(12, 12), (20, 30), (30, 20), (40, 45), (46, 60), (16, 200)]


def test_dis_scales_are_opencvs():
    # OpenCV keeps the finest scale and patch size it chose in the DIS object: read back after one call, they are
    # the ones dis_scales gives, for every size and finest scale it accepts (under 46 px on the longer side,
    # PRESET_MEDIUM's finest scale 1 becomes 0; a finest scale of 3 or 4 takes 12 px patches).
    a = np.random.default_rng(1).integers(0, 256, (200, 200), dtype=np.uint8)
    n = 0
    for fs in (0, 1, 2, 3, 4):
        for h in (12, 16, 19, 23, 31, 40, 46, 64, 100):
            for w in (12, 16, 23, 40, 45, 46, 60, 100, 200):
                try:
                    sc = FT.dis_scales((h, w), finest_scale=fs)
                except ParameterError:
                    continue   # refused (below): OpenCV crashes on some of these, so it is not called on them
                dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
                dis.setFinestScale(fs)
                dis.calc(a[:h, :w].copy(), a[1:h + 1, :w].copy(), None)
                assert (dis.getFinestScale(), dis.getPatchSize()) == (sc.finest, sc.patch_size), (fs, h, w, sc)
                assert 0 <= sc.finest <= sc.coarsest
                n += 1
    assert n > 350
    assert FT.dis_scales((40, 45)) == FT.DISScales(coarsest=1, finest=0, patch_size=8)
    assert FT.dis_scales((46, 60)) == FT.DISScales(coarsest=1, finest=1, patch_size=8)
    assert FT.dis_scales((100, 120), finest_scale=3) == FT.DISScales(coarsest=2, finest=0, patch_size=12)
    # what OpenCV refuses (its longer side under 12 px, or its shorter one under a patch) is refused
    for h, w in [(8, 8), (11, 11), (7, 40), (40, 7)]:
        with pytest.raises(cv2.error):
            cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a[:h, :w].copy(), a[:h, :w].copy(), None)
        with pytest.raises(ParameterError, match="too small"):
            FT.dis_scales((h, w))
    # where OpenCV's coarsest scale would be under a patch (10 px high, chosen again from a 44 px width: 5 px at
    # scale 1), OpenCV reads outside its buffers (measured: it crashes, or returns NaN): refused
    with pytest.raises(ParameterError, match="patch"):
        FT.dis_scales((10, 44))


@pytest.mark.parametrize("shape", SMALL_CROPS)
def test_dense_flow_is_opencvs_dis_on_small_crops(rng, shape):
    # Crops under 46 px on the longer side are too small for PRESET_MEDIUM's finest scale (this used to raise
    # KeyError): OpenCV chooses the scales again from the width (dis_scales), and the field is the same
    # computation, so equal to float rounding (1e-3 px, as on larger crops). The DIS object keeps what it chose, so
    # its second call on the same pair can differ (here up to 0.01 px): that one is dense_flow with the kept
    # settings. The known shift is recovered too: median of the interior within 0.1 px (measured 0.003-0.06).
    a = texture(rng, shape)
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    sc = FT.dis_scales(shape)
    for dx, dy in [(1.3, -0.6), (2.5, 1.5)]:
        b = shift(a, dx, dy)
        first = dis.calc(a, b, None)
        ours = dense_flow(a[None], b[None], device="cpu")[0]
        assert np.linalg.norm(ours - cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None),
                              axis=2).max() < 1e-3
        again = dense_flow(a[None], b[None], finest_scale=sc.finest, patch_size=sc.patch_size, device="cpu")[0]
        assert np.linalg.norm(again - dis.calc(a, b, None), axis=2).max() < 1e-3
        if (dx, dy) == (1.3, -0.6):
            assert np.linalg.norm(ours - first, axis=2).max() < 1e-3
        if min(shape) > 12:   # (on 12 px the 2.5 px shift is a fifth of the crop: its median is 0.22 px off)
            med = np.median(ours[3:-3, 3:-3].reshape(-1, 2), axis=0)
            assert np.linalg.norm(med - [dx, dy]) < 0.1, med


def test_dense_flow_is_opencvs_dis_on_small_real_crops():
    # The fast sample's moving mouth (frames 30-31) at a quarter, a sixth and an eighth of its size (a mouth of
    # ~34, 23 and 17 px, like carphone's 16): crops of 43x45, 28x30 and 21x22 px, OpenCV's field to float rounding
    # (as on the full-size crop: 99% of the pixels within 1e-3 px, all within 0.01 px).
    from lipcal.tracking.video import iter_frames

    fr = [np.ascontiguousarray(f.image) for f in iter_frames(FAST, gray=True) if f.index in (30, 31)]
    for k in (4, 6, 8):
        small = [cv2.resize(f, (f.shape[1] // k, f.shape[0] // k), interpolation=cv2.INTER_AREA) for f in fr]
        y0, y1, x0, x1 = 230 // k, 401 // k, 230 // k, 411 // k
        a, b = (np.ascontiguousarray(f[y0:y1, x0:x1]) for f in small)
        assert max(a.shape) < 46
        ref = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None)
        assert np.linalg.norm(ref, axis=2).max() > 0.5   # it moves
        err = np.linalg.norm(dense_flow(a[None], b[None], device="cpu")[0] - ref, axis=2)
        assert np.quantile(err, 0.99) < 1e-3 and err.max() < 0.01, (k, np.quantile(err, 0.99), err.max())


def _small_mouth_backends(clip):
    """The clip at a sixth of its size, and both backends started on its first frame."""
    frames, pts = clip
    small = [cv2.resize(g, (g.shape[1] // 6, g.shape[0] // 6), interpolation=cv2.INTER_AREA) for g in frames]
    p0 = (pts + 0.5) / 6 - 0.5
    cv_, th = LipFlow(), TorchLipFlow(small, batch=4, device="cpu")
    cv_.start(small[0], p0)
    th.start(small[0], p0)
    return small, cv_, th


def _worst_gap(cv_, th, frames, after_each=None):
    """Largest distance (px) between the two backends' points over ``frames``."""
    worst = 0.0
    for f in frames:
        a, b = cv_.update(f), th.update(f)
        worst = max(worst, float(np.linalg.norm(a.points - b.points, axis=1).max()))
        if after_each is not None:
            after_each()
    return worst


def test_backends_agree_on_a_small_mouth(clip):
    # The moving mouth at a sixth of its size (~23 px, its dense crop 42x31 px): on each dense step OpenCV's DIS
    # object chooses finest scale 0 for the crop and keeps it; LipFlow sets it back to the preset's (1, 8) after the
    # call, so every field depends on its own crop only, and TorchLipFlow computes each with the same settings:
    # the points agree within 0.1 px.
    small, cv_, th = _small_mouth_backends(clip)

    def settings_followed():
        assert th.dis_settings_ == (cv_.dis_.getFinestScale(), cv_.dis_.getPatchSize()) == (1, 8)

    worst = _worst_gap(cv_, th, small[1:], after_each=settings_followed)
    assert worst < 0.1, worst
    assert th.n_dense_ == cv_.n_dense_ == len(small) - 1


def test_backends_agree_on_frames_whose_light_changed(clip):
    # lipcal.tracking.track rescales the frames whose light changed to the reference's level
    # (lipcal.tracking.face.match_level) for both backends: TorchLipFlow computes a rescaled pair from the frames it
    # is given, not from its own copies (taking only frames as read, on carphone, whose light changes from frame 59,
    # the backends' tracks went up to 6.8 px apart). Here frames 5-7 come 15% brighter, as match_level would give
    # them: the points still agree within 0.1 px, and the pairs computed ahead are used again once the frames come
    # as read.
    small, cv_, th = _small_mouth_backends(clip)
    given = [cv2.convertScaleAbs(g, alpha=1.15) if 5 <= k <= 7 else g for k, g in enumerate(small)]
    worst = _worst_gap(cv_, th, given[1:])
    assert worst < 0.1, worst
    assert th.pairs_used_ == cv_.n_dense_ == len(small) - 1 and th.pairs_computed_ > th.pairs_used_
    with pytest.raises(ParameterError, match="frame list"):
        th.update(small[-1])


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


def test_a_missing_kornia_is_named(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "kornia", None)   # as if not installed
    assert not FT.available()
    with pytest.raises(ParameterError, match=r"kornia is not installed.*lipcal\[torch\]"):
        FT.require_torch()


@pytest.fixture(scope="module")
def clip():
    """Frames 12-23 of the fast sample (its first opening gestures, up to ~10 px per frame; where the old dense LK
    backend was furthest from OpenCV's) and the true points of frame 12."""
    from lipcal.tracking.video import iter_frames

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
    from lipcal.tracking.track import track_video

    with pytest.raises(ParameterError, match="backend"):
        track_video(FAST, backend="cuda")


# ------------------------------------------------------------------ several videos at once
@pytest.fixture(scope="module")
def small_videos(tmp_path_factory):
    """Three 10-frame synthetic talking mouths at 160x120 (their DIS crops are under LipFlow.fallback_min_crop, so
    the dense step runs every frame) and their true frame-0 points."""
    from lipcal.tracking.video import write_video
    from tests.helpers.synthface import make_clip

    folder = tmp_path_factory.mktemp("torch_videos")
    paths, inits = [], []
    for seed in (1, 2, 3):
        _, frames, truth, _ = make_clip(10, size=(160, 120), noise=2.0, seed=seed)
        paths.append(folder / f"s{seed}.mp4")
        write_video(paths[-1], frames, fps=30.0, crf=18)
        inits.append(truth[0])
    return paths, inits


@pytest.fixture(scope="module")
def alone(small_videos):
    """Each video tracked alone with TorchLipFlow (the torch backend of lipcal.tracking.track.track_video)."""
    from lipcal.tracking.track import track_video
    from lipcal.tracking.video import iter_frames

    out = []
    for p, init in zip(*small_videos):
        flow = TorchLipFlow([fr.image for fr in iter_frames(p, gray=True)], device="cpu")
        out.append(track_video(p, init=init, flow=flow))
    return out


def test_videos_together_give_the_tracks_of_each_alone(small_videos, alone):
    # Each tracker asks for the same pairs as alone and a pair's field does not depend on what else is in its batch
    # (the same float32 operations on its own rows), so the tracks are equal to the last bit (measured: equal).
    paths, inits = small_videos
    batcher = FT.DenseBatcher(device="cpu")
    seen = []
    together = batch.track_videos(paths, init=inits, batcher=batcher, progress=lambda i, d, t: seen.append(i))
    for a, b in zip(alone, together):
        assert np.array_equal(a.points, b.points) and np.array_equal(a.conf, b.conf)
        assert np.array_equal(a.lower_lip_px, b.lower_lip_px)
    # the three synthetic faces share their geometry, so their crops often share a size and are merged
    assert 0 < batcher.merged_ <= batcher.requests_ and batcher.calls_ < batcher.requests_
    assert batcher.pairs_ >= 3 * 9 and sorted(set(seen)) == [0, 1, 2]


def test_videos_together_find_the_lips_as_each_alone(small_videos):
    # Without init every tracker first finds the lips (lipcal.tracking.face.find_lips with OpenCV's Haar cascade,
    # which is not thread-safe). With one cascade for the process and the trackers side by side, the lips moved by up
    # to 1 px. lipcal.tracking.face gives each thread its own cascade, and the tracks are those found alone.
    from lipcal.tracking.track import track_video
    from lipcal.tracking.video import iter_frames

    paths, _ = small_videos
    alone = [track_video(p, flow=TorchLipFlow([fr.image for fr in iter_frames(p, gray=True)], device="cpu"))
             for p in paths]
    for a, b in zip(alone, batch.track_videos(paths, device="cpu")):
        assert np.array_equal(a.points, b.points) and np.array_equal(a.conf, b.conf)


def test_a_failing_video_does_not_hang_the_others(small_videos, alone, tmp_path):
    from lipcal.errors import VideoError

    paths, inits = small_videos
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video")
    # errors="return": a video that cannot be read, and one that fails mid-way (after some shared rounds, while
    # the others wait on the batcher), each leave the batch; the others are tracked to the end, unchanged
    def progress(i, done, total):
        if i == 0 and done == 5:
            raise RuntimeError("stopped at frame 5")

    out = batch.track_videos([paths[0], bad, paths[1], paths[2]], init=[inits[0], None, inits[1], inits[2]],
                          device="cpu", errors="return", progress=progress)
    assert isinstance(out[0], RuntimeError) and isinstance(out[1], VideoError)
    for a, b in zip(alone[1:], out[2:]):
        assert np.array_equal(a.points, b.points)
    # errors="raise" (default): the first failure stops the others and is raised; the batcher serves again after
    batcher = FT.DenseBatcher(device="cpu")
    with pytest.raises(VideoError, match="bad.mp4"):
        batch.track_videos([paths[0], bad], init=[inits[0], None], batcher=batcher)
    again = batch.track_videos(paths[1:2], init=inits[1:2], batcher=batcher)
    assert np.array_equal(again[0].points, alone[1].points)


def test_the_batcher_merges_requests_of_one_shape(rng, monkeypatch):
    import threading

    imgs = {(40, 48): texture(rng, (40, 48)), (36, 48): texture(rng, (36, 48))}
    reqs = [((40, 48), 1), ((40, 48), 2), ((36, 48), 1), ((40, 48), 1)]   # (crop shape, pairs) per member
    stacks = [(np.stack([imgs[s]] * m), np.stack([shift(imgs[s], 1.5 + k, -0.5)] * m)) for k, (s, m) in
              enumerate(reqs)]
    calls = []
    real = FT.dense_flow
    monkeypatch.setattr(FT, "dense_flow", lambda a, b, **kw: calls.append(a.shape) or real(a, b, **kw))

    def run(batcher, work=stacks):
        out = [None] * len(work)

        def member(k):
            try:
                out[k] = batcher.compute(*work[k])
            except Exception as exc:
                out[k] = exc
            finally:
                batcher.leave()

        batcher.enter(len(work))
        threads = [threading.Thread(target=member, args=(k,)) for k in range(len(work))]
        for th in threads:
            th.start()
        for th in threads:
            th.join(60)
        assert not any(th.is_alive() for th in threads)
        return out

    b = FT.DenseBatcher(device="cpu")
    out = run(b)
    # one round: the three 40x48 requests in one call of 4 pairs, the 36x48 one alone
    assert sorted(calls) == [(1, 36, 48), (4, 40, 48)]
    assert (b.requests_, b.calls_, b.pairs_, b.merged_, b.rounds_) == (4, 2, 5, 3, 1)
    for (p, n), o in zip(stacks, out):
        assert np.array_equal(o, real(p, n, device="cpu"))
    # at most 3 pairs a call: the 40x48 ones in two calls (requests are never split)
    calls.clear()
    b = FT.DenseBatcher(device="cpu", max_pairs=3)
    run(b)
    assert sorted(calls) == [(1, 36, 48), (1, 40, 48), (3, 40, 48)] and b.merged_ == 2
    # a request that makes its merged call fail (float frames) fails alone: the others get their fields
    calls.clear()
    b = FT.DenseBatcher(device="cpu")
    work = stacks[:2] + [(stacks[0][0].astype(np.float32), stacks[0][1])]
    out = run(b, work)
    assert isinstance(out[2], ParameterError) and np.array_equal(out[1], real(*stacks[1], device="cpu"))


def test_track_videos_bad_arguments(small_videos):
    paths, _ = small_videos
    for kw, msg in [(dict(paths=[]), "at least one video"), (dict(paths=str(paths[0])), "list of videos"),
                    (dict(paths=paths, batch=0), "batch must be a positive integer"),
                    (dict(paths=paths, errors="ignore"), "errors must be"),
                    (dict(paths=paths, init=[None]), "one entry per video"),
                    (dict(paths=paths, flow=LipFlow()), "do not pass flow="),
                    (dict(paths=paths, device="cpu", batcher=FT.DenseBatcher()), "not both")]:
        with pytest.raises(ParameterError, match=msg):
            batch.track_videos(**kw)
    with pytest.raises(ParameterError, match="max_pairs"):
        FT.DenseBatcher(max_pairs=0)
    with pytest.raises(ParameterError, match="enter first"):
        FT.DenseBatcher().leave()
    with pytest.raises(ParameterError, match="DenseBatcher"):
        TorchLipFlow([], batcher=object())


def test_fit_tracks_the_videos_together_with_the_torch_backend(small_videos, monkeypatch, tmp_path):
    # lipcal fit --backend torch: one track_videos call in this process for all the videos (unsmoothed, as the
    # gesture fits take them), its time split over the videos, progress per video; then the other stages
    from lipcal.errors import VideoError
    from lipcal.fit import fit_videos, workers
    from lipcal.tracking.track import track_video

    paths, _ = small_videos
    seen, calls = [], []
    real = batch.track_videos
    monkeypatch.setattr(batch, "track_videos", lambda p, **kw: seen.append(kw) or real(p, **kw))
    out = workers.track_together(paths, workers.StageProgress(lambda *c: calls.append(c), len(paths)))
    assert len(seen) == 1 and seen[0]["smooth"] is False
    for p, (tr, wall, cpu) in zip(paths, out):
        assert np.array_equal(tr.points, track_video(p, smooth=False, backend="torch").points) and wall > 0
    assert calls[-1] == ("track", 1000, 1000)
    # the first video that fails stops the others; its error comes out as it is, in process or with workers
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video")
    for jobs in (0, 2):
        with pytest.raises(VideoError, match="bad.mp4"):
            fit_videos([paths[0], bad], backend="torch", jobs=jobs)
