"""Tests of lipcal.tracking.flow on synthetic clips with exact truth (tests/helpers/synthface.py) and sample frames."""

import cv2
import numpy as np
import pytest

from lipcal.tracking.flow import LipFlow, fit_similarity, refine_inner_edges, rts_smooth, track_points
from tests.helpers import SAMPLE_VIDEOS, sample_truth
from tests.helpers.synthface import make_clip


@pytest.fixture(scope="session")
def clip():
    # 60 frames at 320x240: lip openings of up to ~10 px (second-order steps, xi = 0.35,
    # wn = 30 rad/s as in the default profile), head drift of ~3 px, sensor noise sd 2.
    face, frames, truth, traj = make_clip(60, size=(320, 240), noise=2.0, seed=3)
    grays = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
    return face, grays, truth, traj


def _rms(est, truth):
    return np.sqrt(np.mean(np.sum((est - truth) ** 2, axis=2), axis=0))


def _run(grays, truth, **kw):
    lf = LipFlow(**kw).start(grays[0], truth[0])
    steps = [lf.update(g) for g in grays[1:]]
    return lf, np.concatenate([truth[:1], np.stack([s.points for s in steps])]), steps


def test_lipflow_rms_under_half_a_pixel(clip):
    # The goal. LK's error on smooth texture with noise sd 2 is ~0.1 px; the inner
    # points are edges located to ~0.2 px, but where the lips part by about the closed-seam
    # threshold (2.5 px) the closed/open reading can differ from the truth's by up to ~1 px
    # for a frame or two; 0.5 px RMS bounds both.
    _, grays, truth, _ = clip
    _, est, steps = _run(grays, truth)
    rms = _rms(est, truth)
    assert np.all(rms < 0.5), rms
    assert np.all(np.stack([s.conf for s in steps]).mean(axis=0) > 0.5)


def test_lipflow_beats_plain_lk(clip):
    # Plain LK on the six points loses the inner points as soon as the mouth opens
    # (the dark opening pulls the window): errors of many pixels.
    _, grays, truth, _ = clip
    p = truth[0].copy()
    out = [p]
    for a, b in zip(grays[:-1], grays[1:]):
        p = track_points(a, b, p, win=15, fb_max=np.inf).points
        out.append(p)
    plain = _rms(np.stack(out), truth)
    _, est, _ = _run(grays, truth)
    ours = _rms(est, truth)
    assert plain[3:5].min() > 2.0
    assert ours.max() < 0.25 * plain.max()


def test_head_compensation_recovers_a_known_translation():
    # No lip motion, a head translation of up to 4 px: the similarity transform must
    # recover the translation to LK precision (0.1 px) and show no rotation or scale.
    face, frames, truth, traj = make_clip(20, amp=0.0, head_px=4.0, noise=2.0, seed=5)
    grays = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
    lf = LipFlow().start(grays[0], truth[0])
    for i, g in enumerate(grays[1:], start=1):
        st = lf.update(g)
        expect = traj["head"][i] - traj["head"][0]
        np.testing.assert_allclose(st.head[:, 2], expect, atol=0.1)
        np.testing.assert_allclose(st.head[:, :2], np.eye(2), atol=2e-3)
        assert st.head_conf > 0.5


def test_forward_backward_check_rejects_an_occluded_point(rng):
    a = cv2.GaussianBlur((rng.random((120, 120)) * 255).astype(np.uint8), (0, 0), 1.5)
    b = np.roll(a, 2, axis=1)
    b[50:70, 50:70] = cv2.GaussianBlur((rng.random((20, 20)) * 255).astype(np.uint8), (0, 0), 1.5)  # occluder
    pts = np.array([[30.0, 30.0], [60.0, 60.0], [90.0, 90.0]])
    res = track_points(a, b, pts, win=11, fb_max=1.0)
    assert res.ok.tolist() == [True, False, True]
    np.testing.assert_allclose(res.points[[0, 2]] - pts[[0, 2]], [[2, 0], [2, 0]], atol=0.1)


def test_fit_similarity_ignores_outliers(rng):
    src = rng.uniform(0, 100, (30, 2))
    th = np.deg2rad(3.0)
    R = 1.02 * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    dst = src @ R.T + [4.0, -2.0]
    dst[:5] += rng.uniform(5, 10, (5, 2))          # five wild points
    M, inl = fit_similarity(src, dst)
    np.testing.assert_allclose(M[:, :2], R, atol=1e-6)
    np.testing.assert_allclose(M[:, 2], [4.0, -2.0], atol=1e-6)
    assert not inl[:5].any() and inl[5:].all()


