"""Tests of lipcal.textfile: every way a user's text file can be unreadable gives one
ParameterError that names the kind of file and the path."""

import os

import pytest

from lipcal.errors import ParameterError
from lipcal.textfile import read_text


def test_reads_utf8_and_drops_a_byte_order_mark(tmp_path):
    p = tmp_path / "m.csv"
    p.write_bytes("\ufeffspeaker,video\n张三,a.mp4\n".encode("utf-8"))
    assert read_text(p, what="manifest") == "speaker,video\n张三,a.mp4\n"


def test_missing_file_names_it_and_says_what_to_do(tmp_path):
    with pytest.raises(ParameterError, match=r"^manifest .*nope\.csv does not exist; give a CSV$"):
        read_text(tmp_path / "nope.csv", what="manifest", hint="give a CSV")


def test_a_folder_is_not_a_file(tmp_path):
    with pytest.raises(ParameterError, match="transcript .* is a folder"):
        read_text(tmp_path, what="transcript")


def test_not_utf8_says_where_and_how_to_fix(tmp_path):
    p = tmp_path / "gbk.txt"
    p.write_bytes("中国科大".encode("gbk"))       # a Chinese Windows default encoding
    with pytest.raises(ParameterError, match=r"transcript .*gbk\.txt is not UTF-8 text \(byte 0: .*save it as UTF-8"):
        read_text(p, what="transcript")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file(tmp_path):
    p = tmp_path / "locked.txt"
    p.write_text("x")
    p.chmod(0)
    with pytest.raises(ParameterError, match="cannot read transcript .*locked.txt"):
        read_text(p, what="transcript")
