"""Results as data: the per-gesture CSV, the TextGrid, the posterior file and the tables as DataFrames."""

import sys

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.gestures import fit_lips
from lipcal.model import viscoelastic as ve
from lipcal.rate import Utterance
from lipcal.results import (
    GESTURE_COLUMNS,
    FitRecord,
    gesture_rows,
    kept_files,
    read_gestures_csv,
    write_gestures_csv,
    write_textgrid,
)


@pytest.fixture(scope="module")
def fits():
    """Both lips of a synthetic recording: four syllables, one tiny wiggle the fit rejects as too small."""
    t = np.arange(0, 3.0, 1 / 60)

    def lip(s):
        x = np.zeros_like(t)
        for on in (0.3, 0.8, 1.3, 1.8):
            x += s * (ve.step_response(t - on, xi=0.35, wn=30.0) - ve.step_response(t - on - 0.25, xi=0.35, wn=30.0))
        return x

    upper = lip(2.0)
    lower = lip(6.0) + 0.3 * ve.step_response(t - 2.5, xi=0.35, wn=30.0)
    return t, fit_lips(t, upper, lower)


UTTS = (Utterance(0.25, 1.15, 2, 133.3, "given", group="slow"),
        Utterance(1.25, 2.2, 2, 126.3, "given", group="slow", text="八百"))


def test_gesture_rows_cover_every_gesture_with_its_utterance(fits):
    _, f = fits
    rows = gesture_rows(["v.mp4"], [f], [UTTS])
    for r in ("upper_lip", "lower_lip"):
        mine = [g for g in rows if g.region == r]
        assert len(mine) == len(f[r].gestures) + len(f[r].rejected)
        assert [g.onset_s for g in mine] == sorted(g.onset_s for g in mine)
    acc = [g for g in rows if g.accepted]
    assert {(g.utterance, g.rate_group) for g in acc} == {(0, "slow"), (1, "slow")}
    assert all(g.rate_syl_min in (133.3, 126.3) for g in acc)
    first = next(g for g in acc if g.region == "lower_lip")
    assert (first.kind, first.dynamics in ("local", "shared")) == ("opening", True)
    assert first.s_mm == pytest.approx(6.0, abs=0.05) and first.wn_rad_s == pytest.approx(30.0, rel=0.02)
    rejected = [g for g in rows if not g.accepted]
    assert rejected and all(g.v_mm_s is None and g.dynamics == "" for g in rejected)
    assert {g.status for g in rejected} <= {"too small", "too short", "poor fit", "undetermined"}


def test_gestures_csv_round_trip_and_damage(fits, tmp_path):
    _, f = fits
    rows = gesture_rows(["v.mp4"], [f], [UTTS])
    path = tmp_path / "p.gestures.csv"
    write_gestures_csv(path, rows)
    text = path.read_text("utf-8")
    assert text.splitlines()[0] == ",".join(GESTURE_COLUMNS)
    back = read_gestures_csv(path)
    assert len(back) == len(rows)
    for a, b in zip(rows, back):
        for k in GESTURE_COLUMNS:
            va, vb = getattr(a, k), getattr(b, k)
            assert va == pytest.approx(vb, rel=1e-5) if isinstance(va, float) else va == vb, k
    (tmp_path / "bad.csv").write_text("video,region\nx,y\n")
    with pytest.raises(ParameterError, match="bad.csv: not a lipcal gestures CSV"):
        read_gestures_csv(tmp_path / "bad.csv")
    (tmp_path / "short.csv").write_text(text.splitlines()[0] + "\n" + "v.mp4,upper_lip\n")
    with pytest.raises(ParameterError, match="short.csv row 2"):
        read_gestures_csv(tmp_path / "short.csv")


def test_textgrid_holds_utterances_nuclei_and_gestures(fits, tmp_path):
    from praatio import textgrid

    t, f = fits
    path = tmp_path / "p.TextGrid"
    nuclei = np.array([0.45, 0.95, 1.45, 1.95, 2.7])
    write_textgrid(path, utterances=UTTS, nuclei=nuclei, gesture_fits=f, duration=3.0)
    tg = textgrid.openTextgrid(str(path), includeEmptyIntervals=False)
    assert tg.tierNames == ("utterances", "nuclei", "upper_lip", "lower_lip")
    assert tg.maxTimestamp == pytest.approx(3.0)
    utts = tg.getTier("utterances").entries
    assert [(e.start, e.end) for e in utts] == [(0.25, 1.15), (1.25, 2.2)]
    assert utts[0].label == "slow; 133.3 syllables/min" and utts[1].label.endswith("; 八百")
    points = tg.getTier("nuclei").entries
    assert [p.time for p in points] == list(nuclei)
    assert [p.label for p in points] == ["0.1", "0.2", "1.1", "1.2", "-"]   # utterance.syllable; outside: -
    lower = tg.getTier("lower_lip").entries
    n = len(f["lower_lip"].gestures) + len(f["lower_lip"].rejected)
    assert len(lower) == n and lower[0].label == "opening +6.00 mm"
    assert any("rejected: " in e.label for e in lower)
    # the first gesture may start half a frame before the first frame: clipped, never negative
    assert all(0 <= e.start < e.end <= 3.0 for e in lower)