def test_rts_keeps_the_peak_of_a_lip_step(rng):
    # A lip opening as the model has it: an underdamped step (xi = 0.35, wn = 31 rad/s,
    # s = 10 px) at 30 fps, its overshoot peak 31% above s at T/2 ~ 0.1 s (3 frames).
    # Measured with 0.15 px noise, the smoothed peak must stay within 3% of the true one.
    fps, xi, wn, s = 30.0, 0.35, 31.0, 10.0
    t = np.arange(45) / fps
    tt = np.clip(t - 0.3, 0, None)
    wd = wn * np.sqrt(1 - xi ** 2)
    x = s * (1 - np.exp(-xi * wn * tt) * (np.cos(wd * tt) + xi / np.sqrt(1 - xi ** 2) * np.sin(wd * tt)))
    z = x + rng.normal(0, 0.15, x.size)
    sm = rts_smooth(z, meas_sd=0.15)
    assert abs(sm.max() - x.max()) < 0.03 * x.max()
    # ... and it bridges a rejected frame near the peak without a jump.
    w = np.ones_like(z)
    k = int(np.argmax(x))
    w[k] = 0.0
    z2 = z.copy()
    z2[k] = 50.0                                  # garbage in the rejected frame is ignored
    sm2 = rts_smooth(z2, meas_sd=0.15, weights=w)
    assert abs(sm2[k] - x[k]) < 0.05 * s


def test_rts_reduces_noise_on_a_slow_signal(rng):
    # A 0.5 Hz signal accelerates by at most 3 (2 pi 0.5)^2 / 30^2 = 0.033 px/frame^2: with a
    # process noise of that order the smoother must remove most of the 0.3 px noise.
    t = np.arange(300) / 30.0
    x = 3 * np.sin(2 * np.pi * 0.5 * t)
    z = x + rng.normal(0, 0.3, t.size)
    sm = rts_smooth(z, meas_sd=0.3, accel_sd=0.03)
    assert np.sqrt(np.mean((sm - x) ** 2)) < 0.5 * 0.3


def test_grouped_median_flow_equals_the_per_point_one(rng):
    # the tracker's one-call median flow over the six helper groups must give exactly the
    # numbers of robust_displacement per group (a speed-up, not a new estimator), also for
    # groups with no accepted helper and for single helpers
    from lipcal.tracking.flow import robust_displacement, robust_groups

    for _ in range(50):
        sizes = rng.integers(1, 30, 6)
        cuts = np.r_[0, np.cumsum(sizes)]
        d = rng.normal(0.0, 3.0, (cuts[-1], 2))
        ok = rng.random(cuts[-1]) < rng.random()
        med, conf = robust_groups(d, ok, cuts)
        for k in range(6):
            m1, c1 = robust_displacement(d[cuts[k]:cuts[k + 1]], ok[cuts[k]:cuts[k + 1]])
            np.testing.assert_array_equal(med[k], m1)
            assert conf[k] == c1


@pytest.mark.parametrize("span,limit,expected", [
    ((5, 8), 100, (0, 16)),      # grown around the centre, clipped at the left edge
    ((95, 99), 100, (84, 100)),  # clipped at the right edge
    ((40, 44), 100, (34, 50)),   # grown symmetrically
    ((10, 60), 100, (10, 60)),   # already wide enough: unchanged
    ((2, 5), 10, (0, 10)),       # image smaller than the minimum: all of it
])
def test_dense_crop_is_grown_to_what_dis_accepts(span, limit, expected):
    # Regression: a collapsed mouth (a mistaken detection) gave DIS a crop under 12 px and
    # OpenCV raised "The input image must have either width or height >= 12".
    from lipcal.tracking.flow import MIN_DENSE_CROP, _grow_span

    lo, hi = _grow_span(*span, MIN_DENSE_CROP, limit)
    assert (lo, hi) == expected
    assert 0 <= lo < hi <= limit and (hi - lo >= MIN_DENSE_CROP or (lo, hi) == (0, limit))


