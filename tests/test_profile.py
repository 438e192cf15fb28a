"""The speaker profile: schema, semantic checks, round trip, atomic save."""

import copy
import json
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lipcal import profile as prof
from lipcal.errors import LipcalError, ProfileError
from lipcal.model import viscoelastic as ve
from lipcal.profile import Estimate, Profile, default_profile, load_profile, loads_profile, save_profile


@pytest.fixture
def good():
    return default_profile().to_dict()


def with_rate(d):
    """The default profile with one measured rate (the rates list is empty by default)."""
    d = copy.deepcopy(d)
    e = Estimate.normal(5.0, 0.3).to_dict()
    d["rates"] = [{"label": "habitual", "start": 0.5, "end": 6.0, "syllables": 17,
                   "rate": Estimate.normal(190.0, 4.0).to_dict(),
                   "upper_lip": {"s": e, "v": e, "wn": e}, "lower_lip": {"s": e, "v": e, "wn": e}}]
    return d


def test_default_profile_is_valid_and_self_consistent():
    p = default_profile()
    for name in prof.REGIONS:
        r = p.region(name)
        # The default is built so that (s_ref, v_ref, F/m at the reference rate) satisfy eq. 11 exactly.
        a = r.force(p.reference_rate)
        v = ve.speed_from_displacement(r.s_ref.mean, force_per_mass=a, xi=r.xi.mean)
        assert v == pytest.approx(r.v_ref.mean, rel=1e-3)
        k = p.kinematics(name, p.reference_rate)
        assert k.s == pytest.approx(r.s_ref.mean, rel=1e-3)
        assert k.wn == pytest.approx(r.wn.mean, rel=1e-3)
    assert p.data["sources"], "the default must name its sources"


def test_round_trip_equality(tmp_path, good):
    d = with_rate(good)
    path = tmp_path / "p.json"
    save_profile(d, path)
    back = load_profile(path)
    assert back.to_dict() == d
    assert back == Profile.from_dict(d)
    rec = back.rates[0]
    assert rec.syllables == 17 and rec.region("lower_lip")["s"].mean == 5.0


def set_path(d, path, value):
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value


REQUIRED = [("format",), ("version",), ("units",), ("mm_per_px",), ("model",), ("regions",), ("rates",),
            ("strategy",), ("diagnostics",), ("provenance",), ("regions", "upper_lip"), ("regions", "lower_lip"),
            ("regions", "upper_lip", "xi"), ("regions", "lower_lip", "wn"), ("regions", "lower_lip", "force"),
            ("regions", "upper_lip", "force", "knee"), ("regions", "lower_lip", "force", "valid_range"),
            ("strategy", "label"), ("strategy", "evidence"), ("units", "nonlinear_length_mm"),
            ("regions", "lower_lip", "xi", "ci95"), ("model", "reference_rate")]


@pytest.mark.parametrize("path", REQUIRED, ids=".".join)
def test_missing_field_is_named(good, path):
    d = copy.deepcopy(good)
    set_path(d, path, KeyError)
    with pytest.raises(ProfileError) as info:
        Profile.from_dict(d)
    # The message names the missing field (for format/version: the field itself).
    assert path[-1] in str(info.value)
    assert info.value.field is not None


def test_missing_field_inside_rates_is_named(good):
    d = with_rate(good)
    del d["rates"][0]["lower_lip"]["v"]
    with pytest.raises(ProfileError) as info:
        Profile.from_dict(d)
    assert info.value.field == "rates.0.lower_lip.v"


INVALID = [
    (("regions", "upper_lip", "xi", "mean"), 1.2, "regions.upper_lip.xi.mean"),
    (("regions", "upper_lip", "xi", "mean"), 0.0, "regions.upper_lip.xi.mean"),
    (("regions", "lower_lip", "xi", "mean"), -0.3, "regions.lower_lip.xi.mean"),
    (("regions", "lower_lip", "wn", "mean"), -30.0, "regions.lower_lip.wn.mean"),
    (("regions", "lower_lip", "wn", "sd"), -1.0, "regions.lower_lip.wn.sd"),
    (("regions", "lower_lip", "wn", "mean"), "fast", "regions.lower_lip.wn.mean"),
    (("regions", "lower_lip", "s_ref"), 5.0, "regions.lower_lip.s_ref"),
    (("strategy", "label"), "keep_calm", "strategy.label"),
    (("units", "length"), "inch", "units.length"),
    (("mm_per_px", "value"), -0.1, "mm_per_px.value"),
    (("regions", "upper_lip", "force", "knee", "mean"), 500.0, "regions.upper_lip.force"),
    (("regions", "lower_lip", "force", "valid_range"), [300.0, 100.0], "regions.lower_lip.force.valid_range"),
    (("regions", "lower_lip", "xi", "ci95"), [0.5, 0.2], "regions.lower_lip.xi.ci95"),
    (("format",), "something-else", "format"),
    (("version",), "one", "version"),
    (("version",), 0, "version"),
    (("extra_field",), 1, "(top level)"),
]


@pytest.mark.parametrize("path,value,field", INVALID, ids=[i[2] + "=" + repr(i[1]) for i in INVALID])
def test_invalid_values_refused_with_field_named(good, path, value, field):
    d = copy.deepcopy(good)
    set_path(d, path, value)
    with pytest.raises(ProfileError) as info:
        Profile.from_dict(d)
    assert info.value.field == field, str(info.value)


