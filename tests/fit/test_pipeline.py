"""Tests of lipcal.fit.pipeline: closed loop through the synthesizer, bad input, determinism, the CLI."""

import json
from pathlib import Path

import numpy as np
import pytest

from lipcal.cli import main
from lipcal.errors import NotEnoughDataError, ParameterError
from lipcal.fit import fit_from_gestures, fit_observations, fit_trajectories, utterance_groups
from lipcal.gestures import Gesture
from lipcal.identify import Trajectory
from lipcal.infer import observations_from_profile
from lipcal.profile import Profile, default_profile, load_profile
from lipcal.rate import Utterance

ROOT = Path(__file__).resolve().parents[2]
TEXT = "八百标兵奔北坡，炮兵并排北边跑。"
RATES = (117.0, 190.0, 286.0)


def speaker():
    """The sample videos' speaker (differs from the default by > 10% everywhere), else the default."""
    path = ROOT / "sample_videos" / "profile.json"
    return load_profile(path) if path.exists() else default_profile()


@pytest.fixture(scope="session")
def closed_loop_data():
    """Synthesize at three rates, add tracking-like noise, fit the trajectories."""
    from lipcal.synth import animate

    prof = speaker()
    rng = np.random.default_rng(20091127)
    anims, utts = [], []
    for rate in RATES:
        a = animate(TEXT, profile=prof, rate=rate, fps=30.0)
        anims.append(a)
        syl = a.syllables
        dur = syl[-1].end - syl[0].start
        utts.append((Utterance(syl[0].start, syl[-1].end, len(syl), 60 * len(syl) / dur, "given"),))
    groups = utterance_groups(utts)
    trajs = {}
    for g in groups:
        (vi, _), = g.utterances
        a = anims[vi]
        contact = a.aperture < 0.3
        for r in ("upper_lip", "lower_lip"):
            # 0.1 mm noise (a third of a pixel at 0.36 mm/px); switch times known to 10 ms
            x = getattr(a, r) + rng.normal(0, 0.1, a.t.size)
            sw = sorted(h.onset + rng.normal(0, 0.01) for h in a.gestures if h.region == r)
            sw = tuple(s for s in sw if a.t[0] < s < a.t[-1])
            trajs[(g.label, r)] = [Trajectory(a.t, x, switches=sw, mask=~contact)]
    return prof, anims, trajs, groups


@pytest.fixture(scope="session")
def closed_loop(closed_loop_data):
    prof, anims, trajs, groups = closed_loop_data
    return prof, anims, fit_trajectories(trajs, groups, seed=0)


def test_closed_loop_recovers_the_speaker(closed_loop):
    prof, anims, res = closed_loop
    post = res.posterior
    # at 286 syllables/min and 30 fps a 14-syllable utterance may leave fewer than MIN_GESTURES
    # steps above 0.5 mm (then that rate is left out, with a warning); two rates must remain
    assert len(res.groups) >= 2
    for i, g in enumerate(res.groups):
        a = anims[g.utterances[0][0]]
        for r in ("upper_lip", "lower_lip"):
            truth = a.regions[r]
            at = post.at_rates[r][i]
            # 14 syllables give ~14 opening steps whose sizes spread by ~40% (coarticulated
            # targets), so the mean is known to ~11%: the truth must lie in the 95% interval,
            # and within 25% (about two standard errors) of the posterior mean
            assert at["s"].contains(truth.s) and at["v"].contains(truth.v), (i, r)
            assert at["s"].mean == pytest.approx(truth.s, rel=0.25), (i, r)
            assert at["v"].mean == pytest.approx(truth.v, rel=0.25), (i, r)
    for r in ("upper_lip", "lower_lip"):
        assert abs(post.estimates[f"{r}.xi"].mean - prof.region(r).xi.mean) < 0.05
    # with ~14 gestures per rate the strategy evidence need not be decisive; a decisive label must be
    # right, and the true class must keep some posterior probability
    probs = post.strategy.probabilities
    if probs[post.strategy.label] >= 0.9:
        assert post.strategy.label == prof.strategy.label
    assert probs[prof.strategy.label] >= 0.05
    p = res.profile
    assert isinstance(p, Profile) and p.data["provenance"]["seed"] == 0
    assert len(p.data["rates"]) == len(res.groups) and p.data["rates"][0]["lower_lip"]["gestures"] >= 5
    # the upper lip's knee is seen in three rates; with two it is a line, as the lower lip's
    assert p.region("upper_lip").force_block["model"] == ("piecewise_linear" if len(res.groups) >= 3 else "linear")
    assert p.region("lower_lip").force_block["model"] == "linear"


