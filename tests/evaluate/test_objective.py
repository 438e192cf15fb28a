"""Objective measures: DTW, trajectory agreement against a tracked video, the machine VCMRT."""

import csv

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.evaluate.items import VcmrtItem
from lipcal.evaluate.objective import (
    Curves,
    curves_from_animation,
    dtw,
    machine_vcmrt,
    read_tracks_curves,
    trajectory_agreement,
)
from lipcal.synth import animate

POINTS = ("left_corner", "right_corner", "upper_outer", "upper_inner", "lower_inner", "lower_outer")


def brute_dtw(a, b):
    n, m = len(a), len(b)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            c = np.linalg.norm(a[i - 1] - b[j - 1])
            acc[i, j] = c + min(acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1])
    return acc[n, m]


def test_dtw_matches_the_textbook_recursion(rng):
    for n, m, d in [(1, 1, 1), (1, 5, 2), (7, 3, 3), (12, 15, 4)]:
        a, b = rng.normal(size=(n, d)), rng.normal(size=(m, d))
        r = dtw(a, b)
        assert r.distance == pytest.approx(brute_dtw(a, b), rel=1e-10)
        p = r.path
        assert p[0].tolist() == [0, 0] and p[-1].tolist() == [n - 1, m - 1]
        steps = np.diff(p, axis=0)
        assert all(tuple(s) in {(1, 0), (0, 1), (1, 1)} for s in steps)
        # the path's cost is the distance
        assert np.linalg.norm(a[p[:, 0]] - b[p[:, 1]], axis=1).sum() == pytest.approx(r.distance, rel=1e-10)


def test_dtw_undoes_a_time_stretch(rng):
    a = rng.normal(size=(20, 2))
    stretched = np.repeat(a, rng.integers(1, 4, size=20), axis=0)
    assert dtw(a, stretched).distance == pytest.approx(0.0, abs=1e-12)


def test_dtw_rejects_bad_input():
    with pytest.raises(ParameterError, match="channels"):
        dtw(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ParameterError, match="NaN"):
        dtw([0.0, np.nan], [0.0])
    with pytest.raises(ParameterError, match="too long"):
        dtw(np.zeros(5000), np.zeros(5000))


TEXT = "八百标兵奔北坡"


@pytest.fixture(scope="module")
def anim():
    return animate(TEXT, rate=190.0)


