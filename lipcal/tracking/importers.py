"""Lip tracks from other tools' CSV files, as :class:`~lipcal.tracking.track.Tracks`.

``lipcal fit --tracks FILE`` fits from tracks made earlier (lipcal's own, kept beside
every profile) or by another tool, instead of tracking the video again. The format
is told by the header:

==================  ============================================================  ======================
format              columns                                                       the six points
==================  ============================================================  ======================
lipcal tracks       ``lipcal track``'s CSV (:data:`~.track.CSV_COLUMNS`)            as written
lipcal points       ``frame``, ``t``, ``<point>_x``, ``<point>_y`` (e.g. the       as named
                    shared MediaPipe/dlib reference CSVs)
OpenFace 2.0        FeatureExtraction's ``frame, timestamp, confidence, success,   68-point 48, 54, 51,
                    x_0 ... x_67, y_0 ... y_67`` (px)                               62, 66, 57
MediaPipe mesh      ``x_<i>``, ``y_<i>`` for the 468 (478) mesh landmarks, px or    mesh 61, 291, 0, 13,
                    normalised to the frame (0-1), ``frame`` or ``t``/``timestamp`` 14, 17
==================  ============================================================  ======================

(:mod:`lipcal.tracking.points` has the index of each point.) Where the file holds
rigid face landmarks (OpenFace's nose and eye corners, the mesh's), the head's
similarity transform from the first confident frame is fitted to them each frame
and removed from the lip motion, as lipcal's tracker does; with the six points
alone it is not (keep the head still, or use lipcal's own tracks). A point's
confidence is 1 where it is given (OpenFace: its per-frame ``confidence`` where
``success`` is 1, else 0).

Examples
--------
>>> import tempfile, pathlib
>>> from lipcal.tracking.points import POINT_NAMES
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> cols = ["frame", "t"] + [f"{n}_{a}" for n in POINT_NAMES for a in "xy"]
>>> row = lambda i, lo: [i, i / 25] + [40, 50, 80, 50, 60, 45, 60, 49, 60, 49 + lo, 60, 55 + lo]
>>> text = ",".join(cols) + "\\n" + "\\n".join(",".join(map(str, row(i, lo))) for i, lo in enumerate([0, 2, 4]))
>>> _ = (d / "p.csv").write_text(text)
>>> tr = read_tracks(d / "p.csv")
>>> tr.fps, tr.lower_lip_px.round(3).tolist()
(25.0, [0.0, 2.0, 4.0])
"""

from __future__ import annotations

import csv
import io

import numpy as np

from ..errors import ParameterError
from ..textfile import read_text
from .points import IBUG68_INDEX, MEDIAPIPE_INDEX, POINT_NAMES

__all__ = ["read_tracks", "FORMATS"]

FORMATS = ("lipcal tracks", "lipcal points", "OpenFace 2.0", "MediaPipe mesh")
"""The formats :func:`read_tracks` tells apart by their header."""

_IBUG68_RIGID = (27, 28, 29, 30, 31, 33, 35, 36, 39, 42, 45)      # nose bridge and base, eye corners
_MESH_RIGID = (6, 168, 197, 195, 5, 4, 33, 133, 362, 263)          # nose bridge and tip, eye corners


def _table(path):
    text = read_text(path, what="tracks file", hint="give a CSV of lip points (lipcal, OpenFace or MediaPipe)")
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if r]
    if len(rows) < 2:
        raise ParameterError(f"{path}: the tracks CSV has no rows under its header")
    head = [h.strip() for h in rows[0]]
    index = {h: i for i, h in enumerate(head)}

    def column(name, *, required=True):
        i = index.get(name)
        if i is None:
            if required:
                raise ParameterError(f"{path}: no column {name!r}")
            return None
        out = np.full(len(rows) - 1, np.nan)
        for k, r in enumerate(rows[1:]):
            v = r[i].strip() if i < len(r) else ""
            if v:
                try:
                    out[k] = float(v)
                except ValueError:
                    raise ParameterError(f"{path} row {k + 2}: {name} {v!r} is not a number") from None
        return out

    return head, column


def _detect(head):
    names = set(head)
    from .track import CSV_COLUMNS

    if set(CSV_COLUMNS) <= names:
        return "lipcal tracks"
    if {f"{n}_{a}" for n in POINT_NAMES for a in "xy"} <= names:
        return "lipcal points"
    if {"x_291", "y_291", "x_17", "y_17"} <= names:
        return "MediaPipe mesh"
    if {"x_48", "y_48", "x_67", "y_67"} <= names:
        return "OpenFace 2.0"
    return None


def _times(path, column, n, fps):
    t = column("t", required=False)
    if t is None:
        t = column("timestamp", required=False)
    frame = column("frame", required=False)
    if t is None or not np.all(np.isfinite(t)):
        if fps is None:
            raise ParameterError(f"{path}: the CSV gives no times (a t or timestamp column); give the video too, "
                                 "whose frame rate times the rows")
        t = np.arange(n) / float(fps)
    if frame is None or not np.all(np.isfinite(frame)):
        frame = np.arange(n)
    frame = frame.astype(int) - int(frame[0])     # OpenFace counts from 1
    dt = np.diff(t)
    if dt.size and not np.all(dt > 0):
        raise ParameterError(f"{path}: the times do not increase from row to row")
    return t, frame