def test_same_seed_same_profile():
    obs = observations_from_profile(default_profile(), [190.0], n=12)
    a, b = fit_observations(obs, seed=4), fit_observations(obs, seed=4)
    da, db = a.profile.to_dict(), b.profile.to_dict()
    da["provenance"].pop("created"), db["provenance"].pop("created")
    assert da == db


def test_single_rate_profile_says_what_is_not_identifiable():
    res = fit_observations(observations_from_profile(default_profile(), [190.0], n=12), seed=0)
    p = res.profile
    assert p.strategy.label == "undetermined" and p.strategy.speed_share is None
    for r in ("upper_lip", "lower_lip"):
        fb = p.region(r).force_block
        assert fb["model"] == "constant" and "not identifiable" in fb["note"]
    assert any("not identifiable" in w for w in res.warnings)


def test_rate_outside_the_model_range_is_flagged():
    res = fit_observations(observations_from_profile(default_profile(), [80.0], n=12), seed=0)
    assert any("80 syllables/min lies outside" in w for w in res.warnings)
    assert any("outside" in w for w in res.profile.data["diagnostics"]["warnings"])


def _gesture(onset, s, v=100.0, region="lower_lip"):
    return Gesture(region, "opening", onset, onset + 0.05, onset + 0.1, s, v, 30.0, 0.35, 0.05, 5)


def test_too_few_gestures_says_how_many():
    utts = [Utterance(0.0, 2.0, 6, 180.0, "given")]
    gestures = [_gesture(0.2 + 0.3 * i, 5.0 + 0.1 * i) for i in range(3)]
    gestures += [_gesture(0.2 + 0.3 * i, 2.0 + 0.1 * i, region="upper_lip") for i in range(3)]
    with pytest.raises(NotEnoughDataError) as err:
        fit_from_gestures(gestures, utts)
    assert err.value.found == 3 and err.value.needed == 5
    assert "3 opening gestures" in str(err.value)


def test_fit_from_gestures_single_rate(rng):
    utts = [Utterance(0.0, 4.0, 12, 180.0, "given")]
    gestures = []
    for region, s0 in (("lower_lip", 6.0), ("upper_lip", 3.0)):
        for i in range(12):
            s = s0 * np.exp(rng.normal(0, 0.15))
            gestures.append(Gesture(region, "opening", 0.1 + 0.3 * i, 0.15 + 0.3 * i, 0.25 + 0.3 * i, s,
                                    s * 18.0, 30.0, 0.35 + rng.normal(0, 0.02), 0.05, 5, dynamics="local"))
    res = fit_from_gestures(gestures, utts, seed=1)
    est = res.posterior.estimates
    assert est["lower_lip.xi"].contains(0.35)
    assert est["lower_lip.s_ref"].contains(6.0) and est["upper_lip.s_ref"].contains(3.0)
    assert res.profile.strategy.label == "undetermined"


def test_cli_fit_errors(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["fit", str(tmp_path / "missing.mp4"), "-o", str(out)]) == 2
    assert "no such video file" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit):
        main(["fit", "x.mp4", "-o", str(out), "--mm-per-px", "0.3", "--mouth-width-mm", "50"])


def test_fit_videos_rejects_bad_arguments(tmp_path):
    from lipcal.fit import fit_videos

    with pytest.raises(ParameterError):
        fit_videos([])
    f = tmp_path / "v.mp4"
    f.write_bytes(b"not a video")
    with pytest.raises(ParameterError):
        fit_videos([f], text="八", transcript=tmp_path / "t.txt")


