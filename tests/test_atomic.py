"""Atomic output: a failure at any point leaves the target as it was and no temporary file."""

import os
import stat

import pytest

from lipcal.atomic import atomic_output, atomic_write_bytes
from lipcal.errors import ParameterError


def test_failure_inside_leaves_old_file_and_no_temp(tmp_path):
    target = tmp_path / "out.mp4"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_output(target, suffix=".mp4") as tmp:
            assert os.path.dirname(tmp) == str(tmp_path) and tmp.endswith(".mp4")
            with open(tmp, "wb") as fh:
                fh.write(b"half")
            raise RuntimeError("encoder died")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mp4"]


def test_success_renames_with_readable_mode(tmp_path):
    target = tmp_path / "p.json"
    atomic_write_bytes(target, b"{}")
    assert target.read_bytes() == b"{}"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644  # mkstemp's 0600 would hide it from others


def test_missing_folder_is_a_user_error(tmp_path):
    with pytest.raises(ParameterError, match="does not exist"):
        atomic_write_bytes(tmp_path / "nope" / "p.json", b"{}")