def test_corner_relocation_reaches_a_corner_the_flow_left_behind(clip):
    # On the slow sample the corners spread up to 8 px a frame as the lips close and the flow
    # can lag by 0.07-0.1 mouth widths; the corners' profile match searches 0.1 mouth widths
    # along the corner line, so a corner the flow left 0.07 widths inward is found again (to
    # LK-like precision; 0.5 px as above). Re-registration is off (never confident enough),
    # so the match alone brings them back; it does not feed the flow (corner_feedback off).
    _, grays, truth, _ = clip
    lf = LipFlow(edge_refine=False, reregister_conf=2.0).start(grays[0], truth[0])
    w = lf.mouth_width_
    u = (truth[0][1] - truth[0][0]) / w
    shift = 0.07 * w
    lf.points_ = truth[0].copy()
    lf.points_[0] += shift * u          # both corners moved inward along the line
    lf.points_[1] -= shift * u
    assert shift > 0.05 * w + 1.0       # beyond the reach of the former 0.05-width gate
    step = lf.update(grays[0])
    err = np.linalg.norm(step.points[:2] - truth[0][:2], axis=1)
    assert np.all(err < 0.5), err
    lf.settings = lf.settings.replace(corner_gate=0.05)   # the former gate: the match cannot reach them
    lf.points_ = truth[0].copy()
    lf.points_[0] += shift * u
    lf.points_[1] -= shift * u
    err = np.linalg.norm(lf.update(grays[0]).points[:2] - truth[0][:2], axis=1)
    assert np.all(err > 1.0), err


@pytest.mark.skipif(not (SAMPLE_VIDEOS / "slow" / "video.mp4").exists(), reason="sample videos not present")
def test_corner_profile_mostly_outside_the_mouth_follows_a_spreading_mouth(sample_videos):
    # The slow sample's frames 126, 127 and 147: the mouth spreads by 8-9 px in a frame as the
    # lips close, and the flow left the corners 10-11 px inside. Matched from 6 px inside, the
    # reference profile along the corner line lands short of the spread corners: the lips
    # inside are stretched, the skin outside much less. With a quarter of the profile inside
    # the match lands nearer each corner (by 0.6-1.5 px in these frames; 0.3 px asked) and the
    # full profile stays over 1.5 px off (the stretch it cannot follow).
    from lipcal.tracking.video import iter_frames

    folder = sample_videos / "slow"
    truth = sample_truth(folder)
    want = (126, 127, 147)
    frames = {f.index: f.image for f in iter_frames(folder / "video.mp4", gray=True, stop=148)
              if f.index in (0,) + want}
    for i in want:
        err = {}
        for inside in (0.25, 1.0):
            lf = LipFlow(corner_inside=inside)
            lf.start(frames[0], truth[0])
            p = truth[i].copy()
            u = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
            p[0] += 6.0 * u
            p[1] -= 6.0 * u
            lf._refine_corners(frames[i], p)
            err[inside] = np.linalg.norm(p[:2] - truth[i][:2], axis=1)
        assert np.all(err[1.0] > 1.5) and np.all(err[0.25] < err[1.0] - 0.3), (i, err)


def test_outer_relocation_finds_a_border_the_flow_missed(clip):
    # After a fast closure the chained flow of a lip's outer border can be confidently wrong
    # by 2-3 px (the slow sample's upper outer point, 15 frames): the profile match across the
    # corner line (reach outer_gate = 0.03 mouth widths) puts both outer points back on their
    # borders. Re-registration (it would take back a chain this near) and the inner edges are
    # off, so only the match can do it.
    _, grays, truth, _ = clip
    for refine in (True, False):
        lf = LipFlow(edge_refine=False, drift_correction=False, outer_refine=refine).start(grays[0], truth[0])
        off = min(2.5, 0.8 * lf.settings.outer_gate * lf.mouth_width_)
        assert off > 1.5 and lf.mouth_width_ >= lf.settings.outer_refine_min_width   # (smaller mouths: no match, see
        # tests/badinput/test_pictures.py::test_heavy_compression_tracks_with_flags)
        lf.points_ = truth[0] + np.array([[0, 0], [0, 0], [0, -off], [0, 0], [0, 0], [0, off]])
        step = lf.update(grays[0])
        err = np.abs(step.points[[2, 5], 1] - truth[0][[2, 5], 1])
        if refine:
            assert np.all(err < 0.5), err
        else:
            assert np.all(err > 1.0), err