def _gesture_set(rng, onset0, n, s_lower, s_upper, wn=40.0, xi=0.3):
    out = []
    for region, s0 in (("lower_lip", s_lower), ("upper_lip", s_upper)):
        for i in range(n):
            s = s0 * np.exp(rng.normal(0, 0.1))
            # v = s / (T/4) = 2 s wd / pi (eq. 7)
            v = 2 * s * wn * np.sqrt(1 - xi**2) / np.pi
            out.append(Gesture(region, "opening", onset0 + 0.3 * i, onset0 + 0.3 * i + 0.05, onset0 + 0.3 * i + 0.1,
                               s, v, wn, xi + rng.normal(0, 0.01), 0.05, 5, dynamics="local"))
    return out


def test_gesture_fits_stand_in_where_pooled_identification_is_impossible(rng):
    # At fast rates the lips touch for much of each syllable: the pooled model can have more
    # parameters than unmasked frames. The gesture-by-gesture fits then make the group's data.
    utts = [(Utterance(0.0, 4.0, 8, 120.0, "given"),), (Utterance(0.0, 4.0, 18, 270.0, "given"),)]
    groups = utterance_groups(utts)
    assert len(groups) == 2
    slow = _gesture_set(rng, 0.1, 12, 7.0, 3.0)
    fast = _gesture_set(rng, 0.1, 12, 4.0, 1.7, wn=57.0)
    fast.append(Gesture("lower_lip", "opening", 3.9, 3.95, 4.0, 40.0, 3000.0, 57.0, 0.3, 0.05, 5))  # a wild fit
    fallback = {}
    for g, gs in zip(groups, (slow, fast)):
        for r in ("upper_lip", "lower_lip"):
            fallback[(g.label, r)] = tuple(x for x in gs if x.region == r)
    # no trajectory can be identified: without the gesture fits nothing is left to fit
    with pytest.raises(NotEnoughDataError):
        fit_trajectories({}, groups, seed=0)
    res = fit_trajectories({}, groups, seed=0, fallback_gestures=fallback)
    assert len(res.groups) == 2
    used = res.profile.data["diagnostics"]["gestures"]["from_gesture_fits"]
    assert len(used) == 4
    fast_lower = [g for g in res.groups if g.label == groups[1].label][0].gestures["lower_lip"]
    # the 40 mm outlier (10x the others) is beyond 5 robust sd and is not used
    assert len(fast_lower) == 12 and max(x.s for x in fast_lower) < 10.0


def test_fit_videos_passes_the_backend_to_the_tracker():
    from lipcal.fit import fit_videos

    video = ROOT / "sample_videos" / "fast" / "video.mp4"
    with pytest.raises(ParameterError, match="backend"):
        fit_videos([video], backend="cuda")


@pytest.fixture(scope="session", params=["three videos", "one video"])
def sample_fit(request):
    """The sample speaker fitted from its three videos of one rate each, or from its one video of three rates."""
    from lipcal.fit import fit_videos

    folder = ROOT / "sample_videos"
    labels = ("slow", "habitual", "fast")
    if request.param == "one video":
        if not (folder / "speaker.mp4").exists():
            pytest.skip("sample videos not present")
        whole = json.loads((folder / "speaker.truth.json").read_text())
        res = fit_videos(folder / "speaker.mp4", mm_per_px=whole["mm_per_px"], seed=0)
        return res, whole["rates"], load_profile(folder / "profile.json")
    if not all((folder / lab / "video.mp4").exists() for lab in labels):
        pytest.skip("sample videos not present")
    truth = {lab: json.loads((folder / lab / "truth.json").read_text()) for lab in labels}
    res = fit_videos([folder / lab / "video.mp4" for lab in labels], mm_per_px=truth["slow"]["mm_per_px"], seed=0)
    return res, truth, load_profile(folder / "profile.json")


