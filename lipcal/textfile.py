"""Reading the text files users hand to lipcal (manifests, transcripts, trees, CSVs).

One place decides what a user sees when such a file is missing, is a folder, is not
UTF-8 or cannot be read: a :class:`~lipcal.errors.ParameterError` whose one-line
message names the kind of file, its path and what to do. A byte-order mark (as
spreadsheet programs write) is accepted and dropped.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "t.txt").write_bytes(b"\\xef\\xbb\\xbf\\xe4\\xb8\\xad\\xe5\\x9b\\xbd")
>>> read_text(d / "t.txt", what="transcript")
'中国'
>>> try:
...     read_text(d / "nope.csv", what="manifest", hint="give the path of a CSV file")
... except Exception as exc:
...     print(type(exc).__name__, str(exc).replace(str(d), "D"))
ParameterError manifest D/nope.csv does not exist; give the path of a CSV file
"""

from __future__ import annotations

from pathlib import Path

from .errors import ParameterError

__all__ = ["read_text"]


def read_text(path, *, what, hint=""):
    """Read a whole UTF-8 text file a user gave, or raise an error that says what is wrong.

    Parameters
    ----------
    path : str or path-like
        The file.
    what : str
        What the file is, as the user knows it ("manifest", "transcript", ...): it
        starts the error messages.
    hint : str, optional
        What to do when the file does not exist (appended after a semicolon).

    Returns
    -------
    str
        The text, without a leading byte-order mark.

    Raises
    ------
    ParameterError
        The file does not exist, is a folder, is not UTF-8 text, or cannot be read
        (permissions, I/O error).
    """
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ParameterError(f"{what} {path} does not exist" + (f"; {hint}" if hint else "")) from None
    except IsADirectoryError:
        raise ParameterError(f"{what} {path} is a folder; give the path of the file itself") from None
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{what} {path} is not UTF-8 text (byte {exc.start}: {exc.reason}); "
                             "save it as UTF-8 and retry") from None
    except OSError as exc:
        raise ParameterError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
