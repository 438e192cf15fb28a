"""Atomic file output: write beside the target, then rename over it.

Every file lipcal writes goes through here, so that a crash, an exception or
Ctrl-C at any point leaves the target as it was (or absent): never half a file.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> atomic_write_bytes(d / "a.txt", b"hello")
>>> (d / "a.txt").read_bytes()
b'hello'
>>> with atomic_output(d / "b.txt") as tmp:
...     _ = pathlib.Path(tmp).write_text("written by a library that wants a path")
>>> (d / "b.txt").read_text()
'written by a library that wants a path'
>>> sorted(p.name for p in d.iterdir())
['a.txt', 'b.txt']
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import ParameterError

__all__ = ["atomic_output", "atomic_write_bytes", "atomic_write_json"]


def _directory(path):
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise ParameterError(f"cannot write {path}: folder {directory} does not exist")
    return directory


@contextmanager
def atomic_output(path, *, suffix=".tmp", mode=0o644):
    """Yield a temporary path beside ``path``; on success rename it over ``path``.

    For writers that need a file name (PyAV, OpenCV). If the block raises (or is
    interrupted), the temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    path : str or Path
        The target.
    suffix : str
        Suffix of the temporary file (some writers infer the format from it).
    mode : int
        Permissions of the finished file (``mkstemp`` creates it 0600).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=_directory(path))
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_bytes(path, payload):
    """Write ``payload`` to ``path`` atomically (temp file beside it, fsync, rename).

    A crash or an exception at any point leaves ``path`` as it was.
    """
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_json(path, obj, *, indent=2):
    """Write ``obj`` as UTF-8 JSON (non-ASCII kept, a final newline) to ``path`` atomically.

    Raises
    ------
    ValueError
        ``obj`` holds a NaN or an infinity: JSON has no such numbers, and lipcal writes none.
    """
    text = json.dumps(obj, indent=indent, ensure_ascii=False, allow_nan=False) + "\n"
    atomic_write_bytes(path, text.encode("utf-8"))
