"""Fixtures of the bad-input tests: the generated corpus and a CLI runner.

The corpus is generated once per session by tools/make_badinput.py (nothing
hand-made is committed); every case runs ``python -m lipcal ...`` in a child
process, as a user would, so that exit codes, stderr and files left behind are
the ones a user sees.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


from tools import make_badinput  # noqa: E402


@dataclass(frozen=True)
class Run:
    rc: int
    stdout: str
    stderr: str


def cli_env():
    env = dict(os.environ)
    env.pop("LIPCAL_DEBUG", None)
    env["COLUMNS"] = "200"          # rich tables and one-line messages are not wrapped
    env["PYTHONWARNINGS"] = "default"  # a leaked warning shows on stderr, as a user would see it
    return env


def lipcal(*args, cwd=None, timeout=300):
    """Run ``python -m lipcal ARGS`` in a child; return its exit code, stdout and stderr."""
    res = subprocess.run([sys.executable, "-m", "lipcal", *map(str, args)], capture_output=True, text=True,
                         cwd=cwd, env=cli_env(), timeout=timeout)
    return Run(res.returncode, res.stdout, res.stderr)


def assert_user_error(run, *needles):
    """Exit 2, exactly one stderr line 'lipcal: error: ...' naming each needle, no traceback."""
    assert run.rc == 2, (run.rc, run.stderr[-2000:])
    assert "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("lipcal: error: ")
    for n in needles:
        assert n.lower() in lines[0].lower(), (n, lines[0])
    return lines[0]


def assert_clean_success(run):
    """Exit 0 and nothing on stderr but lipcal's own 'warning:' lines (no traceback, no leaked warning)."""
    assert run.rc == 0, (run.rc, run.stderr[-2000:])
    assert "Traceback" not in run.stderr
    for line in run.stderr.strip().splitlines():
        assert line.startswith(("lipcal: warning: ", "warning: ")), run.stderr


@pytest.fixture(scope="session")
def corpus(tmp_path_factory):
    """{case: path} of the generated bad-input corpus (about 15 s to make)."""
    return make_badinput.make_corpus(tmp_path_factory.mktemp("badinput"))


@pytest.fixture(scope="session")
def base_tracks(corpus, tmp_path_factory):
    """Tracks of the clean face video, through the CLI: the reference for the degraded ones."""
    from lipcal.tracking.track import Tracks

    out = tmp_path_factory.mktemp("base_tracks") / "base.csv"
    run = lipcal("track", corpus["base"], "-o", out)
    assert_clean_success(run)
    return Tracks.from_csv(out)


@pytest.fixture
def sentinel(tmp_path):
    """An output path that already holds a previous result: a failed run must leave it untouched."""
    path = tmp_path / "previous_result"
    path.write_bytes(b"previous result\n")
    return path


@pytest.fixture(scope="session")
def track(corpus, tmp_path_factory):
    """``track(case)`` -> (Run, Tracks or None): ``lipcal track`` on a corpus case, run once per session."""
    from lipcal.tracking.track import Tracks

    cache = {}
    folder = tmp_path_factory.mktemp("tracked")

    def run(case, *extra):
        key = (case, *extra)
        if key not in cache:
            out = folder / f"{case}{len(cache)}.csv"
            src = corpus[case] if case in corpus else make_badinput.carphone_distorted().with_name(case)
            res = lipcal("track", src, "-o", out, *extra)
            cache[key] = (res, Tracks.from_csv(out) if res.rc == 0 else None, out)
        return cache[key]

    return run