def _truth_and_intervals(res, truth, true_profile):
    """(name, true value, Estimate) for every parameter the sample videos know the truth of."""
    prof = res.profile
    rows = []
    for r in ("upper_lip", "lower_lip"):
        for k in ("xi", "wn", "s_ref", "v_ref"):
            rows.append((f"{r}.{k}", getattr(true_profile.region(r), k).mean, getattr(prof.region(r), k)))
    for g, rec in zip(res.groups, res.profile.to_dict()["rates"]):
        tr = truth[g.label]
        us = tr["utterances"]
        rate = 60.0 * sum(u["syllables"] for u in us) / sum(u["end"] - u["start"] for u in us)
        rows.append((f"{g.label}.rate", rate, g.rate))
        for i, r in enumerate(("upper_lip", "lower_lip")):
            at = res.posterior.at_rates[r][[x.label for x in res.groups].index(g.label)]
            for k in ("s", "v", "wn"):
                rows.append((f"{g.label}.{r}.{k}", tr["regions"][r][k], at[k]))
    return rows


def test_sample_videos_truth_inside_the_95_intervals(sample_fit):
    """The sample videos (three of one rate each, or one of three rates: the groups are found by rate,
    one per rate): the 95% intervals of the 8 parameters and of s, v, wn and the rate at each
    rate (29 in all) hold the truth as calibrated intervals should. Even perfectly calibrated, 29
    intervals miss on average 1.45 times and 4 or more with probability 0.055 (binomial, 0.05 per
    interval; the intervals share data, which widens that spread): at most 3 misses are allowed."""
    res, truth, true_profile = sample_fit
    assert [g.label for g in res.groups] == ["slow", "habitual", "fast"]
    rows = _truth_and_intervals(res, truth, true_profile)
    assert len(rows) == 29
    misses = [(name, value, (est.lo, est.hi)) for name, value, est in rows if not est.contains(value)]
    assert len(misses) <= 3, misses
    assert res.profile.strategy.label == true_profile.strategy.label


def test_one_video_is_tracked_in_pieces_cut_in_a_pause(sample_fit):
    """With two workers or more the one video is tracked in two pieces side by side, cut in the
    middle of a pause of at least SEAM_PAUSE_S nearest its middle (the truth test above holds with it)."""
    from lipcal.fit.workers import SEAM_PAUSE_S, available_cores

    res, truth, _ = sample_fit
    if len(res.videos) != 1 or available_cores() < 2:
        pytest.skip("the one-video fit with two workers or more")
    seams = res.profile.data["diagnostics"]["tracking"][0]["seams_s"]
    assert len(seams) == 1
    spans = sorted((u["start"], u["end"]) for lab in ("slow", "habitual", "fast") for u in truth[lab]["utterances"])
    pauses = [(a[1], b[0]) for a, b in zip(spans, spans[1:])]
    assert any(a + SEAM_PAUSE_S / 2 - 0.1 <= seams[0] <= b - SEAM_PAUSE_S / 2 + 0.1 for a, b in pauses), (seams, pauses)


