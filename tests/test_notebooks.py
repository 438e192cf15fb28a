"""Each notebook in notebooks/ runs as a script on the bundled sample data and writes what it says.

The notebooks are jupytext percent-format ``.py`` files; here each one runs in a fresh
working directory with the Agg backend and warnings as errors (as in the rest of the
suite), and its outputs are checked. Their run time (goal: under a minute each on two
cores) is measured by hand, not asserted: ``time python notebooks/NN_*.py``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lipcal.evaluate import read_responses
from lipcal.profile import load_profile

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_VIDEOS = ROOT / "sample_videos"

NOTEBOOKS = ROOT / "notebooks"


def _run(name, tmp_path_factory):
    cwd = tmp_path_factory.mktemp(name.split("_")[0])
    env = dict(os.environ, MPLBACKEND="Agg", LIPCAL_SAMPLES=str(SAMPLE_VIDEOS), PYTHONHASHSEED="0")
    proc = subprocess.run([sys.executable, "-W", "error", str(NOTEBOOKS / name)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return cwd, proc.stdout


def _png(path):
    assert path.is_file(), f"{path.name} was not written"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_notebooks_are_jupytext_percent():
    names = sorted(p.name for p in NOTEBOOKS.glob("*.py"))
    assert names[:3] == ["01_calibrate_speaker.py", "02_synthesize_three_rates.py", "03_vcmrt_study.py"]
    for name in names:
        text = (NOTEBOOKS / name).read_text(encoding="utf-8")
        assert "format_name: percent" in text and "# %% [markdown]" in text


@pytest.mark.slow
def test_01_calibrate_speaker(tmp_path_factory):
    cwd, out = _run("01_calibrate_speaker.py", tmp_path_factory)
    profile = load_profile(cwd / "profile.json")          # a valid profile came out
    assert profile.data["mm_per_px"]["method"] in ("given", "mouth_width", "synthetic")
    # all three rates: the fast one's openings come from the gesture fits where the pooled
    # identification cannot resolve them (without them it was left out, with a warning)
    assert [r["label"] for r in profile.data["rates"]] == ["slow", "habitual", "fast"]
    for fig in ("01_tracks.png", "01_gestures.png", "01_s_v.png"):
        _png(cwd / fig)


@pytest.mark.slow
def test_02_synthesize_three_rates(tmp_path_factory):
    cwd, out = _run("02_synthesize_three_rates.py", tmp_path_factory)
    for fig in ("02_curves.png", "02_amplitude_vs_rate.png", "02_frames.png"):
        _png(cwd / fig)
    # the printed table: the profile's s equals eq. 12 at each rate (both columns printed to 3 decimals)
    rows = [line.split() for line in out.splitlines() if line.split()[:1] in (["slow"], ["habitual"], ["fast"])
            and len(line.split()) == 9]
    assert len(rows) == 6
    for row in rows:
        assert row[4] == row[5], f"profile s and eq. 12 disagree: {row}"


@pytest.mark.slow
def test_03_vcmrt_study(tmp_path_factory):
    cwd, out = _run("03_vcmrt_study.py", tmp_path_factory)
    assert (cwd / "study" / "index.html").is_file()
    responses = read_responses([cwd / "responses.csv"])   # the page's CSV format, validated
    assert {r.test for r in responses} == {"vcmrt", "dam"}
    assert len({r.viewer for r in responses}) == 10
    _png(cwd / "03_vcmrt_scores.png")
    scores = json.loads((cwd / "scores.json").read_text(encoding="utf-8"))
    assert set(scores["vcmrt"]) == set(scores["dam"]) == {"slow", "habitual", "fast"}
    for cells in scores["vcmrt"].values():        # a weighted mean of 0-100 ratings
        assert all(0 <= v <= 100 for v in cells.values())
