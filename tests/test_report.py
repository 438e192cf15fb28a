"""The HTML uncertainty report: self-contained, every figure written, atomic, no matplotlib elsewhere."""

import base64
import re
import subprocess
import sys
from dataclasses import replace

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
    names = sorted(p.name for p in out.images)
    assert names == ["corner.png", "force_rate.png", "s_v_rate.png", "step_fits.png"]  # no video: no tracks
    page = out.html.read_text("utf-8")
    imgs = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    assert len(imgs) == 4
    for b64, path in zip(imgs, sorted(out.images, key=lambda p: page.index(p.stem))):
        assert base64.b64decode(b64)[:8] == b"\x89PNG\r\n\x1a\n"
    assert "http" not in page.replace("https://json-schema", "")   # nothing fetched from the web
    for text in ("x[k+1]", "Linear or cubic stiffness", "acceptance fraction", "too small",
                 "upper_lip.knee", "keep_velocity"):
        assert text in page, text
    for p in out.images:
        assert p.read_bytes()[:4] == b"\x89PNG"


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
