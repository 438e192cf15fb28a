"""Utterances given by the user or kept by ``lipcal fit``: CSV, JSON or a Praat TextGrid, read and written.

An utterances file tells ``lipcal fit`` where each utterance of one video starts
and ends, instead of finding them in the audio; optionally how many syllables it
holds (exact counts for any language with a known text) and which rate group it
belongs to (otherwise the groups are formed by rate, :mod:`lipcal.fit.grouping`).
A span without a syllable count gets the audio's count of syllable nuclei inside it.

CSV: a header with ``start`` and ``end`` (s) and optionally ``syllables``, ``group``
and ``text`` (the columns ``lipcal fit`` writes beside a profile; others are
ignored)::

    start,end,syllables,group
    0.50,7.90,14,slow
    9.10,13.70,14,habitual

JSON: a list of objects with the same keys, or ``{"utterances": [...]}``.
TextGrid: the non-empty intervals of one interval tier (``tier=``, e.g. the
sentence tier of a forced aligner) are the utterances, their labels the text.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "u.csv").write_text("start,end,syllables\\n0.5,2.5,6\\n3.0,4.0,\\n")
>>> [(s.start, s.end, s.syllables) for s in read_utterances(d / "u.csv")]
[(0.5, 2.5, 6), (3.0, 4.0, None)]
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_write_bytes
from .errors import ParameterError
from .textfile import read_text

__all__ = ["Span", "read_utterances", "count_syllables", "utterances_from_spans", "write_utterances",
           "UTTERANCE_COLUMNS"]

UTTERANCE_COLUMNS = ("start", "end", "syllables", "rate", "group", "source", "text")
"""Columns of the utterances CSV that ``lipcal fit`` writes (and reads back)."""


@dataclass(frozen=True)
class Span:
    """One utterance as given: its times, and what is known of it.

    Attributes
    ----------
    start, end : float
        Seconds from the start of the video.
    syllables : int or None
        The syllable count, when given.
    group : str
        The rate group it belongs to (``""``: formed by rate).
    text : str
    source : str
        Where a given count came from (``"given"``; a file ``lipcal fit`` wrote keeps
        ``"audio"`` or ``"transcript"``).
    """

    start: float
    end: float
    syllables: int | None = None
    group: str = ""
    text: str = ""
    source: str = "given"


def _number(value, what, where):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: {what} {value!r} is not a number") from None
    if not math.isfinite(x):
        raise ParameterError(f"{where}: {what} must be a finite number, got {value!r}")
    return x


def _span(rec, where):
    missing = [k for k in ("start", "end") if rec.get(k) in (None, "")]
    if missing:
        raise ParameterError(f"{where}: no {' or '.join(missing)}; every utterance needs its start and end (s)")
    start, end = _number(rec["start"], "start", where), _number(rec["end"], "end", where)
    if start < 0 or end <= start:
        raise ParameterError(f"{where}: start {start:g} s and end {end:g} s do not make a span; give 0 <= start < end")
    syl = rec.get("syllables")
    if syl in (None, ""):
        syl = None
    else:
        n = _number(syl, "syllables", where)
        if n != int(n) or n < 1:
            raise ParameterError(f"{where}: syllables must be a whole number >= 1, got {syl!r}")
        syl = int(n)
    source = str(rec.get("source") or "given").strip()
    return Span(start=start, end=end, syllables=syl, group=str(rec.get("group") or "").strip(),
                text=str(rec.get("text") or "").strip(),
                source=source if source in ("audio", "transcript", "given") else "given")


def _from_csv(text, path):
    rows = list(csv.DictReader(io.StringIO(text)))
    if not rows:
        raise ParameterError(f"{path}: no utterances (a CSV needs a header with start,end and one row each)")
    head = {k.strip().lower(): k for k in rows[0] if k is not None}
    if "start" not in head or "end" not in head:
        raise ParameterError(f"{path}: the CSV has no start and end columns (found {', '.join(head) or 'none'})")
    return [_span({k: (r.get(orig) or "").strip() for k, orig in head.items()}, f"{path} row {i + 2}")
            for i, r in enumerate(rows)]


def _from_json(text, path):
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if isinstance(data, dict):
        data = data.get("utterances")
    if not isinstance(data, list) or not all(isinstance(x, dict) for x in data):
        raise ParameterError(f"{path}: give a list of {{\"start\", \"end\", ...}} objects "
                             "(or {\"utterances\": [...]})")
    return [_span(rec, f"{path} item {i + 1}") for i, rec in enumerate(data)]


def _from_textgrid(path, tier):
    try:
        from praatio import textgrid
        from praatio.data_classes.interval_tier import IntervalTier
    except ImportError:  # pragma: no cover - praatio is a dependency
        raise ParameterError("reading a TextGrid needs praatio: pip install praatio") from None
    try:
        tg = textgrid.openTextgrid(str(path), includeEmptyIntervals=False)
    except Exception as exc:  # noqa: BLE001 - praatio raises many kinds for a damaged file
        raise ParameterError(f"{path}: not a readable TextGrid ({type(exc).__name__}: {exc})") from None
    names = list(tg.tierNames)
    if tier is None:
        intervals = [n for n in names if isinstance(tg.getTier(n), IntervalTier)]
        if len(intervals) != 1:
            raise ParameterError(f"{path}: name the tier that holds the utterances (--utterance-tier; "
                                 f"tiers: {', '.join(names) or 'none'})")
        tier = intervals[0]
    if tier not in names:
        raise ParameterError(f"{path}: no tier {tier!r} (tiers: {', '.join(names) or 'none'})")
    t = tg.getTier(tier)
    if not isinstance(t, IntervalTier):
        raise ParameterError(f"{path}: tier {tier!r} holds points, not intervals; name an interval tier")
    return [_span({"start": e.start, "end": e.end, "text": e.label}, f"{path} tier {tier!r} interval {i + 1}")
            for i, e in enumerate(t.entries) if e.label.strip()]


def read_utterances(path, *, tier=None, duration=None):
    """The utterance spans in a CSV, JSON or TextGrid file, in time order.

    Parameters
    ----------
    path : str or Path
    tier : str, optional
        The TextGrid tier of the utterances (default: the only interval tier).
    duration : float, optional
        The video's duration (s): a span ending after it is refused.

    Returns
    -------
    tuple of Span

    Raises
    ------
    ParameterError
        A missing or unreadable file, missing times, overlapping spans or a span after
        the end of the video; the message names the row and what to give.
    """
    path = Path(path)
    if path.suffix.lower() == ".textgrid":
        if not path.is_file():
            raise ParameterError(f"{path}: no such utterances file")
        spans = _from_textgrid(path, tier)
    else:
        text = read_text(path, what="utterances file", hint="give a CSV, JSON or TextGrid of start and end times")
        spans = _from_json(text, path) if text.lstrip().startswith(("[", "{")) else _from_csv(text, path)
    if not spans:
        raise ParameterError(f"{path}: no utterances in it")
    spans = sorted(spans, key=lambda s: s.start)
    for a, b in zip(spans, spans[1:]):
        if b.start < a.end:
            raise ParameterError(f"{path}: the utterances {a.start:g}-{a.end:g} s and {b.start:g}-{b.end:g} s overlap")
    if duration is not None and spans[-1].end > duration + 1e-6:
        raise ParameterError(f"{path}: the utterance {spans[-1].start:g}-{spans[-1].end:g} s ends after the video "
                             f"({duration:.2f} s); check the times (seconds from the start of the video)")
    groups = {bool(s.group) for s in spans}
    if len(groups) > 1:
        raise ParameterError(f"{path}: give a group for every utterance or for none (then they are grouped by rate)")
    return tuple(spans)


def count_syllables(samples, sr, start, end, *, method="twoband"):
    """Syllable nuclei the audio holds between ``start`` and ``end`` (s), at least 1.

    The span's audio is analysed alone (with a little of what is around it, so that a
    nucleus at an edge is not cut), and nuclei outside the span are not counted.
    """
    from .rate import syllable_nuclei

    pad = 0.1
    i0 = max(0, int(round((start - pad) * sr)))
    i1 = min(len(samples), int(round((end + pad) * sr)))
    seg = np.asarray(samples[i0:i1], dtype=float)
    if seg.size < 0.05 * sr:
        return 1
    nuclei = syllable_nuclei(seg, sr, method=method, min_pause=max(end - start, 0.3) + 1.0) + i0 / sr
    return max(1, int(np.sum((nuclei >= start) & (nuclei <= end))))


def utterances_from_spans(spans, *, samples=None, sr=None, path="video"):
    """:class:`~lipcal.rate.Utterance` items from given spans, syllables counted in the audio where not given.

    Raises
    ------
    ParameterError
        A span without a syllable count and no audio to count it in.
    """
    from .rate import Utterance

    out = []
    for s in spans:
        if s.syllables is None:
            if samples is None:
                raise ParameterError(f"{path}: no audio to count the syllables of the utterance {s.start:g}-"
                                     f"{s.end:g} s; give a syllables column in the utterances file")
            n, source = count_syllables(samples, sr, s.start, s.end), "audio"
        else:
            n, source = s.syllables, s.source
        out.append(Utterance(start=s.start, end=s.end, syllables=n, rate=60.0 * n / (s.end - s.start),
                             source=source, text=s.text, group=s.group))
    return tuple(out)


def write_utterances(path, utterances):
    """Write utterances (:class:`~lipcal.rate.Utterance`) as the CSV :func:`read_utterances` reads, atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(UTTERANCE_COLUMNS)
    for u in utterances:
        w.writerow([f"{u.start:.4f}", f"{u.end:.4f}", int(u.syllables), f"{u.rate:.2f}", u.group, u.source, u.text])
    atomic_write_bytes(path, buf.getvalue().encode("utf-8"))