def _landmarks(column, indices, frame_size, path):
    xy = np.stack([np.stack([column(f"x_{i}"), column(f"y_{i}")], axis=1) for i in indices], axis=1)
    finite = xy[np.isfinite(xy)]
    if finite.size and finite.max() <= 1.5:        # normalised to the frame, as MediaPipe gives them
        if frame_size is None:
            raise ParameterError(f"{path}: the landmarks are normalised (0-1); give the video, whose frame size "
                                 "scales them to pixels")
        xy = xy * np.asarray(frame_size, dtype=float)
    return xy


def _heads(rigid, ok):
    """Per frame, the similarity from the first good frame's rigid landmarks to the frame's (identity where unknown)."""
    from .flow import fit_similarity

    n = rigid.shape[0]
    heads = np.tile(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), (n, 1, 1))
    good = ok & np.all(np.isfinite(rigid), axis=(1, 2))
    if not good.any():
        return heads
    ref = rigid[int(np.flatnonzero(good)[0])]
    for i in np.flatnonzero(good):
        heads[i], _ = fit_similarity(ref, rigid[i], threshold=2.0)
    return heads


def read_tracks(path, *, fps=None, frame_size=None):
    """Tracks from a CSV of lipcal, OpenFace 2.0 or MediaPipe lip points (see the module for the formats).

    Parameters
    ----------
    path : str or Path
    fps : float, optional
        The video's frame rate, for files without a time column.
    frame_size : (int, int), optional
        The video's ``(width, height)``, for landmarks normalised to the frame.

    Returns
    -------
    Tracks

    Raises
    ------
    ParameterError
        Not one of the formats (the message lists the columns each needs), non-numeric
        values, no confident frame, or times that do not increase.
    """
    from .track import Tracks, lip_displacements

    head, column = _table(path)
    fmt = _detect(head)
    if fmt is None:
        raise ParameterError(
            f"{path}: not a lip tracks CSV lipcal knows: give lipcal's (lipcal track), one with frame, t and "
            "<point>_x/_y columns for left_corner, right_corner, upper_outer, upper_inner, lower_inner, "
            "lower_outer, OpenFace 2.0's (x_48 ... y_67) or a MediaPipe mesh CSV (x_0 ... y_467)")
    if fmt == "lipcal tracks":
        return Tracks.from_csv(path)
    n = len(column(head[0]))
    t, frame = _times(path, column, n, fps)
    if fmt == "lipcal points":
        pts = np.stack([np.stack([column(f"{p}_x"), column(f"{p}_y")], axis=1) for p in POINT_NAMES], axis=1)
        conf = np.where(np.all(np.isfinite(pts), axis=2), 1.0, 0.0)
        heads = np.tile(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), (n, 1, 1))
    else:
        table = IBUG68_INDEX if fmt == "OpenFace 2.0" else MEDIAPIPE_INDEX
        rigid_idx = _IBUG68_RIGID if fmt == "OpenFace 2.0" else _MESH_RIGID
        pts = _landmarks(column, [table[p] for p in POINT_NAMES], frame_size, path)
        conf = np.where(np.all(np.isfinite(pts), axis=2), 1.0, 0.0)
        if fmt == "OpenFace 2.0":
            success = column("success", required=False)
            confidence = column("confidence", required=False)
            if success is not None:
                conf = conf * (success[:, None] > 0)
            if confidence is not None:
                conf = conf * np.clip(np.nan_to_num(confidence), 0.0, 1.0)[:, None]
        rigid = _landmarks(column, rigid_idx, frame_size, path) if all(f"x_{i}" in head for i in rigid_idx) else None
        ok = np.all(conf > 0.3, axis=1)
        heads = (_heads(rigid, ok) if rigid is not None
                 else np.tile(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), (n, 1, 1)))
    valid = np.all(conf > 0.3, axis=1)
    if not valid.any():
        raise ParameterError(f"{path}: no frame has all six lip points ({fmt} CSV)")
    pts = np.where(np.isfinite(pts), pts, np.nan)
    # frames without points take the nearest known ones (flagged by their confidence of 0)
    idx = np.flatnonzero(valid)
    fill = idx[np.clip(np.searchsorted(idx, np.arange(n)), 0, idx.size - 1)]
    pts = np.where(valid[:, None, None], pts, pts[fill])
    up, lo, width = lip_displacements(pts, heads, start_index=int(idx[0]))
    # the mean frame rate: tools round their time stamps (OpenFace to 1 ms), which biases a median interval
    rate = float((n - 1) / (t[-1] - t[0])) if n > 1 else float(fps or 0.0)
    return Tracks(t=t, frame=frame, points=pts, conf=conf, upper_lip_px=up, lower_lip_px=lo, width_px=width,
                  fps=round(rate, 6))
