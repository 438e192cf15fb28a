"""Tests of lipcal.fit.workers: the per-video stages in this process and in worker processes."""

from pathlib import Path

import numpy as np
import pytest

from lipcal.errors import ParameterError

ROOT = Path(__file__).resolve().parents[2]
TEXT = "八百标兵奔北坡，炮兵并排北边跑。"
RATES = (117.0, 190.0, 286.0)


def test_jobs_must_be_a_whole_number(tmp_path):
    from lipcal.fit import fit_videos

    f = tmp_path / "v.mp4"
    f.write_bytes(b"not a video")
    for bad in (-1, 1.5, True):
        with pytest.raises(ParameterError, match="jobs"):
            fit_videos([f], jobs=bad)


def test_per_video_work_stays_in_process_off_the_main_thread():
    # a threaded scheduler (or a daemonic Dask worker, which may not have children) runs fits
    # side by side: there the videos are not spread over processes
    import threading

    from lipcal.fit.workers import resolve_jobs

    assert resolve_jobs(None) >= 1 and resolve_jobs(5) == 5 and resolve_jobs(0) == 0
    seen = []
    th = threading.Thread(target=lambda: seen.append(resolve_jobs(2)))
    th.start()
    th.join()
    assert seen == [0]


def test_worker_errors_reach_the_caller_as_the_same_lipcal_error(tmp_path):
    from lipcal.errors import VideoError
    from lipcal.fit import fit_videos

    files = []
    for name in ("a.mp4", "b.mp4"):
        files.append(tmp_path / name)
        files[-1].write_bytes(b"not a video")
    with pytest.raises(VideoError) as in_process:
        fit_videos(files, jobs=0)
    with pytest.raises(VideoError) as workers:
        fit_videos(files, jobs=2)
    # the first video to fail stops the others: in the workers that may be either one
    def shape(err):
        return str(err.value).replace("b.mp4", "a.mp4")

    assert shape(workers) == shape(in_process) and "\n" not in str(workers.value)


@pytest.fixture(scope="module")
def worker_pair():
    """The per-video stages of the fast sample run twice at once, in two worker processes."""
    from lipcal.fit.workers import run_videos

    video = ROOT / "sample_videos" / "fast" / "video.mp4"
    if not video.exists():
        pytest.skip("sample videos not present")
    opts = {"text": None, "backend": "opencv", "mm_per_px": 0.3634, "mouth_width_mm": None, "contact_mm": 0.5}
    calls = []
    a, b = run_videos([video, video], opts, jobs=2, progress=lambda *c: calls.append(c))
    return a, b, calls


def test_worker_processes_agree_on_what_the_profile_is_made_of(worker_pair):
    """Two workers, one video: the tracks and utterances are equal bit for bit, and the gesture fits
    agree on what the profile is built from, each lip's count of gestures (within 10%) and its mean
    step and speed (within 1%; a rate's 95% interval of s is +-12-20%), even where round-off moved a
    stretch of them to another local optimum (the test below). A multi-threaded BLAS made the fits
    differ call to call; the workers load it single-threaded. Progress comes back from the workers."""
    a, b, calls = worker_pair
    assert np.array_equal(a["tracks"].points, b["tracks"].points)
    assert a["utterances"] == b["utterances"]
    for r in ("upper_lip", "lower_lip"):
        ga, gb = a["fits"][r].gestures, b["fits"][r].gestures
        assert abs(len(ga) - len(gb)) <= 0.1 * len(ga)
        for key in ("s", "v"):
            ma, mb = (np.mean([getattr(g, key) for g in gs if g.kind == "opening"]) for gs in (ga, gb))
            assert mb == pytest.approx(ma, rel=0.01)
    assert {c[0] for c in calls} == {"track", "rate", "gestures"}
    assert ("track", 1000, 1000) in calls and ("gestures", 2, 2) in calls


@pytest.mark.xfail(strict=False, reason="known defect (README limits, gesture fit): the fit amplifies round-off "
                   "differences between processes into different local optima; on the fast sample, in a fresh "
                   "clone, 7 of 84 upper-lip gestures of one stretch (4.76-5.6 s) came 0.2-0.8 ms apart in onset "
                   "between the two workers (tracks and utterances equal bit for bit); in this checkout they agree "
                   "to round-off")