def test_sample_truth_table_tool_counts_the_tests_29(sample_fit, tmp_path, capsys):
    """tools/sample_truth_table.py (the README's table) reads the written profile as the test above
    reads the fit: the same 29 truths and intervals, the same misses."""
    from lipcal.profile import save_profile

    res, truth, true_profile = sample_fit
    expected = _truth_and_intervals(res, truth, true_profile)
    path = tmp_path / "profile.json"
    save_profile(res.profile, path)
    import tools.sample_truth_table as tool

    got = tool.rows(json.loads(path.read_text(encoding="utf-8")), ROOT / "sample_videos")
    assert [name for name, _, _ in got] == [name for name, _, _ in expected]
    for (_, t_got, (m, lo, hi)), (_, t_exp, est) in zip(got, expected):
        assert t_got == pytest.approx(t_exp, rel=1e-12)
        assert (m, lo, hi) == pytest.approx((est.mean, est.lo, est.hi), rel=1e-9)
    assert tool.main([str(path)]) == 0
    misses = sum(not est.contains(value) for _, value, est in expected)
    assert f"outside their 95% intervals: {misses} of 29" in capsys.readouterr().out
    assert tool.main([str(tmp_path / "none.json")]) == 2
    assert "write a profile with `make demo`" in capsys.readouterr().err
    # renderings without a profile.json of their own take the speaker's with --truth
    other = tmp_path / "renders"
    other.mkdir()
    (other / "speaker.truth.json").write_bytes((ROOT / "sample_videos" / "speaker.truth.json").read_bytes())
    for lab in ("slow", "habitual", "fast"):
        (other / lab).mkdir(parents=True)
        (other / lab / "truth.json").write_bytes((ROOT / "sample_videos" / lab / "truth.json").read_bytes())
    assert tool.main([str(path), "--samples", str(other)]) == 2
    assert "give --truth" in capsys.readouterr().err
    assert tool.main([str(path), "--samples", str(other), "--truth", str(ROOT / "sample_videos" / "profile.json")]) == 0
    assert f"outside their 95% intervals: {misses} of 29" in capsys.readouterr().out


def test_unreadable_transcript_is_named_before_any_work(tmp_path):
    # The transcript goes through lipcal.textfile: a GBK-encoded one (a Chinese Windows default)
    # is refused as not UTF-8, naming it, before the video is even tracked.
    from lipcal.fit import fit_videos

    video = tmp_path / "v.mp4"
    video.write_bytes(b"")          # never opened: the transcript is checked first
    gbk = tmp_path / "t.txt"
    gbk.write_bytes("八百标兵奔北坡".encode("gbk"))
    with pytest.raises(ParameterError, match=r"^transcript .*t\.txt is not UTF-8 text"):
        fit_videos([video], transcript=gbk)
    with pytest.raises(ParameterError, match=r"^transcript .*none\.txt does not exist"):
        fit_videos([video], transcript=tmp_path / "none.txt")


def test_the_sample_fit_is_kept_and_its_report_drawn_again_the_same(sample_fit, tmp_path):
    """The record of a real fit: a step-response fit for every rate group, the fastest included (from the
    gesture fits where the pooled one cannot resolve its openings), the audio's nuclei per video, and
    files beside the profile from which the same report is drawn again."""
    import re

    from lipcal.profile import save_profile
    from lipcal.report import redraw_report, write_report
    from lipcal.results import FitRecord, kept_files, kept_names, write_results

    res, _, _ = sample_fit
    rec = FitRecord.from_fit(res)
    labels = [g.label for g in res.groups]
    assert [(f.group, f.region) for f in rec.step_fits] == [(g, r) for g in labels for r in ("upper_lip", "lower_lip")]
    assert all(v.nuclei.size > 10 and v.utterances for v in rec.videos)
    path = tmp_path / "p.json"
    save_profile(res.profile, path)
    written = write_results(res, path)
    names = kept_names(res.videos)
    kept = kept_files(path, names)
    if len(res.videos) > 1:
        assert names == ["slow-video", "habitual-video", "fast-video"]
    assert set(written) == {*kept.tracks, *kept.utterances, *kept.textgrids, kept.gestures, kept.posterior}
    back = FitRecord.read(path)
    assert back.tables()["rates"] == rec.tables()["rates"]
    def kinds(gestures):
        return [(g.video, g.region, g.status) for g in gestures]

    assert kinds(back.gestures) == kinds(rec.gestures)
    assert [f.group for f in back.step_fits] == [f.group for f in rec.step_fits]
    if len(res.videos) > 1:
        return                      # drawn once, from the one video
    first = write_report(rec, tmp_path / "first")
    again = redraw_report(path, tmp_path / "again")
    text = [re.sub(r"src='data:[^']*'", "", f.html.read_text("utf-8")) for f in (first, again)]
    assert text[0] == text[1]
    assert [p.name for p in first.images] == [p.name for p in again.images]
    assert "rate_check.png" in [p.name for p in first.images]
