"""Text the front end cannot read, and requests the model has no answer for, through the CLI;
hypothesis properties of the CLI calculator (``lipcal model``)."""

import contextlib
import copy
import io
import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lipcal.cli import main
from lipcal.profile import default_profile

from .conftest import assert_user_error, lipcal

# --------------------------------------------------------------------- text
TEXTS = [
    ("", ("empty",)),
    ("，。！？……", ("no syllable", "punctuation")),
    ("hello world", ("'hello'", "pinyin")),
    ("八百 abc", ("'abc'", "chinese characters")),
    ("八百𫝀", ("2B740", "pypinyin")),     # CJK Ext. C ideograph pypinyin has no reading for
]


@pytest.mark.parametrize("text, needles", TEXTS)
def test_unreadable_text_is_named_and_nothing_written(sentinel, text, needles):
    assert_user_error(lipcal("synth", "--text", text, "--curves", sentinel), *needles)
    assert sentinel.read_bytes() == b"previous result\n"


# ----------------------------------------------------------- impossible requests
@pytest.mark.parametrize("rate", ["500", "10"])
def test_synth_rate_outside_the_valid_range(sentinel, rate):
    line = assert_user_error(lipcal("synth", "--text", "八百", "--rate", rate, "--curves", sentinel),
                             f"rate {rate}", "valid range [100, 320]")
    assert "--extrapolate" not in line           # synth does not offer it: do not point to it
    assert sentinel.read_bytes() == b"previous result\n"


def test_model_rate_outside_the_valid_range_and_extrapolation():
    assert_user_error(lipcal("model", "--rate", "500"), "rate 500", "--extrapolate")
    run = lipcal("model", "--rate", "500", "--extrapolate", "--json")
    assert run.rc == 0 and json.loads(run.stdout)["rate"] == 500.0


def test_model_speed_beyond_eq12_limit():
    # At the reference rate the default lower lip's limit is 153.4 mm/s (docs/model.md#eq-12-limit).
    line = assert_user_error(lipcal("model", "--speed", "1000"), "speed 1000", "eq. 12", "153.4")
    assert "lower the speed" in line


def test_synth_with_a_profile_beyond_eq12_limit(tmp_path, sentinel):
    # keep_velocity at 160 mm/s cannot be realised at the lowest valid rate's force.
    from lipcal.profile import Estimate

    d = copy.deepcopy(default_profile().to_dict())
    d["regions"]["lower_lip"]["v_ref"] = Estimate.normal(160.0, 10.0).to_dict()
    f = tmp_path / "too_fast.json"
    f.write_text(json.dumps(d), encoding="utf-8")
    assert_user_error(lipcal("synth", "--text", "八百", "--profile", f, "--curves", sentinel),
                      "regions.lower_lip", "eq. 12")
    assert sentinel.read_bytes() == b"previous result\n"


# ------------------------------------------------------- the CLI calculator
def _model_json(*args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["model", "--json", *map(str, args)])
    return rc, (json.loads(out.getvalue()) if rc == 0 else err.getvalue())


LIMIT = _model_json("--rate", 190)[1]["speed_limit_mm_s"]
LO, HI = default_profile().valid_range


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(1.0, 0.999 * LIMIT), st.floats(1.0, 0.999 * LIMIT))
def test_displacement_grows_with_speed_until_the_limit(v1, v2):
    # Corrected eq. 12 (alpha = 0.5) is increasing in v on [0, limit): a faster movement at
    # the same force is a larger one; and eq. 11 maps the s back to the v asked.
    (rc1, a), (rc2, b) = _model_json("--speed", v1), _model_json("--speed", v2)
    assert rc1 == rc2 == 0
    if v1 < v2:
        assert a["s_mm"] < b["s_mm"]
    rc, back = _model_json("--displacement", a["s_mm"])
    assert rc == 0 and back["v_mm_s"] == pytest.approx(v1, rel=1e-6)


@settings(max_examples=30, deadline=None)
@given(st.floats(1.001, 50.0))
def test_speed_beyond_the_limit_is_always_refused(factor):
    rc, err = _model_json("--speed", LIMIT * factor)
    assert rc == 2 and "eq. 12" in err and len(err.strip().splitlines()) == 1


@settings(max_examples=40, deadline=None)
@given(st.floats(LO, HI), st.floats(LO, HI), st.sampled_from(["upper_lip", "lower_lip"]))
def test_force_grows_with_rate(r1, r2, region):
    # Zhou & Wang (and Wohlert & Hammen's EMG): the force per mass grows with the speech rate
    # over the valid range; never decreases.
    (rc1, a), (rc2, b) = _model_json("--region", region, "--rate", r1), _model_json("--region", region, "--rate", r2)
    assert rc1 == rc2 == 0
    if r1 < r2:
        assert a["force_per_mass_mm_s2"] <= b["force_per_mass_mm_s2"] * (1 + 1e-12)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(max_size=12))
def test_any_text_is_a_result_or_a_one_line_error(tmp_path, text):
    out = tmp_path / "curves.csv"
    out.unlink(missing_ok=True)
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = main(["synth", f"--text={text}", "--curves", str(out)])  # = : a text may start with "-"
    assert rc in (0, 2), err.getvalue()
    if rc == 2:
        assert len(err.getvalue().strip().splitlines()) == 1 and not out.exists()
    else:
        assert out.stat().st_size > 0