def test_confident_reregistration_undoes_a_drifted_chain(clip):
    # A chain that has drifted (here: every point moved 5 px to the right, beyond the
    # few-px gate of re-registration) is pulled back by a confident registration to the
    # reference appearance. The frame is the reference itself, so the right answer is the
    # reference points; corners (textured skin and lip, not an edge the snapping moves)
    # come back to LK precision (~0.1 px; 0.5 px allows the noise-free texture's bias).
    _, grays, truth, _ = clip
    # (corner_refine off: the corners' own re-location would bring them back too, see below.)
    for conf, back in ((0.8, True), (2.0, False)):   # 2.0: never confident enough (the old rule)
        lf = LipFlow(edge_refine=False, corner_refine=False, reregister_conf=conf).start(grays[0], truth[0])
        lf.points_ = truth[0] + [5.0, 0.0]
        step = lf.update(grays[0])
        err = np.linalg.norm(step.points[:2] - truth[0][:2], axis=1)
        if back:
            assert np.all(err < 0.5), err
            assert step.drift_corrected[:2].all()
        else:
            assert np.all(err > 2.0), err


def test_corner_refinement_brings_a_slid_corner_back(clip):
    # A corner the flow let slide 3 px along the corner line and 1 px across it (what the
    # lip tissue does when the lips spread) is put back where the reference frame's
    # profiles along and across the corner line match: on the reference frame itself
    # that is the true corner, to the profile matching's sub-sample precision (0.25 px
    # steps refined by a parabola: ~0.1 px; 0.3 px allows the sensor noise).
    _, grays, truth, _ = clip
    for refine in (True, False):
        lf = LipFlow(corner_refine=refine, drift_correction=False, edge_refine=False).start(grays[0], truth[0])
        lf.points_ = truth[0] + np.array([[-3.0, 1.0], [3.0, 1.0], [0, 0], [0, 0], [0, 0], [0, 0]])
        step = lf.update(grays[0])
        err = np.linalg.norm(step.points[:2] - truth[0][:2], axis=1)
        if refine:
            assert np.all(err < 0.3), err
        else:
            assert np.all(err > 2.0), err


def test_corner_helpers_lie_on_the_corner_line():
    # A corner's helpers are a row along the line through both corners (here tilted by
    # 20 degrees), so that the lower lip's opening, which carries half of a square of
    # helpers around the corner with it, cannot drag the corner down (on mouths at least
    # corner_row_min_width, 40 px, wide; this one is 80 px).
    rng = np.random.default_rng(3)
    img = cv2.GaussianBlur((rng.random((200, 240)) * 255).astype(np.uint8), (0, 0), 1.5)
    a = np.deg2rad(20.0)
    u = np.array([np.cos(a), np.sin(a)])
    c = np.array([120.0, 100.0])
    n = np.array([-u[1], u[0]])
    pts = np.array([c - 40 * u, c + 40 * u, c - 12 * n, c - 1 * n, c + 1 * n, c + 14 * n])
    lf = LipFlow(head_compensation=False).start(img, pts)
    for k in (0, 1):
        off = lf.offsets_[k]
        assert off.shape[0] >= 5
        np.testing.assert_allclose(off @ n, 0.0, atol=1e-9)          # on the line
        assert np.ptp(off @ u) == pytest.approx(2 * max(2.0, 80.0 / 12.0))
    for k in (2, 5):                                                  # outer points: a square
        assert np.ptp(lf.offsets_[k][:, 1]) > 0
    # A mouth narrower than corner_row_min_width (here 30 px) keeps the square around each corner.
    narrow = np.array([c - 15 * u, c + 15 * u, c - 6 * n, c - 1 * n, c + 1 * n, c + 7 * n])
    lf = LipFlow(head_compensation=False).start(img, narrow)
    for k in (0, 1):
        assert np.ptp(lf.offsets_[k] @ n) > 0