def test_worker_processes_give_the_same_numbers(worker_pair):
    """The same two workers: the same gesture fits, to round-off.

    The gesture fits are equal to round-off only: numpy's vectorised sums depend on where an
    array lies in memory, and the same input copied to another address gave change times
    8e-9 s and s 4e-5 (relative) apart in one process (fast sample, BLAS single-threaded).
    So: the same gestures, change times within 1 us, parameters within 1e-3 relative (their
    95% intervals are ~1%)."""
    a, b, _ = worker_pair
    for r in ("upper_lip", "lower_lip"):
        fa, fb = a["fits"][r], b["fits"][r]
        assert len(fa.gestures) == len(fb.gestures) and len(fa.rejected) == len(fb.rejected)
        assert [(g.kind, g.utterance, g.n_frames) for g in fa.gestures] == \
            [(g.kind, g.utterance, g.n_frames) for g in fb.gestures]
        for key, tol in (("onset", 1e-6), ("peak", 1e-6), ("offset", 1e-6)):
            np.testing.assert_allclose([getattr(g, key) for g in fa.gestures],
                                       [getattr(g, key) for g in fb.gestures], rtol=0, atol=tol)
        for key in ("s", "v", "wn", "xi"):
            np.testing.assert_allclose([getattr(g, key) for g in fa.gestures],
                                       [getattr(g, key) for g in fb.gestures], rtol=1e-3)
        np.testing.assert_allclose(fa.changes, fb.changes, rtol=0, atol=1e-6)
        np.testing.assert_allclose(fa.wn, fb.wn, rtol=1e-3)
        np.testing.assert_allclose(fa.xi, fb.xi, rtol=1e-3)
        assert abs(fa.rmse - fb.rmse) <= 1e-3 * fa.rmse


def test_a_video_is_fitted_in_stretches_cut_in_the_pauses_between_rate_groups():
    # Three utterances, the last at another rate: two stretches, cut in the middle of the 2 s pause
    # before it; the merged fit holds each stretch's gestures, in time order, and their pooled residual.
    from lipcal.fit.workers import fit_spans, merge_fits
    from lipcal.gestures import fit_lips
    from lipcal.model import viscoelastic as ve
    from lipcal.rate import Utterance

    t = np.arange(0, 12.0, 1 / 30)
    utts = [Utterance(0.5, 3.0, 8, 192, "audio"), Utterance(4.0, 6.5, 8, 192, "audio"),
            Utterance(8.5, 10.0, 7, 280, "audio")]
    spans = fit_spans(t, utts, ["a", "a", "b"])
    assert spans == [(0, int(np.searchsorted(t, 7.5))), (int(np.searchsorted(t, 7.5)), t.size)]

    def lip(s, onsets):
        return sum(s * (ve.step_response(t - o, xi=0.3, wn=35.0) - ve.step_response(t - o - 0.25, xi=0.3, wn=35.0))
                   for o in onsets)

    onsets = [1.0, 2.0, 4.5, 5.5, 9.0, 9.5]
    up, lo = lip(2.0, onsets), lip(5.0, onsets)
    parts = [fit_lips(t[a:b], up[a:b], lo[a:b], contact_mm=0.3) for a, b in spans]
    merged = merge_fits(parts)
    for r in ("upper_lip", "lower_lip"):
        assert [g.onset for g in merged[r].gestures] == [g.onset for p in parts for g in p[r].gestures]
        assert merged[r].n_frames == sum(p[r].n_frames for p in parts)
        pooled = np.sqrt(sum(p[r].rmse ** 2 * p[r].n_frames for p in parts) / merged[r].n_frames)
        assert merged[r].rmse == pytest.approx(pooled)
    assert len([g for g in merged["lower_lip"].gestures if g.kind == "opening"]) == len(onsets)
    # the merged fit's response is each stretch's, where the stretches' runs lie
    for r, x in (("upper_lip", up), ("lower_lip", lo)):
        model = merged[r].response(t)
        assert len(merged[r].states) == len(merged[r].runs)
        assert np.nanmax(np.abs(model - x)) < 0.05 and np.isfinite(model).mean() > 0.9


def test_the_lips_witness_the_audio_utterances_before_grouping():
    # An audio utterance whose first nucleus (a cough 0.6 s before the lips move) lies outside the
    # lips' speech span loses it; a transcript's utterance (no nuclei) passes as it is.
    from lipcal.fit.workers import witness
    from lipcal.rate import Utterance
    from lipcal.tracking.track import Tracks

    t = np.arange(0, 3, 1 / 30)
    opening = np.where((t > 0.9) & (t < 2.1), 4.0 * (1 + np.cos(2 * np.pi * 4 * t)), 0.0)
    pts = np.zeros((t.size, 6, 2)) + [100.0, 100.0]
    pts[:, 4, 1] += opening                      # lower inner point moves down as the lips open
    tracks = Tracks(t=t, frame=np.arange(t.size), points=pts, conf=np.ones((t.size, 6)),
                    upper_lip_px=np.zeros(t.size), lower_lip_px=opening, width_px=np.full(t.size, 50.0), fps=30.0)
    nuclei = (0.3, 1.0, 1.25, 1.5, 1.75, 2.0)
    audio = Utterance(0.2, 2.1, 6, 60 * 6 / 1.9, "audio", nuclei=nuclei)
    utts, contrib = witness([audio], tracks)
    assert utts[0].syllables == 5 and contrib[0]["removed"] == 1 and contrib[0]["audio"] == 6
    given = Utterance(0.2, 2.1, 6, 60 * 6 / 1.9, "transcript")
    assert witness([given], tracks) == ((given,), None)