def test_textgrid_before_the_gestures_are_known(tmp_path):
    from praatio import textgrid

    write_textgrid(tmp_path / "u.TextGrid", utterances=UTTS, nuclei=[], duration=0.0)
    tg = textgrid.openTextgrid(str(tmp_path / "u.TextGrid"), includeEmptyIntervals=False)
    assert tg.tierNames == ("utterances", "nuclei") and tg.maxTimestamp == pytest.approx(2.2)


@pytest.fixture(scope="module")
def kept(tmp_path_factory):
    """A three-rate fit without video, its record written beside its profile."""
    from lipcal.fit import fit_observations
    from lipcal.infer import observations_from_profile
    from lipcal.profile import default_profile, save_profile

    res = fit_observations(observations_from_profile(default_profile(), [117.0, 190.0, 286.0], n=20), seed=0)
    d = tmp_path_factory.mktemp("kept")
    save_profile(res.profile, d / "p.json")
    FitRecord.from_fit(res).write(d / "p.json")
    return res, d / "p.json"


def test_the_posterior_file_gives_the_same_posterior(kept):
    res, path = kept
    back = FitRecord.read(path).posterior
    assert back.names == res.posterior.names
    np.testing.assert_array_equal(back.samples, res.posterior.samples)
    assert back.estimates == res.posterior.estimates and back.at_rates == res.posterior.at_rates
    assert back.strategy == res.posterior.strategy
    with np.load(kept_files(path).posterior, allow_pickle=False) as z:   # plain arrays, no pickles
        assert "posterior.samples" in z.files and "posterior.names" in z.files


def test_a_missing_or_damaged_posterior_file_is_named(kept, tmp_path):
    import shutil

    _, path = kept
    p = tmp_path / "p.json"
    shutil.copy(path, p)
    with pytest.raises(ParameterError, match=r"p\.posterior\.npz: no such file"):
        FitRecord.read(p)
    (tmp_path / "p.posterior.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(ParameterError, match=r"p\.posterior\.npz: damaged"):
        FitRecord.read(p)
    with np.load(kept_files(path).posterior, allow_pickle=False) as z:
        arrays = dict(z)
    arrays["posterior.samples"] = arrays["posterior.samples"][:, :3]
    np.savez(tmp_path / "p.posterior.npz", **arrays)
    with pytest.raises(ParameterError, match=r"p\.posterior\.npz: damaged .*inconsistent shapes"):
        FitRecord.read(p)


def test_tables_as_dataframes(kept):
    pd = pytest.importorskip("pandas")
    res, _ = kept
    frames = res.dataframes()
    assert set(frames) == {"gestures", "utterances", "nuclei", "rates", "parameters"}
    assert all(isinstance(f, pd.DataFrame) for f in frames.values())
    rates = frames["rates"]
    assert list(rates["rate_group"].unique()) == ["slow", "habitual", "fast"] and len(rates) == 6
    assert (rates["s_mm_lo"] < rates["s_mm"]).all() and (rates["s_mm"] < rates["s_mm_hi"]).all()
    par = frames["parameters"].set_index("parameter")
    assert par.loc["lower_lip.s_ref", "unit"] == "mm" and par.loc["upper_lip.knee", "unit"] == "syllables/min"
    assert 4 < par.loc["lower_lip.s_ref", "median"] < 8        # mm, not log mm
    assert list(frames["gestures"].columns) == list(GESTURE_COLUMNS)


def test_dataframes_without_pandas_say_what_to_install(kept, monkeypatch):
    res, _ = kept
    monkeypatch.setitem(sys.modules, "pandas", None)        # import pandas now raises ImportError
    with pytest.raises(ParameterError, match=r"need pandas.*pip install 'lipcal\[tables\]'"):
        res.dataframes()