def test_middle_points_stay_on_the_face_midline_when_a_corner_is_off(clip):
    # One corner 4 px off along the corner line (a lagging corner when the lips spread
    # fast): placed at their rest fraction of the corner-to-corner line, the middle points
    # would move 2 px sideways with it; on the face's midline (where the head's motion
    # takes their reference place) they stay within the flow's precision (0.3 px).
    # Without a head estimate (no skin points tracked) the rest fraction is all there is.
    _, grays, truth, _ = clip
    for midline, head, moved in (("head", True, False), ("fraction", True, True), ("head", False, True)):
        lf = LipFlow(drift_correction=False, corner_refine=False, edge_refine=False,
                     head_compensation=head, midline=midline).start(grays[0], truth[0])
        lf.points_ = truth[0] + np.array([[-4.0, 0], [0, 0], [0, 0], [0, 0], [0, 0], [0, 0]])
        step = lf.update(grays[0])
        dx = np.abs(step.points[2:6, 0] - truth[0][2:6, 0])
        if moved:
            assert np.all(dx > 1.5), dx
        else:
            assert np.all(dx < 0.3), dx


def test_closed_lips_bring_a_stray_inner_point_back_to_the_seam(clip):
    # Lips closed as at rest (frame 0; the outer points as far apart as then), the lower
    # inner point on the seam and the upper one left 2.2 px up inside its lip (what the flow
    # does when the lips close fast; beyond the 1.5 px gate of edge snapping, inside the
    # edge search's 2.6 px radius for this 64 px mouth): both inner points go to the seam,
    # which the edge search finds to sub-pixel precision (0.5 px bounds the seam's
    # darkest-row estimate under sensor noise sd 2). Without the rule the stray point stays.
    _, grays, truth, _ = clip
    for gap, back in ((0.005, True), (None, False)):
        lf = LipFlow(drift_correction=False, corner_refine=False, seam_gap=gap).start(grays[0], truth[0])
        lf.points_ = truth[0] + np.array([[0, 0], [0, 0], [0, 0], [0, -2.2], [0, 0], [0, 0]])
        step = lf.update(grays[0])
        err = abs(step.points[3, 1] - truth[0][3, 1])
        assert (err < 0.5) if back else (err > 1.5), err


def _column_mouth(inside, lo, hi):
    """A 40x40 mouth column: skin, upper lip (rows 6-16 at 100), ``inside`` over rows lo..hi-1, lower lip, skin."""
    img = np.full((40, 40), 150, np.uint8)
    img[6:31] = 100
    img[lo:hi] = inside
    return img


def test_inner_edges_read_a_narrow_band_of_teeth_as_an_opening():
    # Lips parted by 4 px over bright teeth (rows 17-20): the edges step up at 16.5 and down at
    # 20.5 (noise-free, one-pixel steps: the centroid of the differences is exact). Closer than
    # closed_gap, they were taken for a closed seam and both points put on the "darkest" row
    # of the teeth band (a lip row; on the slow sample 1.3 px above the upper inner point).
    img = _column_mouth(170, 17, 21)
    pts = np.array([[10, 18], [30, 18], [20, 6], [20, 16.8], [20, 20.2], [20, 30]], float)
    yu, yl, ok = refine_inner_edges(img, pts, closed_gap=5.0)
    assert ok and abs(yu - 16.5) < 0.05 and abs(yl - 20.5) < 0.05, (yu, yl)
    # The same band dark is the seam of closed lips: both points on it (its darkest rows 18-19).
    seam = _column_mouth(40, 18, 20)
    yu, yl, ok = refine_inner_edges(seam, pts, closed_gap=5.0)
    assert ok and yu == yl and abs(yu - 18.5) < 0.05, (yu, yl)
    # Points on either side of the seam the wrong way round (the upper one just below it, as
    # the flow leaves them at a closure): the teeth's reading is nearer, its rise below its fall,
    # crossed: a dark band, the seam (on the slow sample, read as an opening, the next one was
    # lost 2-3 px inside the upper lip for 10 frames).
    crossed = pts.copy()
    crossed[3, 1], crossed[4, 1] = 19.3, 17.7
    yu, yl, ok = refine_inner_edges(seam, crossed, closed_gap=5.0)
    assert ok and yu == yl and abs(yu - 18.5) < 0.05, (yu, yl)


