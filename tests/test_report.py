"""The HTML report: figures first, tables with units, self-contained, checked in a real browser."""

import base64
import html
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.fit import fit_observations
from lipcal.identify import LipDynamicsIdentifier, Trajectory, compare_libraries
from lipcal.infer import observations_from_profile
from lipcal.model.response import piecewise_response
from lipcal.profile import default_profile
from lipcal.report import write_report


@pytest.fixture(scope="session")
def result():
    rng = np.random.default_rng(5)
    res = fit_observations(observations_from_profile(default_profile(), [117.0, 190.0, 286.0], n=20), seed=0)
    trajs = {}
    ident = {}
    for g in res.groups:
        for r in ("upper_lip", "lower_lip"):
            t = np.arange(0, 1.0, 1 / 30)
            sw = np.array([0.2, 0.45, 0.7])
            x = piecewise_response(t, xi=0.35, wn=35, switch_times=np.r_[0.0, sw], targets=[0, 5, 1, 4])
            # two trajectories of different lengths, the longer (the one drawn) second
            tr = [Trajectory(t[:24], x[:24] + rng.normal(0, 0.05, 24), switches=tuple(sw[:2])),
                  Trajectory(t, x + rng.normal(0, 0.05, t.size), switches=tuple(sw))]
            trajs[(g.label, r)] = tr
            ident[(g.label, r)] = LipDynamicsIdentifier().fit(tr)
    pooled = [Trajectory(np.arange(0, 0.3, 1 / 60),
                         piecewise_response(np.arange(0, 0.3, 1 / 60), xi=0.35, wn=35, switch_times=[0],
                                            targets=[u], x0=1.0) + rng.normal(0, 0.02, 18))
              for u in rng.uniform(2, 8, 10)]
    libs = {r: compare_libraries(pooled) for r in ("upper_lip", "lower_lip")}
    sindy = {r: LipDynamicsIdentifier(method="discrete").fit(pooled).equation_ for r in ("upper_lip", "lower_lip")}
    return replace(res, identification=ident, trajectories=trajs, libraries=libs, sindy=sindy,
                   rejected={"upper_lip": {"too small": 3}})


def test_report_is_self_contained_with_every_figure(result, tmp_path):
    out = write_report(result, tmp_path / "rep")
    names = [p.name for p in out.images]
    # no video: no rate-check figure; the figures in the page's order
    assert names == ["s_v_rate.png", "step_fits.png", "force_rate.png", "corner_upper_lip.png", "corner_lower_lip.png"]
    page = out.html.read_text("utf-8")
    imgs = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    assert len(imgs) == 5
    for b64, path in zip(imgs, out.images):
        assert base64.b64decode(b64) == path.read_bytes()
    assert "http" not in page                            # nothing fetched from the web
    for text in ("x[k+1]", "Linear or cubic stiffness", "acceptance fraction", "upper_lip.knee", "keep_velocity"):
        assert text in page, text


def test_the_page_opens_with_figures_and_its_tables_have_units(result, tmp_path):
    page = write_report(result, tmp_path / "rep").html.read_text("utf-8")
    body = page[page.index("<body>"):]
    assert body.index("<figure") < body.index("<table")
    assert re.match(r"<body><h1>[^<]*</h1><figure id='s_v_rate'>", body)
    for unit in ("s (mm)", "v (mm/s)", "wn (rad/s)", "F/m (mm/s^2)", "rate (syllables/min)", "mm/s^2 per syllable/min"):
        assert unit in page, unit
    # heavy-tailed quantities: median and interval, never mean +- sd
    assert "(sd " not in page and "median [95% interval]" in page


def test_every_rejection_reason_is_explained(result, tmp_path):
    from lipcal.gestures import REJECTION_REASONS

    page = write_report(replace(result, rejected={"upper_lip": {k: 2 for k in REJECTION_REASONS}}),
                        tmp_path / "rep").html.read_text("utf-8")
    for why, text in REJECTION_REASONS.items():
        assert f"rejected: {why}" in page and html.escape(text) in page, why


def test_every_reason_the_gesture_fit_gives_has_an_explanation():
    import inspect

    import lipcal.gestures as g

    given = set(re.findall(r'reason = "([a-z ]+)"', inspect.getsource(g)))
    assert given and given == set(g.REJECTION_REASONS)


def test_the_posterior_is_drawn_in_natural_units_with_corner(result, tmp_path, monkeypatch):
    import corner

    calls = []
    real = corner.corner
    monkeypatch.setattr(corner, "corner", lambda x, **kw: calls.append((x, kw)) or real(x, **kw))
    write_report(result, tmp_path / "rep")
    assert len(calls) == 2                               # one per lip
    x, kw = calls[1]
    assert kw["labels"] == ["s (mm)", "v (mm/s)", "wn (rad/s)", "xi", "speed share"]
    q = result.posterior.quantities()
    # the lower lip's s in mm (not log mm): about the default speaker's 6 mm at the reference rate
    assert np.median(x[:, 0]) == pytest.approx(np.median(q["lower_lip.s_ref"]), rel=0.02)
    assert 4.0 < np.median(x[:, 0]) < 8.0


def test_a_single_rate_report_says_a_rate_dependence_needs_two_rates(tmp_path):
    res = fit_observations(observations_from_profile(default_profile(), [190.0], n=20), seed=0)
    page = write_report(res, tmp_path / "rep").html.read_text("utf-8")
    assert "a rate dependence needs at least two rates" in page
    # said right after the first figure, before any table
    assert page.index("needs at least two rates") < page.index("<table")


def test_report_folder_errors(result, tmp_path):
    with pytest.raises(ParameterError):
        write_report(result, tmp_path / "missing" / "deeper")
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ParameterError):
        write_report(result, f)


def test_only_report_imports_matplotlib():
    code = ("import sys, lipcal.fit, lipcal.infer, lipcal.identify, lipcal.cli; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.mark.browser
def test_report_in_a_real_browser(result, tmp_path):
    """Headless Chromium opens report.html: a figure is the first thing on the page, in the first screen;
    every image loads; no request leaves the machine."""
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium is not installed at /usr/bin/chromium (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    out = write_report(result, tmp_path / "rep")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            errors, requests = [], []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(out.html.as_uri())
            page.wait_for_load_state("load")
            first = page.evaluate("""() => {
                const content = [...document.body.children].filter(e => e.tagName !== 'H1');
                const img = content[0].querySelector('img');
                const box = img.getBoundingClientRect();
                return {tag: content[0].tagName, top: box.top, height: box.height};
            }""")
            assert first["tag"] == "FIGURE"
            assert first["top"] < 150 and first["height"] > 200         # seen without scrolling
            images = page.evaluate("""() => [...document.images].map(i => [i.alt, i.complete, i.naturalWidth])""")
            assert len(images) == len(out.images)
            assert all(done and width > 500 for _, done, width in images), images
            assert not errors, errors
            # the page itself, and the images embedded in it: nothing fetched from anywhere else
            assert all(u.startswith(("file://", "data:")) for u in requests), requests
        finally:
            browser.close()
