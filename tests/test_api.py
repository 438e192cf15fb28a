"""The top-level API: names resolve from ``import lipcal`` on first use; old module paths still work."""

import importlib
import subprocess
import sys

import pytest

import lipcal


@pytest.mark.parametrize("name", sorted(lipcal._API))
def test_every_top_level_name_resolves_to_its_module(name):
    obj = getattr(lipcal, name)
    assert obj is getattr(importlib.import_module(lipcal._API[name]), name)
    assert name in dir(lipcal) and name in lipcal.__all__


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'fit_video'"):
        lipcal.fit_video  # noqa: B018


def test_import_lipcal_loads_no_heavy_module():
    code = ("import sys, lipcal; heavy = ('cv2', 'torch', 'matplotlib', 'av', 'scipy', 'emcee', 'pysindy', "
            "'mediapipe'); "
            "print([m for m in heavy if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("old, new", [("lipcal.flow", "lipcal.tracking.flow"),
                                      ("lipcal.viscoelastic", "lipcal.model.viscoelastic"),
                                      ("lipcal.track", "lipcal.tracking.track")])
def test_old_module_paths_are_the_new_modules_with_a_warning(old, new):
    code = (f"import warnings, importlib; warnings.simplefilter('error');\n"
            f"try:\n    importlib.import_module({old!r})\nexcept DeprecationWarning as w:\n    print(w)\n"
            f"warnings.simplefilter('ignore'); import {old} as a, {new} as b; print(a is b)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert f"{old} moved to {new}" in out and out.strip().endswith("True")


def test_scale_names_moved_out_of_gestures_warn():
    import lipcal.gestures
    import lipcal.scale

    with pytest.warns(DeprecationWarning, match="moved to lipcal.scale.pixel_scale"):
        assert lipcal.gestures.pixel_scale is lipcal.scale.pixel_scale