def test_a_seam_takes_both_inner_points_from_beyond_the_open_edge_gate():
    # Closed lips, both inner points left 2.2 px up inside the upper lip (the flow carried from
    # open to closed lips; on the slow sample 1.3-1.8 px for 5 frames): beyond the 1.5 px gate
    # of open edges, within the seam's (0.02 x this 128 px mouth = 2.56 px). Both go to the
    # seam (0.5 px bounds its darkest-row estimate under sensor noise sd 2); with the seam
    # held to the open edges' gate they stay.
    face, frames, truth, _ = make_clip(2, size=(640, 480), noise=2.0, seed=3)
    gray = cv2.cvtColor(frames[0], cv2.COLOR_BGR2GRAY)
    assert truth[0][4, 1] - truth[0][3, 1] < 0.05                      # closed
    for gate, back in ((0.02, True), (None, False)):
        lf = LipFlow(drift_correction=False, corner_refine=False, seam_snap_gate=gate).start(gray, truth[0])
        assert 1.5 < 2.2 < 0.02 * lf.mouth_width_
        lf.points_ = truth[0] + np.array([[0, 0], [0, 0], [0, 0], [0, -2.2], [0, -2.2], [0, 0]])
        err = np.abs(lf.update(gray).points[3:5, 1] - truth[0][3:5, 1])
        assert np.all(err < 0.5) if back else np.all(err > 1.5), err


def test_dense_step_only_where_lk_fails_and_as_accurate(clip):
    # DIS as a fallback: LK from the motion model's prediction, checked forward-backward, is
    # kept where every point's helpers pass; DIS then LK run only in the other frames. Where
    # the check passes both paths end in the same LK minimum, so the points are as accurate
    # as with DIS every frame: per point within 0.05 px RMS of it (LK's precision on this
    # texture and noise is ~0.1 px; the two differ by only part of that), and DIS runs in
    # fewer frames (here the lips move a few px a frame, which LK's pyramid follows).
    _, grays, truth, _ = clip
    runs = {}
    for fallback in (True, False):
        lf = LipFlow(dense_fallback=fallback).start(grays[0], truth[0])
        est = np.concatenate([truth[:1], np.stack([lf.update(g).points for g in grays[1:]])])
        runs[fallback] = (_rms(est, truth), lf.n_dense_)
    assert runs[False][1] == len(grays) - 1
    assert runs[True][1] < 0.5 * (len(grays) - 1), runs[True][1]
    assert np.all(runs[True][0] <= runs[False][0] + 0.05), runs


def test_small_mouths_run_the_dense_step_every_frame(clip):
    # A 16 px mouth (the clip at a quarter size, like carphone's): DIS's crop is under
    # fallback_min_crop, where DIS costs no more than the first LK pass, so it runs every frame.
    _, grays, truth, _ = clip
    small = [cv2.resize(g, (g.shape[1] // 4, g.shape[0] // 4), interpolation=cv2.INTER_AREA) for g in grays[:8]]
    lf = LipFlow().start(small[0], (truth[0] + 0.5) / 4 - 0.5)
    x0, y0, x1, y1 = lf._dense_crop(lf.helpers0_all_, small[0].shape)
    assert (x1 - x0) * (y1 - y0) < lf.settings.fallback_min_crop
    for g in small[1:]:
        lf.update(g)
    assert lf.n_dense_ == len(small) - 1


def test_dense_field_does_not_depend_on_an_earlier_small_crop(clip):
    # OpenCV's DIS object chooses other scales for a crop too small for its finest scale (longer side under
    # ~46 px at scale 1) and keeps them: every later field, on any crop, would come at finest scale 0 (about 4x
    # slower, another field). LipFlow sets the object back after each call, so a field depends on its own crop:
    # after a small crop, a large one gives exactly what a fresh tracker gives.
    _, grays, truth, _ = clip
    a, b = grays[10], grays[11]
    helpers = truth[10][[0, 1, 2, 5]]
    cuts = np.array([0, 1, 2, 3, 4])
    fresh = LipFlow().start(grays[0], truth[0])
    want = fresh._dense_displacements(a, b, helpers, cuts)
    lf = LipFlow().start(grays[0], truth[0])
    tiny = np.array([[60.0, 60.0], [62.0, 60.0], [61.0, 59.0], [61.0, 61.0]])
    lf.mouth_width_ = 2.0                  # a collapsed mouth: DIS's crop grown to 16x16 px
    lf._dense_displacements(a, b, tiny, cuts)
    lf.mouth_width_ = fresh.mouth_width_
    assert (lf.dis_.getFinestScale(), lf.dis_.getPatchSize()) == lf.dis_settings_ == (1, 8)
    np.testing.assert_array_equal(lf._dense_displacements(a, b, helpers, cuts), want)
