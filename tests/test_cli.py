"""The command line as a user runs it: exit codes, one-line errors, no tracebacks."""

import json
import subprocess
import sys

import pytest

from lipcal.cli import main
from lipcal.profile import default_profile


def run(*args):
    proc = subprocess.run([sys.executable, "-m", "lipcal", *args], capture_output=True, text=True, timeout=120)
    return proc.returncode, proc.stdout, proc.stderr


def test_version():
    code, out, _ = run("--version")
    assert code == 0 and out.startswith("lipcal ")


def test_profile_check_valid(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(default_profile().to_json())
    assert main(["profile", "check", str(path)]) == 0


@pytest.mark.parametrize("content,needle", [
    ("", "empty"),
    ('{"format": "lipcal-profile", "version": 3}', "upgrade"),
    ('{"format": "lipcal-profile"', "not valid JSON"),
])
def test_profile_check_invalid_is_one_line_exit_2(tmp_path, content, needle):
    path = tmp_path / "p.json"
    path.write_text(content)
    code, out, err = run("profile", "check", str(path))
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_profile_check_names_field(tmp_path):
    d = default_profile().to_dict()
    d["regions"]["lower_lip"]["xi"]["mean"] = 1.4
    path = tmp_path / "p.json"
    path.write_text(json.dumps(d))
    code, _, err = run("profile", "check", str(path))
    assert code == 2 and "regions.lower_lip.xi.mean" in err


def test_model_calculator_round_trip(capsys):
    assert main(["model", "--rate", "150", "--displacement", "6", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    v = out["v_mm_s"]
    assert main(["model", "--rate", "150", "--speed", str(v), "--json"]) == 0
    back = json.loads(capsys.readouterr().out)
    assert back["s_mm"] == pytest.approx(6.0, rel=1e-9)
    assert back["contraction_time_T4_s"] == pytest.approx(6.0 / v, rel=1e-9)  # eq. 7: T/4 = s/v
    assert back["rise_time_exact_s"] > back["contraction_time_T4_s"]


@pytest.mark.parametrize("args,needle", [
    (["model", "--rate", "117", "--speed", "500"], "eq. 12"),
    (["model", "--rate", "900"], "valid range"),
    (["model", "--xi", "1.5", "--rate", "190"], "xi"),
    (["model", "--region", "nose"], "no region"),
    (["model", "--profile", "/nonexistent/p.json"], "does not exist"),
])
def test_model_user_errors_exit_2(args, needle):
    code, _, err = run(*args)
    assert code == 2, err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_import_lipcal_is_light():
    # `import lipcal` (and the model/profile core) must never import torch, kornia, dask or matplotlib;
    # nor may the corpus and population modules before a corpus is fitted.
    code = ("import sys, lipcal, lipcal.model.viscoelastic, lipcal.profile, lipcal.cli, lipcal.corpus, "
            "lipcal.population; "
            "lipcal.cli.build_parser(); "
            "bad = [m for m in ('torch', 'kornia', 'matplotlib', 'dask', 'distributed') if m in sys.modules]; "
            "print(bad)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == "[]", proc.stdout + proc.stderr


def test_closed_stdout_is_not_an_internal_error():
    # `lipcal profile schema | head -1`: the reader goes away; lipcal must not report a fault.
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(0.5); "
                             "from lipcal.cli import main; import sys; sys.exit(main(['profile', 'schema']))"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    _, err = proc.communicate(timeout=60)
    assert b"internal error" not in err and b"Traceback" not in err, err
    assert proc.returncode in (0, 141)


@pytest.mark.parametrize("argv", [
    ["fit", "{video}", "-o", "{missing}/profile.json"],
    ["fit", "{video}", "-o", "{tmp}/p.json", "--report", "{missing}/report"],
    ["track", "{video}", "-o", "{missing}/tracks.csv"],
    ["track", "{video}", "-o", "{tmp}/t.csv", "--overlay", "{missing}/overlay.mp4"],
])
def test_missing_output_folder_is_refused_before_any_work(tmp_path, monkeypatch, capsys, argv):
    # A fit takes tens of seconds: an output it cannot write must be refused before the video
    # is even opened (found first at the end, it threw the whole computation away).
    import lipcal.fit
    import lipcal.tracking.track

    def must_not_run(*a, **k):
        raise AssertionError("the long work started before the output folder was checked")

    monkeypatch.setattr(lipcal.fit, "fit_videos", must_not_run)
    monkeypatch.setattr(lipcal.tracking.track, "track_video", must_not_run)
    video = tmp_path / "v.mp4"
    video.write_bytes(b"")
    args = [a.format(video=video, missing=tmp_path / "nope", tmp=tmp_path) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "folder" in err and "nope" in err and "does not exist" in err and "mkdir -p" in err
    assert len(err.strip().splitlines()) == 1
