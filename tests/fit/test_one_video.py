"""``lipcal fit`` on one video: one rate or several, tracks and utterances given or kept, nothing lost.

The inputs here are the sample videos' true lip points (a "lipcal points" CSV, so no
tracking is needed) and their true utterances; the fits are those of real runs.
"""

import csv
import json
import math

import numpy as np
import pytest

from lipcal.cli import main
from lipcal.errors import ParameterError
from lipcal.fit import fit_videos
from lipcal.profile import load_profile
from tests.helpers import SAMPLE_VIDEOS

FAST = SAMPLE_VIDEOS / "fast"
pytestmark = pytest.mark.skipif(not (FAST / "video.mp4").exists(), reason="sample videos not present")


def _utterances_csv(path, folder, *, syllables=True, group=None, shift=0.0):
    truth = json.loads((folder / "truth.json").read_text())
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["start", "end"] + (["syllables"] if syllables else []) + (["group"] if group else []))
        for u in truth["utterances"]:
            w.writerow([u["start"] + shift, u["end"] + shift] + ([u["syllables"]] if syllables else [])
                       + ([group] if group else []))
    return path


@pytest.fixture(scope="module")
def single_rate(tmp_path_factory):
    """The fast sample alone (one rate), from its true points and utterances and the video's audio (its
    syllable nuclei), through the CLI, with the report."""
    d = tmp_path_factory.mktemp("single")
    utts = _utterances_csv(d / "u.csv", FAST)
    rc = main(["fit", str(FAST / "video.mp4"), "--tracks", str(FAST / "points.csv"), "--utterances", str(utts),
               "-o", str(d / "p.json"), "--mm-per-px", "0.3634", "--jobs", "0", "--report", str(d / "report")])
    return rc, d


def test_one_rate_gives_a_valid_profile_that_says_what_it_cannot_tell(single_rate):
    rc, d = single_rate
    assert rc == 0
    prof = load_profile(d / "p.json")
    assert prof.strategy.label == "undetermined"
    for r in ("upper_lip", "lower_lip"):
        assert prof.region(r).force_block["model"] == "constant"
        for k in ("xi", "wn", "s_ref", "v_ref"):
            est = getattr(prof.region(r), k)
            assert math.isfinite(est.mean) and est.lo < est.mean < est.hi
    warnings = " ".join(prof.data["diagnostics"]["warnings"])
    assert "two or more clearly different rates" in warnings
    # the fast sample's truth: one rate of 264 syllables/min, lower-lip s 3.55 mm (within the interval)
    assert [r["label"] for r in prof.data["rates"]] == ["single"]
    lo, hi = prof.data["rates"][0]["lower_lip"]["s"]["ci95"]
    assert lo < 3.55 < hi


def test_tracks_and_utterances_are_kept_beside_the_profile(single_rate):
    from lipcal.tracking.track import Tracks
    from lipcal.utterances import read_utterances

    _, d = single_rate
    kept = Tracks.from_csv(d / "p.tracks.csv")
    assert kept.n_frames == 378
    spans = read_utterances(d / "p.utterances.csv")
    assert [s.syllables for s in spans] == [14, 14, 14] and {s.group for s in spans} == {"single"}


def test_gestures_textgrid_and_posterior_are_kept_beside_the_profile(single_rate):
    from praatio import textgrid

    from lipcal.results import read_gestures_csv

    _, d = single_rate
    rows = read_gestures_csv(d / "p.gestures.csv")
    prof = load_profile(d / "p.json")
    for r in ("upper_lip", "lower_lip"):
        mine = [g for g in rows if g.region == r]
        rejected = prof.data["diagnostics"]["gesture_detection"]["rejected"].get(r, {})
        assert sum(not g.accepted for g in mine) == sum(rejected.values())
        assert {g.rate_group for g in mine if g.accepted} == {"single"}
    tg = textgrid.openTextgrid(str(d / "p.TextGrid"), includeEmptyIntervals=False)
    assert tg.tierNames == ("utterances", "nuclei", "upper_lip", "lower_lip")
    assert [e.label.split(";")[0] for e in tg.getTier("utterances").entries] == ["single"] * 3
    # the audio's syllable nuclei: about the 42 syllables read (the counter's error is not tested here)
    assert 25 <= len(tg.getTier("nuclei").entries) <= 60
    assert len(tg.getTier("lower_lip").entries) == sum(g.region == "lower_lip" for g in rows)
    with np.load(d / "p.posterior.npz", allow_pickle=False) as z:
        assert z["posterior.samples"].shape[1] == len(z["posterior.names"])