def write_tracks_csv(path, curves, *, mm_per_px, rest_width_px, t_offset=0.0):
    """A tracks CSV in lipcal.tracking.track's column layout (CONTRACTS.md), from curves in mm."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "t"] + [f"{p}_{k}" for p in POINTS for k in ("x", "y", "conf")]
                   + ["upper_lip_disp_px", "lower_lip_disp_px", "width_px"])
        for i, t in enumerate(curves.t):
            up, lo, wd = curves.upper_lip[i] / mm_per_px, curves.lower_lip[i] / mm_per_px, curves.width[i] / mm_per_px
            width = rest_width_px + wd
            pts = [(160 - width / 2, 120), (160 + width / 2, 120), (160, 110 - up), (160, 115 - up),
                   (160, 125 + lo), (160, 130 + lo)]
            w.writerow([i, t + t_offset] + [v for x, y in pts for v in (x, y, 1.0)] + [up, lo, width])


def test_tracks_csv_is_read_in_mm(tmp_path, anim):
    synth = curves_from_animation(anim)
    path = tmp_path / "tracks.csv"
    write_tracks_csv(path, synth, mm_per_px=0.25, rest_width_px=200.0)
    real, scale = read_tracks_curves(path, mm_per_px=0.25)
    assert scale == 0.25
    # widths relative to the rest width found in the closed frames; the synthesizer's rest width change is 0
    np.testing.assert_allclose(real.upper_lip, synth.upper_lip, atol=1e-9)
    np.testing.assert_allclose(real.lower_lip, synth.lower_lip, atol=1e-9)
    rest = (synth.upper_lip + synth.lower_lip) <= np.quantile(synth.upper_lip + synth.lower_lip, 0.1)
    np.testing.assert_allclose(real.width, synth.width - np.median(synth.width[rest]), atol=1e-9)
    # scale from the rest mouth width: 50 mm over the rest width in px
    _, scale = read_tracks_curves(path, mouth_width_mm=50.0)
    assert scale == pytest.approx(50.0 / (200.0 + np.median(synth.width[rest]) / 0.25), rel=1e-12)


def test_tracks_csv_errors(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,t,foo\n0,0,1\n")
    with pytest.raises(ParameterError, match="neither the tracker's columns"):
        read_tracks_curves(bad)
    nan = tmp_path / "nan.csv"
    nan.write_text("t,upper_lip_mm,lower_lip_mm,width_mm\n0,0,0,0\n0.03,nan,0,0\n0.06,0,0,0\n")
    with pytest.raises(ParameterError, match="line 3"):
        read_tracks_curves(nan)
    with pytest.raises(ParameterError, match="does not exist"):
        read_tracks_curves(tmp_path / "none.csv")


def test_agreement_of_a_delayed_noisy_copy(rng, anim):
    synth = curves_from_animation(anim)
    sigma = 0.2  # mm of tracking noise
    # the "real" speaker: the same curves 0.2 s later, a little slower (every 6th frame doubled), plus noise
    idx = np.repeat(np.arange(synth.t.size), np.where(np.arange(synth.t.size) % 6 == 0, 2, 1))
    stack = synth.stack()[idx]
    stack = np.vstack([np.zeros((6, 3)), stack]) + rng.normal(0, sigma, size=(len(idx) + 6, 3))
    t = np.arange(len(stack)) / 30.0
    real = Curves(t, stack[:, 0], stack[:, 1], stack[:, 2])
    r = trajectory_agreement(synth, real)
    # DTW's optimum costs no more than the true alignment, whose per-frame error is the noise alone:
    # RMS errors near sigma (DTW can pick matches a little better than the truth, never much worse)
    for name in ("upper_lip", "lower_lip", "width"):
        assert r.rmse_mm[name] < 1.5 * sigma
    # the vertex error is a max over |e_upper|, |e_lower|, |e_width|/2: about 1.3 sigma for Gaussian noise
    assert r.lip_vertex_error_mm < 2.5 * sigma
    # lower-lip gestures of several mm against 0.2 mm noise: nearly perfect correlation
    assert r.correlation["lower_lip"] > 0.98 and r.correlation["aperture"] > 0.98
    # another text agrees worse
    other = curves_from_animation(animate("中国科大", rate=190.0))
    worse = trajectory_agreement(other, real)
    assert worse.lip_vertex_error_mm > 2 * r.lip_vertex_error_mm


def test_agreement_needs_curves():
    with pytest.raises(ParameterError, match="Curves"):
        trajectory_agreement(np.zeros((5, 3)), np.zeros((5, 3)))


# Pairs whose initials are 4, 3, 2 and 1 tree levels apart. z never precedes i or u-umlaut, so a z/j pair
# always differs in its final too: zong/jiong is the one whose finals are closest (ong vs iong, weight 1.17).
BD = ("ba", "da")
ZJ = ("zong", "jiong")
DG = ("dai", "gai")
ONE_LEVEL = (ZJ, DG)
PAIRS = (BD, ("za", "da"), ("za", "zha"), ZJ, DG)
RATES = {"slow": 117.0, "habitual": 190.0, "fast": 286.0}


@pytest.fixture(scope="module")
def machine():
    items = [VcmrtItem(f"{a}-{b}-{r}", r, spm, 1, a, b) for r, spm in RATES.items() for a, b in PAIRS]
    return machine_vcmrt(items, n_tokens=6, seed=3)


def _by_rate(machine, rate):
    return {(r.target, r.foil): r for r in machine.items if r.rate == rate}


def test_machine_vcmrt_tells_bilabial_from_dental(machine):
    for rate in RATES:
        bd = _by_rate(machine, rate)[BD]
        # b closes the lips, d does not: the widest margin of all pairs, and (of 12 tokens, each with a
        # random 15% gain per curve) at most one lost to an unlucky draw
        assert bd.accuracy >= 11 / 12, bd
        assert bd.margin == max(r.margin for r in _by_rate(machine, rate).values())


def test_machine_vcmrt_finds_one_level_pairs_hardest(machine):
    for rate in RATES:
        mine = _by_rate(machine, rate)
        hardest = min(mine.values(), key=lambda r: r.margin)
        # the hardest pair is one tree level apart; the z/j pair is harder than b/d
        assert (hardest.target, hardest.foil) in ONE_LEVEL, (rate, hardest)
        assert mine[ZJ].margin < mine[BD].margin
        assert mine[ZJ].weight < mine[BD].weight


def test_machine_vcmrt_cells_are_weighted(machine):
    for rate, cells in machine.cells.items():
        mine = [r for r in machine.items if r.rate == rate]
        expected = sum(r.weight * 100 * r.accuracy for r in mine) / sum(r.weight for r in mine)
        assert cells["1"] == pytest.approx(expected, rel=1e-12)
        assert 0 <= cells["1"] <= 100
    assert machine.settings["carrier"] == "ba X ba"


def test_machine_vcmrt_without_carrier_and_multi_syllable_items():
    items = [VcmrtItem("a", "habitual", 190.0, 2, "ba zai", "da zhai"),
             VcmrtItem("b", "habitual", 190.0, 1, "ba", "pa")]
    r = machine_vcmrt(items, carrier=None, n_tokens=2, seed=0)
    assert r.items[1].weight == 0.0
    assert set(r.cells["habitual"]) == {"2"}        # the weight-0 item is dropped
    with pytest.raises(ParameterError, match="placeholder X"):
        machine_vcmrt(items, carrier="ba ba")
    with pytest.raises(ParameterError, match="valid range"):
        machine_vcmrt([VcmrtItem("c", "x", 900.0, 1, "ba", "da")])


def test_a_tracked_width_is_compared_up_to_a_constant(anim):
    synth = curves_from_animation(anim)
    shifted = Curves(synth.t, synth.upper_lip, synth.lower_lip, synth.width + 3.0)
    # a 3 mm width offset moves each corner by 1.5 mm: that is the vertex error when the offset counts
    # (DTW may slip a frame where the width changes and win back a little, under 1%)...
    assert trajectory_agreement(synth, shifted).lip_vertex_error_mm == pytest.approx(1.5, rel=0.01)
    # ...and nothing when the width is known only up to a constant (a tracker's absolute width)
    tracked = Curves(synth.t, synth.upper_lip, synth.lower_lip, synth.width + 3.0, width_offset_known=False)
    assert trajectory_agreement(synth, tracked).lip_vertex_error_mm == pytest.approx(0.0, abs=1e-9)