def test_future_version_says_upgrade(good):
    d = copy.deepcopy(good)
    d["version"] = 7
    with pytest.raises(ProfileError, match="newer.*upgrade lipcal"):
        Profile.from_dict(d)


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_nan_and_inf_refused(good, token):
    text = json.dumps(good).replace('"mean": 0.35', f'"mean": {token}', 1)
    assert token in text
    with pytest.raises(ProfileError):
        loads_profile(text)


def test_strategy_beyond_eq12_limit_refused(good):
    # keep_velocity at 160 mm/s is beyond eq. 12's limit at the lowest valid rate's force.
    d = copy.deepcopy(good)
    d["regions"]["lower_lip"]["v_ref"] = Estimate.normal(160.0, 10.0).to_dict()
    with pytest.raises(ProfileError) as info:
        Profile.from_dict(d)
    assert info.value.field == "regions.lower_lip" and "eq. 12" in str(info.value)


def test_undetermined_strategy_needs_single_rate(good):
    d = with_rate(good)
    d["strategy"]["label"] = "undetermined"
    Profile.from_dict(d)  # one rate: allowed
    d["rates"].append(copy.deepcopy(d["rates"][0]))
    d["rates"][1]["rate"] = Estimate.normal(286.0, 5.0).to_dict()
    with pytest.raises(ProfileError, match="single rate"):
        Profile.from_dict(d)


@pytest.mark.parametrize("text,what", [("", "empty"), ("   \n", "empty"),
                                       ('{"format": "lipcal-profile", ', "truncated"),
                                       ("[1, 2]", "JSON object"), ("\xff\xfe", "not valid JSON")])
def test_unreadable_text(text, what):
    with pytest.raises(ProfileError, match=what):
        loads_profile(text)


def test_truncated_file(tmp_path, good):
    path = tmp_path / "p.json"
    text = json.dumps(good)
    path.write_text(text[: len(text) // 2])
    with pytest.raises(ProfileError, match="not valid JSON"):
        load_profile(path)


def test_missing_file(tmp_path):
    with pytest.raises(ProfileError, match="does not exist"):
        load_profile(tmp_path / "nope.json")


def test_binary_file(tmp_path):
    path = tmp_path / "p.json"
    path.write_bytes(b"\x00\xff\x10garbage")
    with pytest.raises(ProfileError, match="UTF-8"):
        load_profile(path)


def test_interrupted_save_leaves_old_file(tmp_path, good, monkeypatch):
    path = tmp_path / "p.json"
    save_profile(good, path)
    before = path.read_bytes()

    def crash(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", crash)
    changed = copy.deepcopy(good)
    changed["name"] = "changed"
    with pytest.raises(KeyboardInterrupt):
        save_profile(changed, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.json"], "no temporary file left behind"


def test_invalid_profile_is_never_saved(tmp_path, good):
    path = tmp_path / "p.json"
    bad = copy.deepcopy(good)
    bad["regions"]["upper_lip"]["xi"]["mean"] = 1.5
    with pytest.raises(ProfileError):
        save_profile(bad, path)
    assert not path.exists()


def test_estimate_from_samples_quantiles(rng):
    x = rng.normal(10.0, 2.0, 200000)
    e = Estimate.from_samples(x)
    # Standard errors at n = 2e5: mean 0.0045, quantiles ~0.01; 5 sigma tolerances.
    assert e.mean == pytest.approx(10.0, abs=0.025)
    assert e.sd == pytest.approx(2.0, abs=0.02)
    assert e.lo == pytest.approx(10 - 1.96 * 2, abs=0.06)
    assert e.hi == pytest.approx(10 + 1.96 * 2, abs=0.06)
    with pytest.raises(LipcalError):
        Estimate.from_samples([1.0, math.nan])


def test_provenance_hashes_sources(tmp_path):
    f = tmp_path / "v.bin"
    f.write_bytes(b"abc")
    block = prof.provenance(seed=3, sources=[f])
    assert block["sources"][0]["sha256"] == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    assert block["seed"] == 3


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=20,
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(value=json_values)
def test_garbage_json_only_raises_profile_error(value):
    with pytest.raises(ProfileError):
        loads_profile(json.dumps(value))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_default_only_raises_profile_error(data):
    d = default_profile().to_dict()
    # Replace one random leaf of the default profile by a random JSON value.
    leaves = []

    def walk(node, path):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, (*path, k))
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, (*path, i))
        else:
            leaves.append(path)

    walk(d, ())
    path = data.draw(st.sampled_from(leaves))
    set_path(d, path, data.draw(json_values))
    try:
        p = loads_profile(json.dumps(d))
    except ProfileError:
        return
    # Accepted: then it must be fully usable, with finite kinematics over its valid range.
    lo, hi = p.valid_range
    for name in p.region_names:
        k = p.kinematics(name, np.linspace(lo, hi, 5))
        assert np.all(np.isfinite(k.s)) and np.all(k.s > 0)


@settings(max_examples=100, deadline=None)
@given(cut=st.integers(0, 4000))
def test_any_truncation_is_refused(cut):
    text = default_profile().to_json()
    if cut >= len(text.rstrip()):
        return
    with pytest.raises(ProfileError):
        loads_profile(text[:cut])