def _page_text(path):
    import re

    return re.sub(r"src='data:[^']*'", "", path.read_text("utf-8"))


def test_the_single_rate_report_says_so_and_is_redrawn_from_the_kept_files(single_rate, tmp_path, capsys):
    _, d = single_rate
    page = _page_text(d / "report" / "report.html")
    assert "a rate dependence needs at least two rates" in page
    assert "<figure id='rate_check'>" in page                  # nuclei and utterances over the lips
    capsys.readouterr()
    assert main(["report", str(d / "p.json"), "-o", str(tmp_path / "again")]) == 0
    assert "report: " in capsys.readouterr().out
    assert _page_text(tmp_path / "again" / "report.html") == page
    assert sorted(p.name for p in (tmp_path / "again").iterdir()) == sorted(p.name for p in (d / "report").iterdir())


@pytest.mark.parametrize("damage, named", [
    ("p.posterior.npz", "p.posterior.npz: no such file"),
    ("p.tracks.csv", "p.tracks.csv: no such file"),
    ("p.gestures.csv", "p.gestures.csv: no such file"),
    ("bad p.posterior.npz", "p.posterior.npz: damaged"),
    ("bad p.gestures.csv", "p.gestures.csv"),
    ("bad p.utterances.csv", "p.utterances.csv"),
])
def test_report_names_a_missing_or_damaged_kept_file(single_rate, tmp_path, capsys, damage, named):
    import shutil

    _, d = single_rate
    for f in d.glob("p.*"):
        shutil.copy(f, tmp_path / f.name)
    bad, _, name = damage.rpartition(" ")
    if bad:
        (tmp_path / name).write_bytes(b"\x00 damaged \xff")
    else:
        (tmp_path / name).unlink()
    capsys.readouterr()
    assert main(["report", str(tmp_path / "p.json"), "-o", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("lipcal: error: ") and named in err, err


def test_a_diagnostic_that_cannot_be_computed_is_null_with_a_warning():
    from lipcal.fit import fit_observations
    from lipcal.infer import observations_from_profile
    from lipcal.profile import default_profile, loads_profile

    obs = observations_from_profile(default_profile(), [190.0], n=20)
    res = fit_observations(obs, seed=0, extra_diagnostics={"libraries": {"upper_lip": {"cubic_coefficient": np.nan}},
                                                           "warnings": []})
    diag = res.profile.data["diagnostics"]
    assert diag["libraries"]["upper_lip"]["cubic_coefficient"] is None
    assert any("cubic_coefficient could not be computed" in w for w in diag["warnings"])
    assert loads_profile(res.profile.to_json()).data["diagnostics"] == diag   # and the written profile reads back


def test_given_groups_name_the_rate_groups(tmp_path):
    # Given groups are taken as they are, named as given and ordered by rate: here the counts make the
    # first two utterances 226 and 264 syllables/min (17% apart: two groups by the rate rule) and the
    # third 301, and the file puts the first alone.
    u = json.loads((FAST / "truth.json").read_text())["utterances"]
    (tmp_path / "u.csv").write_text("start,end,syllables,group\n"
                                    + "".join(f"{x['start']},{x['end']},{n},{g}\n"
                                              for x, n, g in zip(u, [12, 14, 16], ["calm", "hurried", "hurried"])))
    res = fit_videos(tracks=[FAST / "points.csv"], utterances=[tmp_path / "u.csv"], mm_per_px=0.3634, jobs=0)
    assert [g.label for g in res.groups] == ["calm", "hurried"]
    assert [len(g.utterances) for g in res.groups] == [1, 2]
    with pytest.raises(ParameterError, match="same rate"):
        (tmp_path / "same.csv").write_text("start,end,syllables,group\n"
                                           + "".join(f"{x['start']},{x['end']},{x['syllables']},{g}\n"
                                                     for x, g in zip(u, ["a", "b", "b"])))
        fit_videos(tracks=[FAST / "points.csv"], utterances=[tmp_path / "same.csv"], jobs=0)


def test_tracks_from_the_video_are_checked_against_it(tmp_path):
    # the slow sample's points given for the fast sample's video: another frame count
    with pytest.raises(ParameterError, match="253 frames of tracks for 378 frames"):
        fit_videos(FAST / "video.mp4", tracks=[SAMPLE_VIDEOS / "slow" / "points.csv"])


def test_utterances_after_the_end_of_the_video_are_refused(tmp_path):
    utts = _utterances_csv(tmp_path / "u.csv", FAST, shift=10.0)
    with pytest.raises(ParameterError, match="ends after the video"):
        fit_videos(FAST / "video.mp4", utterances=[utts])


@pytest.mark.parametrize("argv, what", [
    (["fit", "--tracks", "{fast}/points.csv", "-o", "{tmp}/p.json"], "without a video give both"),
    (["fit", "--tracks", "{tmp}/bad.csv", "--utterances", "{tmp}/u.csv", "-o", "{tmp}/p.json"],
     "not a lip tracks CSV lipcal knows"),
    (["fit", "--utterances", "{tmp}/empty.csv", "{fast}/video.mp4", "-o", "{tmp}/p.json"], "no utterances"),
])
def test_bad_inputs_are_one_line_and_write_nothing(tmp_path, capsys, argv, what):
    (tmp_path / "bad.csv").write_text("frame,a,b\n0,1,2\n")
    (tmp_path / "empty.csv").write_text("start,end\n")
    _utterances_csv(tmp_path / "u.csv", FAST)
    argv = [a.format(fast=FAST, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and what in err, err
    assert not (tmp_path / "p.json").exists()


def test_a_fit_that_fails_after_the_tracking_keeps_the_tracks_and_says_so(tmp_path, capsys):
    # 40 frames of the fast sample: tracks and utterances are known, then too few gestures to fit
    rows = (FAST / "points.csv").read_text().splitlines()
    (tmp_path / "short.csv").write_text("\n".join(rows[:41]) + "\n")
    (tmp_path / "u.csv").write_text("start,end,syllables\n0.5,1.2,3\n")
    assert main(["fit", "--tracks", str(tmp_path / "short.csv"), "--utterances", str(tmp_path / "u.csv"),
                 "-o", str(tmp_path / "p.json"), "--jobs", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "kept:" in err and f"--tracks {tmp_path / 'p.tracks.csv'}" in err, err
    assert (tmp_path / "p.tracks.csv").exists() and not (tmp_path / "p.json").exists()
    # the utterances were known too: their TextGrid (no gestures yet) is kept, for Praat
    assert (tmp_path / "p.TextGrid").exists() and str(tmp_path / "p.TextGrid") in err


def test_two_rates_give_a_line_for_both_lips():
    # The upper lip's knee needs three rates; with two its force is a line, and the profile is valid
    # (the knee model on two rates made a mean force that eq. 12 could not realise at one end).
    from lipcal.fit import fit_observations
    from lipcal.infer import observations_from_profile
    from lipcal.profile import default_profile

    res = fit_observations(observations_from_profile(default_profile(), [150.0, 250.0], n=20), seed=0)
    assert [res.profile.region(r).force_block["model"] for r in ("upper_lip", "lower_lip")] == ["linear", "linear"]
    assert res.profile.strategy.label == "keep_velocity"
