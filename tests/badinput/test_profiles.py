"""Bad profiles through ``lipcal profile check`` and ``lipcal synth --profile``.

The exhaustive sweeps (every field missing in turn, every field of the wrong type)
run the CLI's ``main`` in this process (the same code as ``python -m lipcal``, minus the
interpreter start, so 200 cases take seconds); one case of each kind also runs as a
child process, as a user would.
"""

import copy
import json

import pytest

from lipcal.cli import main
from lipcal.profile import default_profile

from .conftest import assert_user_error, lipcal

DEFAULT = default_profile().to_dict()

# Fields a profile may omit (the schema does not require them): descriptions, the
# geometry (the synthesizer then uses its standard face), the speed share (only a
# 'mixed' strategy needs it), the free-form evidence and diagnostics notes, the seed.
OPTIONAL = {
    "name", "description", "sources", "model.eq12", "geometry", "geometry.mouth_width_mm",
    "geometry.upper_lip_height_mm", "geometry.lower_lip_height_mm", "strategy.speed_share",
    "strategy.evidence.method", "strategy.evidence.note", "diagnostics.note", "provenance.seed",
    "provenance.sources",
}
# Free-form by design (lipcal fit writes its own diagnostics there): contents not type-checked.
FREE_FORM = ("strategy.evidence.", "diagnostics.")


def _fields(obj, prefix=()):
    """Every field path of a profile (a list of records: its first record's fields)."""
    if isinstance(obj, dict):
        for key, value in obj.items():
            yield (*prefix, key), value
            yield from _fields(value, (*prefix, key))
    elif isinstance(obj, list) and obj and isinstance(obj[0], dict):
        yield from _fields(obj[0], (*prefix, 0))


def _edited(path, edit):
    data = copy.deepcopy(DEFAULT)
    node = data
    for key in path[:-1]:
        node = node[key]
    edit(node, path[-1])
    return data


def _check_in_process(tmp_path, capsys, content):
    f = tmp_path / "profile.json"
    f.write_text(content if isinstance(content, str) else json.dumps(content), encoding="utf-8")
    rc = main(["profile", "check", str(f)])
    err = capsys.readouterr().err.strip()
    return rc, err


ALL_FIELDS = [p for p, _ in _fields(DEFAULT)]
LEAVES = [(p, v) for p, v in _fields(DEFAULT) if not isinstance(v, (dict, list)) or
          (isinstance(v, list) and v and not isinstance(v[0], dict))]


def test_every_field_missing_in_turn(tmp_path, capsys):
    accepted, unnamed = set(), []
    for path in ALL_FIELDS:
        dotted = ".".join(map(str, path))
        rc, err = _check_in_process(tmp_path, capsys, _edited(path, lambda node, key: node.pop(key)))
        if rc == 0:
            accepted.add(dotted)
            continue
        assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, (dotted, err)
        if f"field {dotted}:" not in err:
            unnamed.append((dotted, err))
    assert len(ALL_FIELDS) > 80
    assert accepted == OPTIONAL
    assert unnamed == []


def test_every_field_of_the_wrong_type(tmp_path, capsys):
    unnamed = []
    for path, value in LEAVES:
        dotted = ".".join(map(str, path))
        wrong = 5 if isinstance(value, str) else "5"
        rc, err = _check_in_process(tmp_path, capsys, _edited(path, lambda node, key: node.__setitem__(key, wrong)))
        if dotted.startswith(FREE_FORM):
            assert rc == 0, err
            continue
        assert rc == 2 and len(err.splitlines()) == 1, (dotted, err)
        if dotted not in err:
            unnamed.append((dotted, err))
    assert unnamed == []


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_nan_and_inf_refused(tmp_path, capsys, token):
    text = json.dumps(DEFAULT, indent=2).replace('"mean": 0.4,', f'"mean": {token},', 1)
    assert token in text
    rc, err = _check_in_process(tmp_path, capsys, text)
    assert rc == 2 and token in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("xi", [0.0, 1.0, 1.2, -0.1])
def test_out_of_range_damping(tmp_path, capsys, xi):
    data = _edited(("regions", "lower_lip", "xi", "mean"), lambda node, key: node.__setitem__(key, xi))
    rc, err = _check_in_process(tmp_path, capsys, data)
    assert rc == 2 and "regions.lower_lip.xi.mean" in err and "range" in err


@pytest.mark.parametrize("version, needle", [(0, "unknown profile version"), ("1", "unknown profile version"),
                                             (1.5, "unknown profile version"), (2, "upgrade lipcal"),
                                             (99, "upgrade lipcal")])
def test_unknown_and_future_versions(tmp_path, capsys, version, needle):
    rc, err = _check_in_process(tmp_path, capsys, {**DEFAULT, "version": version})
    assert rc == 2 and needle in err and "version" in err


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9, 0.999])
def test_truncated_json_says_truncated(tmp_path, capsys, fraction):
    text = json.dumps(DEFAULT, indent=2)
    rc, err = _check_in_process(tmp_path, capsys, text[: int(len(text) * fraction)])
    assert rc == 2 and "not valid JSON" in err and "truncated" in err, err


def test_wrong_force_model_names_the_model_field(tmp_path, capsys):
    data = _edited(("regions", "upper_lip", "force", "model"), lambda node, key: node.__setitem__(key, "cubic"))
    rc, err = _check_in_process(tmp_path, capsys, data)
    assert rc == 2 and "regions.upper_lip.force.model" in err and "cubic" in err, err


# ---------------------------------------------------------------- as a user would
BAD = {
    "missing": lambda: json.dumps(_edited(("regions", "upper_lip", "wn"), lambda n, k: n.pop(k))),
    "wrong_type": lambda: json.dumps(_edited(("model", "alpha"), lambda n, k: n.__setitem__(k, "half"))),
    "nan": lambda: json.dumps(DEFAULT).replace('"alpha": 0.5', '"alpha": NaN'),
    "damping": lambda: json.dumps(_edited(("regions", "upper_lip", "xi", "mean"), lambda n, k: n.__setitem__(k, 1.3))),
    "unknown_version": lambda: json.dumps({**DEFAULT, "version": 0}),
    "future_version": lambda: json.dumps({**DEFAULT, "version": 2}),
    "truncated": lambda: json.dumps(DEFAULT)[:1000],
}
NAMED = {"missing": "regions.upper_lip.wn", "wrong_type": "model.alpha", "nan": "NaN",
         "damping": "regions.upper_lip.xi.mean", "unknown_version": "version", "future_version": "upgrade",
         "truncated": "not valid JSON"}


@pytest.mark.parametrize("case", sorted(BAD))
def test_profile_check_as_a_user(tmp_path, case):
    f = tmp_path / f"{case}.json"
    f.write_text(BAD[case](), encoding="utf-8")
    assert_user_error(lipcal("profile", "check", f), NAMED[case])


@pytest.mark.parametrize("case", ["missing", "nan", "future_version", "truncated"])
def test_synth_with_a_bad_profile_writes_nothing(tmp_path, sentinel, case):
    f = tmp_path / f"{case}.json"
    f.write_text(BAD[case](), encoding="utf-8")
    assert_user_error(lipcal("synth", "--text", "八百", "--profile", f, "--curves", sentinel), NAMED[case])
    assert sentinel.read_bytes() == b"previous result\n"
