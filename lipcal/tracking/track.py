"""Lip points over a whole video: the :class:`Tracks` result, its CSV, and the overlay video.

:func:`track_video` streams a video (:mod:`lipcal.tracking.video`), finds the lips in the
first frames with the face-landmark model (:mod:`lipcal.tracking.landmarks`, moved onto
the lip edges by :mod:`lipcal.tracking.refine`) or takes them from ``init``, follows the six
points with the improved optical flow (:class:`lipcal.tracking.flow.LipFlow`), checks each
frame against the landmarks (:mod:`lipcal.tracking.anchor`), smooths the points with an RTS
smoother that bridges low-confidence frames, and expresses the lip motion in the face's
frame (head motion removed). Where the flow is lost it starts again on the landmarks;
frames without a trustworthy estimate keep a low ``conf`` -- they are flagged, never
silently filled in. ``finder="colour"`` finds the lips by the face box and lip colour
instead (:mod:`lipcal.tracking.face`), at the start and where the track is lost.

CSV columns (one row per frame): ``frame, t``, then ``<name>_x, <name>_y,
<name>_conf`` for each of :data:`~lipcal.tracking.face.POINT_NAMES`, then
``upper_lip_disp_px, lower_lip_disp_px, width_px``.

Displacements are measured along the mouth's vertical axis (perpendicular to
the line through the corners at rest, in the face's frame of frame 0), from
the rest shape of the first frame, positive = opening for both lips (the
upper lip up, the lower lip down), as :class:`lipcal.synth.animation.Animation`
has them. A lip's displacement is that of its outer point on the middle column
(``upper_outer``, ``lower_outer``): the outer contour is tracked most reliably
(the inner one borders teeth, tongue and the dark opening), and a lip moves
nearly rigidly up and down at its middle (on the sample videos the outer and
inner points give the same displacement to 0.01 px). ``width_px`` is the
corner-to-corner distance in the face's frame.

Examples
--------
>>> import numpy as np, tempfile, os
>>> from lipcal.tracking.track import Tracks
>>> n = 3
>>> tr = Tracks(t=np.arange(n) / 30.0, frame=np.arange(n), points=np.zeros((n, 6, 2)) + 5.0,
...             conf=np.ones((n, 6)), upper_lip_px=np.zeros(n), lower_lip_px=np.array([0.0, 1.5, 3.0]),
...             width_px=np.full(n, 40.0), fps=30.0)
>>> path = os.path.join(tempfile.mkdtemp(), "tracks.csv")
>>> tr.to_csv(path)
>>> back = Tracks.from_csv(path)
>>> back.lower_lip_px.tolist(), back.fps
([0.0, 1.5, 3.0], 30.0)
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ExposureError, NoFaceFoundError, ParameterError, TrackingLostError, VideoError
from ..textfile import read_text
from .face import (
    POINT_NAMES,
    check_exposure,
    exposure_ok,
    find_lips,
    load_points,
    match_level,
    measure_exposure,
    mouth_exposure,
    mouth_roi,
    validate_points,
)
from .flow import LipFlow, apply_similarity, fit_similarity, invert_similarity, rts_smooth

__all__ = ["Tracks", "track_video", "track_piece", "join_pieces", "seam_gaps", "TrackPiece", "write_overlay",
           "lip_displacements", "CSV_COLUMNS"]

CSV_COLUMNS = (("frame", "t")
               + tuple(f"{n}_{c}" for n in POINT_NAMES for c in ("x", "y", "conf"))
               + ("upper_lip_disp_px", "lower_lip_disp_px", "width_px"))

# Confidence below which a frame's point is not trusted (smoother weight 0, flagged).
MIN_CONF = 0.3


@dataclass(frozen=True)
class Tracks:
    """The six lip points over a video.

    Attributes
    ----------
    t : ndarray (n,)
        Frame times (s, from the frames' timestamps).
    frame : ndarray of int (n,)
        Frame indices.
    points : ndarray (n, 6, 2)
        Smoothed points in image pixels, :data:`~lipcal.tracking.face.POINT_NAMES` order.
    conf : ndarray (n, 6)
        Confidence in [0, 1]; below :data:`MIN_CONF` the point is an interpolation
        across frames that could not be tracked.
    upper_lip_px, lower_lip_px : ndarray (n,)
        Head-compensated vertical displacement of each lip from rest (px, positive = opening).
    width_px : ndarray (n,)
        Mouth width in the face's frame (px).
    fps : float
        Mean frame rate.
    """

    t: np.ndarray
    frame: np.ndarray
    points: np.ndarray
    conf: np.ndarray
    upper_lip_px: np.ndarray
    lower_lip_px: np.ndarray
    width_px: np.ndarray
    fps: float

    @property
    def n_frames(self):
        return int(self.t.size)

    @property
    def valid(self):
        """Frames where every point's confidence is at least :data:`MIN_CONF`."""
        return np.all(self.conf >= MIN_CONF, axis=1)

    def to_csv(self, path):
        """Write the CSV (columns in :data:`CSV_COLUMNS`) atomically."""
        from ..atomic import atomic_write_bytes

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(CSV_COLUMNS)
        for i in range(self.n_frames):
            row = [int(self.frame[i]), f"{self.t[i]:.6f}"]
            for k in range(6):
                row += [f"{self.points[i, k, 0]:.3f}", f"{self.points[i, k, 1]:.3f}", f"{self.conf[i, k]:.3f}"]
            row += [f"{self.upper_lip_px[i]:.3f}", f"{self.lower_lip_px[i]:.3f}", f"{self.width_px[i]:.3f}"]
            w.writerow(row)
        atomic_write_bytes(path, buf.getvalue().encode("utf-8"))

    @classmethod
    def from_csv(cls, path):
        """Read a CSV written by :meth:`to_csv` (``fps`` from the median frame interval).

        Raises
        ------
        ParameterError
            Missing file, missing columns or non-numeric values.
        """
        text = read_text(path, what="tracks file", hint="give a CSV written by lipcal track")
        rows = list(csv.reader(io.StringIO(text)))
        if not rows:
            raise ParameterError(f"{path}: empty tracks file")
        head = rows[0]
        missing = [c for c in CSV_COLUMNS if c not in head]
        if missing:
            raise ParameterError(f"{path}: not a lipcal tracks CSV (missing columns {', '.join(missing[:4])})")
        idx = [head.index(c) for c in CSV_COLUMNS]
        try:
            data = np.array([[float(r[i]) for i in idx] for r in rows[1:] if r], dtype=np.float64)
        except (ValueError, IndexError):
            raise ParameterError(f"{path}: non-numeric or short rows in the tracks CSV") from None
        if data.shape[0] == 0:
            raise ParameterError(f"{path}: the tracks CSV has no rows")
        if not np.all(np.isfinite(data)):
            raise ParameterError(f"{path}: the tracks CSV holds non-finite values")
        t = data[:, 1]
        pc = data[:, 2:20].reshape(-1, 6, 3)
        dt = np.diff(t)
        fps = float(1.0 / np.median(dt)) if dt.size and np.median(dt) > 0 else 0.0
        return cls(t=t, frame=data[:, 0].astype(int), points=pc[:, :, :2].copy(), conf=pc[:, :, 2].copy(),
                   upper_lip_px=data[:, 20].copy(), lower_lip_px=data[:, 21].copy(), width_px=data[:, 22].copy(),
                   fps=round(fps, 6))


# ------------------------------------------------------------------ tracking
def _plausible(points, rest_width):
    """Whether six points still look like a mouth (corners in order, width within reason).

    (The vertical order of the middle points is enforced by the tracker itself.)
    """
    p = points
    width = np.linalg.norm(p[1] - p[0])
    if not np.all(np.isfinite(p)) or p[0, 0] >= p[1, 0]:
        return False
    return 0.5 * rest_width <= width <= 1.8 * rest_width


MIN_HEIGHT_RATIO = 0.6
"""Smallest outer height (upper_outer to lower_outer) of re-found lips, as a fraction of the thinnest
confident outer height tracked so far (the lips at rest or closed).

Argument: the outer height is the two lips' thickness plus the opening, so it is least with the lips
closed; spreading the lips (a smile, /i/) stretches and thins them by about 20-30%, and pressing them
together (a bilabial) flattens them a little more: 0.6 leaves room for both. A "mouth" thinner than
that is one lip, or the opening alone, that the colour segmentation took for the lips, and restarting
the tracker on it would make every later point wrong with full confidence.
"""

WIDTH_RANGE = (0.6, 1.5)
"""Re-found mouth width, as a fraction of the width at the start, that is accepted.

Argument: rounding (/u/, /o/) narrows the mouth by up to ~30% and spreading widens it by up to
~20-25% (50 mm at rest; Farkas 1994 norms); on top of that the face may come nearer or go further
(a few percent in a seated recording, more with a hand-held phone): 0.6-1.5.
"""


def _face_around(points):
    """The face box in which :func:`lipcal.tracking.face.find_lips` would search for this mouth.

    A frontal mouth at rest is about 0.39 face-box widths wide with its centre about 0.8 box
    heights below the box's top (the synthetic face: 66 px in a 168 px box; the sample videos:
    centre at 0.80 h), so the box is rebuilt from the mouth's width and centre.
    """
    from .face import FaceBox

    p = np.asarray(points, np.float64)
    w = max(8.0, float(np.linalg.norm(p[1] - p[0]))) / 0.39
    cx, cy = float(p[:, 0].mean()), 0.5 * float(p[2, 1] + p[5, 1])
    return FaceBox(cx - 0.5 * w, cy - 0.8 * w, w, w)


def _plausible_redetection(points, *, rest_height, rest_width):
    """Whether re-found lips are plausibly this speaker's whole mouth (see :data:`MIN_HEIGHT_RATIO`,
    :data:`WIDTH_RANGE`)."""
    p = np.asarray(points, np.float64)
    height = float(np.linalg.norm(p[5] - p[2]))
    width = float(np.linalg.norm(p[1] - p[0]))
    return (height >= MIN_HEIGHT_RATIO * rest_height
            and WIDTH_RANGE[0] * rest_width <= width <= WIDTH_RANGE[1] * rest_width)


# Pseudo-hue contrast (lips minus skin) below which a video is treated as having no
# usable lip colour (grey-scale, or lips the colour of the skin): the check is skipped.
_MIN_CONTRAST = 0.01


def _lip_contrast(frame, p):
    """Mean pseudo-hue R/(R+G) on the two lips' bodies minus on the skin above and below.

    ``frame`` is a :class:`lipcal.tracking.video.Frame` (only the mouth's region is converted to
    colour) or a BGR image.
    """
    width = float(np.linalg.norm(p[1] - p[0]))
    m = max(4.0, 0.3 * width)
    bx0, by0 = int(np.floor(p[:, 0].min() - m)), int(np.floor(p[:, 1].min() - m))
    bx1, by1 = int(np.ceil(p[:, 0].max() + m)) + 1, int(np.ceil(p[:, 1].max() + m)) + 1
    H, W = (frame.image if hasattr(frame, "bgr_crop") else np.asarray(frame)).shape[:2]
    bx0, by0 = max(0, bx0), max(0, by0)
    bx1, by1 = min(W, bx1), min(H, by1)
    p = np.asarray(p, np.float64) - [bx0, by0]
    h, w = max(0, by1 - by0), max(0, bx1 - bx0)
    xm = 0.5 * (p[2, 0] + p[5, 0])
    hw = max(1, int(round(0.08 * width)))
    d = max(2.0, 0.1 * width)
    # Only the middle column strip is read (and converted to colour): the patches all lie in it.
    x0, x1 = max(0, int(round(xm)) - hw), min(w, int(round(xm)) + hw + 1)
    if x1 > x0 and h > 0:
        img = (frame.bgr_crop(bx0 + x0, by0, bx0 + x1, by1) if hasattr(frame, "bgr_crop")
               else np.asarray(frame)[by0:by1, bx0 + x0:bx0 + x1])

    def mean_hue(yc, half):
        y0, y1 = max(0, int(round(yc - half))), min(h, int(round(yc + half)) + 1)
        if y1 <= y0 or x1 <= x0:
            return np.nan
        patch = img[y0:y1].astype(np.float64)
        return float(np.mean(patch[..., 2] / (patch[..., 2] + patch[..., 1] + 1.0)))

    upper = mean_hue(0.5 * (p[2, 1] + p[3, 1]), max(0.5, 0.25 * (p[3, 1] - p[2, 1])))
    lower = mean_hue(0.5 * (p[4, 1] + p[5, 1]), max(0.5, 0.25 * (p[5, 1] - p[4, 1])))
    skin = _mean_finite(mean_hue(p[2, 1] - d, 1.0), mean_hue(p[5, 1] + d, 1.0))
    value = _mean_finite(upper, lower) - skin
    return float(value) if np.isfinite(value) else 0.0


def _mean_finite(*values):
    """Mean of the finite values; NaN when there is none (np.nanmean without its warning:
    the lips may have left the picture)."""
    v = [x for x in values if np.isfinite(x)]
    return float(np.mean(v)) if v else np.nan


def _in_video(exc, path, frames):
    """An :class:`ExposureError` of one picture, restated for the video ``path`` (frames: where measured)."""
    return ExposureError(f"{path}: {exc}", measure=exc.measure, value=exc.value, limit=exc.limit,
                         frames=tuple(frames))


def _find_start(frames, search_frames, path):
    """Find the lips in the first frames; returns (index, frame, points, buffered frames)."""
    searched, last, exposure = [], None, None
    buffered = []
    for fr in frames:
        buffered.append(fr)
        searched.append(fr.index)
        try:
            det = find_lips(fr.bgr())
            return fr.index, det.points, buffered
        except ExposureError as exc:  # lips seen, in a picture too dark/blown out to trust them
            last = exposure = exc
        except NoFaceFoundError as exc:
            last = exc
        if len(searched) >= search_frames:
            break
    if not searched:
        raise VideoError(f"{path}: no frames to track")
    if exposure is not None:
        raise _in_video(exposure, path, searched)
    why = f" ({last})" if last is not None else ""
    why = why.split("; give")[0] + (")" if "; give" in why else "")
    raise NoFaceFoundError(f"{path}: no face with clear lips in frames {searched[0]}-{searched[-1]}{why}; "
                           "give the six lip points of frame 0 with --init points.json "
                           "(format: see lipcal.tracking.face)", frames=tuple(searched))


FINDERS = ("landmarks", "colour")
"""Where the lips come from: the learned landmark model (:mod:`lipcal.tracking.landmarks`, anchoring
the flow every frame; the default) or the Haar face box and the lip colour (:func:`lipcal.tracking.face.find_lips`,
at the start and when the track is lost: for faces the model cannot see, such as painted ones)."""

MIN_MOUTH_PX = 10.0
"""Smallest mouth (corner to corner, px) the landmark path tracks: the landmark model still finds
faces with 6-8 px mouths, but the flow's helpers then lie on a few pixels of compressed colour
(carphone's 16 px mouth is the smallest measured to track)."""


def track_video(path, *, init=None, progress=None, search_frames=30, smooth=True, redetect=True,
                lost_frames=3, flow=None, backend="opencv", finder="landmarks", anchor=None):
    """Track the six lip points through a video.

    Parameters
    ----------
    path : str or Path
        The video.
    init : array_like (6, 2), str or Path, optional
        The six points of frame 0 (or a JSON file of them, :func:`lipcal.tracking.face.load_points`);
        default: found by ``finder`` in the first ``search_frames`` frames.
    progress : callable, optional
        Called as ``progress(done, total)`` after each frame (total is an estimate).
    search_frames : int, optional
        How many frames to search for a face at the start (default 30). Frames before
        the one where the lips were found get that frame's points with confidence 0.
    smooth : bool, optional
        RTS-smooth the points (default True).
    redetect : bool, optional
        Start the flow again where the track is lost (default True). With the landmark
        finder, lost is what :func:`lipcal.tracking.anchor.is_lost` says, and the flow restarts
        on the anchors at once. With the colour finder, lost is ``lost_frames`` frames of low
        confidence; every frame is then flagged and the lips are searched again every third
        frame until found; lips found thinner or narrower than the speaker's can be
        (:data:`MIN_HEIGHT_RATIO`, :data:`WIDTH_RANGE`) are not taken.
    flow : LipFlow, optional
        A configured (unstarted) tracker; default ``LipFlow()``. It is fed the frames with their
        grey level matched to the start frame's where the light changed (all but the torch backend's).
    backend : {"opencv", "torch"}
        The dense step of the default tracker: OpenCV's DIS (default) or the batched torch port of DIS in
        :mod:`lipcal.tracking.flow_torch` (needs ``lipcal[torch]``; reads the gray frames into memory first).
    finder : {"landmarks", "colour"}
        Where the lips come from (:data:`FINDERS`): the landmark model, which anchors the flow
        in every frame (:mod:`lipcal.tracking.anchor`; default), or the Haar face box and lip colour
        of :func:`lipcal.tracking.face.find_lips`, used only at the start and where the track is lost.
    anchor : AnchorSettings, optional
        How the landmarks anchor the flow (:class:`lipcal.tracking.anchor.AnchorSettings`).

    Returns
    -------
    Tracks

    Raises
    ------
    VideoError
        Not a readable video.
    NoFaceFoundError
        No face (or no lips, or a mouth under :data:`MIN_MOUTH_PX`) in the frames searched (the error
        lists them); give ``init``.
    ModelFileError
        The landmark model is missing or unreadable (the error names the package to reinstall).
    TrackingLostError
        Fewer than a fifth of the frames could be tracked.
    """
    return join_pieces([track_piece(path, init=init, progress=progress, search_frames=search_frames,
                                    redetect=redetect, lost_frames=lost_frames, flow=flow, backend=backend,
                                    finder=finder, anchor=anchor)], path=path, smooth=smooth)


def track_piece(path, *, first=0, stop=None, init=None, progress=None, search_frames=30, redetect=True,
                lost_frames=3, flow=None, backend="opencv", finder="landmarks", anchor=None):
    """Track the frames ``[first, stop)`` of a video on their own, to be joined by :func:`join_pieces`.

    Pieces of one video can be tracked side by side (``lipcal fit`` cuts a long video in its
    pauses). Each piece starts as :func:`track_video` starts a video: the lips found by the
    finder in its first ``search_frames`` frames (``init``: the points of frame ``first``), its
    head motion relative to its start frame.

    Parameters
    ----------
    path : str or Path
    first : int
        The piece's first frame.
    stop : int, optional
        The frame after its last (default: the end of the video).
    init, progress, search_frames, redetect, lost_frames, flow, backend, finder, anchor
        As :func:`track_video` (``progress`` counts the piece's frames).

    Returns
    -------
    TrackPiece

    Raises
    ------
    As :func:`track_video`; :class:`~lipcal.errors.VideoError` also where the video has no frame
    ``first``.
    """
    from .anchor import AnchorSettings
    from .video import iter_frames, probe

    if finder not in FINDERS:
        raise ParameterError(f"finder must be one of {', '.join(FINDERS)}, got {finder!r}")
    if anchor is not None and not isinstance(anchor, AnchorSettings):
        raise ParameterError(f"anchor must be an AnchorSettings, got {type(anchor).__name__}")
    for name, v in (("first", first), ("stop", stop)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0):
            raise ParameterError(f"{name} must be a frame index >= 0, got {v!r}")
    if stop is not None and stop <= first:
        raise ParameterError(f"stop ({stop}) must come after first ({first})")
    info = probe(path)
    if init is not None and isinstance(init, (str, Path)):
        init = load_points(init)
    if not isinstance(search_frames, (int, np.integer)) or search_frames < 1:
        raise ParameterError(f"search_frames must be a positive integer, got {search_frames!r}")
    if backend not in ("opencv", "torch"):
        raise ParameterError(f"backend must be 'opencv' or 'torch', got {backend!r}")
    n_piece = max(1, (info.n_frames if stop is None else min(stop, info.n_frames)) - first)
    settings = anchor if anchor is not None else AnchorSettings()
    mesh = None
    if finder == "landmarks":
        from .landmarks import FaceMesh

        mesh = FaceMesh()          # the model files checked before any work
    try:
        frames = iter_frames(path, gray=True, start=int(first), stop=stop)
        landmarks0 = None
        if init is not None:
            first_frame = next(frames, None)
            if first_frame is None:
                raise VideoError(f"{path}: no frames to track")
            start_points = validate_points(init, shape=first_frame.image.shape, name="init points")
            try:  # too dark or clipped: the flow cannot follow the lips' edges even from given points
                check_exposure(measure_exposure(first_frame.image, mouth_roi(start_points, first_frame.image.shape)))
            except ExposureError as exc:
                raise _in_video(exc, path, [first_frame.index]) from None
            start, buffered = first_frame.index, [first_frame]
        elif mesh is not None:
            start, start_points, landmarks0, buffered = _find_start_landmarks(mesh, frames, search_frames, path,
                                                                              settings)
        else:
            start, start_points, buffered = _find_start(frames, search_frames, path)
        if backend == "torch" and flow is None:
            from .flow_torch import TorchLipFlow, require_torch

            require_torch()
            flow = TorchLipFlow([fr.image for fr in iter_frames(path, gray=True, start=int(first), stop=stop)])
        tracker = flow if flow is not None else LipFlow()

        def frames_all():
            yield from buffered
            yield from frames

        run = dict(path=path, total=n_piece, frames=frames_all(), start=start, start_points=start_points,
                   tracker=tracker, progress=progress, redetect=redetect)
        if mesh is not None:
            out = _track_landmarks(**run, mesh=mesh, landmarks0=landmarks0, from_init=init is not None,
                                   settings=settings)
        else:
            out = _track_colour(**run, lost_frames=lost_frames)
    finally:
        if mesh is not None:
            mesh.close()
    if out.t.size == 0:
        raise VideoError(f"{path}: no frames to track")
    return TrackPiece(first=int(first), fps=float(info.fps), raw=out)


@dataclass(frozen=True)
class TrackPiece:
    """Frames of a video tracked on their own (:func:`track_piece`).

    Attributes
    ----------
    first : int
        The first frame asked for.
    fps : float
        The video's mean frame rate.
    raw : object
        What the tracking loop measured, before smoothing (lipcal's own; for :func:`join_pieces`).
    """

    first: int
    fps: float
    raw: object


def join_pieces(pieces, *, path="the video", smooth=True):
    """One :class:`Tracks` from pieces of a video tracked apart (in frame order, each starting at or
    before the frame after the one before).

    A later piece's head motion is relative to its own start frame; it is carried to the first
    piece's by the earlier pieces' head at that frame where they overlap it (pieces cut with a
    frame of overlap), else by the landmark model's rigid face points, so that the displacements
    of every piece are measured from the first piece's rest shape. The frames where two pieces
    overlap come from the later piece; its start is a restart (as where a track is lost).

    Parameters
    ----------
    pieces : sequence of TrackPiece
    path : str, optional
        Named in errors.
    smooth : bool
        As :func:`track_video`.

    Returns
    -------
    Tracks
    """
    pieces = list(pieces)
    if not pieces:
        raise ParameterError("no pieces to join")
    raws = [pieces[0].raw]
    heads = [pieces[0].raw.heads]
    for prev, piece in zip(pieces, pieces[1:]):
        r = piece.raw
        if r.frame[0] > raws[-1].frame[-1] + 1:
            raise ParameterError(f"{path}: the pieces leave out frames {raws[-1].frame[-1] + 1}-{r.frame[0] - 1}")
        at = np.flatnonzero(raws[-1].frame == r.start)
        if at.size:        # the earlier pieces' head at this piece's start frame
            carry = heads[-1][at[0]]
        else:
            carry = _rigid_motion(pieces[0].raw.rigid0, r.rigid0, fallback=heads[-1][-1])
        keep = raws[-1].frame < r.frame[0]
        raws[-1] = _cut(raws[-1], keep)
        heads[-1] = heads[-1][keep]
        raws.append(r)
        heads.append(np.array([_compose(carry, h) for h in r.heads]).reshape(-1, 2, 3))
    if len(raws) == 1:
        joined = raws[0]
    else:
        def cat(name):
            parts = [getattr(x, name) for x in raws]
            return None if any(p is None for p in parts) else np.concatenate(parts)

        joined = _Raw(t=cat("t"), frame=cat("frame"), start=raws[0].start, points=cat("points"), conf=cat("conf"),
                      weight=cat("weight"), heads=np.concatenate(heads), head_conf=cat("head_conf"),
                      flow=cat("flow"), landmarks=cat("landmarks"), disagreement=cat("disagreement"),
                      restarts=tuple(i for x in raws for i in x.restarts) + tuple(x.start for x in raws[1:]),
                      rigid0=raws[0].rigid0)
    return _finish(path, pieces[0].fps, joined, smooth=smooth)


def seam_gaps(pieces):
    """How far apart two consecutive pieces put the lips at the frame both hold (their seam).

    A start that went wrong (a later piece begun on an open mouth, its points on the wrong
    edges) shows here: the earlier piece's flow followed the lips into that frame.

    Parameters
    ----------
    pieces : sequence of TrackPiece
        In frame order, cut with a frame of overlap (:func:`track_piece` with ``stop`` one past
        the next piece's ``first``).

    Returns
    -------
    ndarray
        Per seam, the largest distance of a point between the two pieces at the later piece's start
        frame, in mouth widths (the earlier piece's corner distance); NaN where the earlier piece
        does not reach that frame.
    """
    out = []
    for a, b in zip(pieces, pieces[1:]):
        ra, rb = a.raw, b.raw
        ia = np.flatnonzero(ra.frame == rb.start)
        if not ia.size:     # the later piece found the lips only after the earlier one ended
            out.append(np.nan)
            continue
        pa, pb = ra.points[ia[0]], rb.points[np.flatnonzero(rb.frame == rb.start)[0]]
        width = float(np.linalg.norm(pa[1] - pa[0])) or np.nan
        out.append(float(np.max(np.linalg.norm(pa - pb, axis=1))) / width)
    return np.asarray(out, dtype=float)


def _cut(r, keep):
    """The frames ``keep`` of a raw piece."""
    sel = lambda a: None if a is None else a[keep]  # noqa: E731
    return _Raw(t=r.t[keep], frame=r.frame[keep], start=r.start, points=r.points[keep], conf=r.conf[keep],
                weight=r.weight[keep], heads=r.heads[keep], head_conf=r.head_conf[keep], flow=sel(r.flow),
                landmarks=sel(r.landmarks), disagreement=sel(r.disagreement),
                restarts=tuple(i for i in r.restarts if i in set(r.frame[keep].tolist())), rigid0=r.rigid0)


@dataclass(frozen=True)
class _Raw:
    """What a tracking loop measured, frame by frame, before smoothing."""

    t: np.ndarray
    frame: np.ndarray
    start: int
    points: np.ndarray          # (n, 6, 2) the output before smoothing
    conf: np.ndarray            # (n, 6)
    weight: np.ndarray          # (n, 6) the smoother's weight of each point
    heads: np.ndarray           # (n, 2, 3)
    head_conf: np.ndarray       # (n,)
    flow: np.ndarray | None = None         # (n, 6, 2) the flow's own points (landmark path)
    landmarks: np.ndarray | None = None    # (n, 6, 2) the landmark model's, NaN without a face
    disagreement: np.ndarray | None = None  # (n, 6), NaN without a face
    restarts: tuple = ()
    rigid0: np.ndarray | None = None        # the landmark model's rigid points at the start frame


def _smoother_weight(conf):
    """Confident points count fully; a point the flow was unsure of, in a frame whose other points
    are fine, counts a little (bridging it across fast motion would be worse than its own estimate);
    frames lost as a whole are bridged."""
    good = conf >= MIN_CONF
    frame_ok = np.median(conf, axis=1) >= MIN_CONF
    return np.where(good, 1.0, np.where(frame_ok[:, None] & (conf > 0), 0.3, 0.0))


def _finish(path, fps, r, *, smooth):
    """Smoothing, the head-compensated displacements and the checks common to both finders."""
    raw, conf, heads, head_conf = r.points, r.conf.copy(), r.heads, r.head_conf
    n = raw.shape[0]
    if n == 0:
        raise VideoError(f"{path}: no frames to track")
    good = conf >= MIN_CONF
    if good.all(axis=1).mean() < 0.2 and n >= 10:
        raise TrackingLostError(f"{path}: the lips could be tracked in only {good.all(axis=1).mean():.0%} of "
                                f"{n} frames; check the overlay, or give --init points.json on a clearer frame 0")
    pts = raw.copy()
    if smooth and n >= 3:
        dt = 1.0  # per frame
        # All twelve coordinates in one call (columns x0, y0, x1, ...; each point's weight on both).
        pts = rts_smooth(raw.reshape(n, 12), dt=dt, meas_sd=0.15,
                         weights=np.repeat(r.weight, 2, axis=1)).reshape(n, 6, 2)
        hp = np.stack([heads[:, 0, 0], heads[:, 1, 0], heads[:, 0, 2], heads[:, 1, 2]], axis=1)
        hw = np.where(head_conf > 0.2, 1.0, 0.0)
        if hw.any():
            hs = rts_smooth(hp, dt=dt, meas_sd=0.1, weights=np.repeat(hw[:, None], 4, 1))
            heads = np.stack([np.stack([hs[:, 0], -hs[:, 1], hs[:, 2]], 1),
                              np.stack([hs[:, 1], hs[:, 0], hs[:, 3]], 1)], axis=1)
    bad = ~np.all(np.isfinite(pts), axis=(1, 2))
    if bad.any():  # a point with no confident frame at all: keep the raw estimate, flagged
        pts[bad] = raw[bad]
        conf[bad] = 0.0
    up, lo, width = lip_displacements(pts, heads, start_index=int(np.searchsorted(r.frame, r.start)))
    return Tracks(t=r.t, frame=np.asarray(r.frame, int), points=pts, conf=np.clip(conf, 0.0, 1.0),
                  upper_lip_px=up, lower_lip_px=lo, width_px=width, fps=float(fps))


def _second_look(mesh, fr, lips, settings):
    """The landmarks of the start frame, looked at once more with the mesh in its tracking state.

    The mesh's first pass on a frame sits in the face detector's box, every later one in the box of
    its own last landmarks. On clean pictures the two agree within the model's spread (0.004-0.028
    disagreement units on the sample, portrait, GRID and carphone clips); on heavily compressed
    ones the first is an outlier (carphone_distorted: 0.125, a mouth 13.4 px wide and 9.6 px open,
    then 10.5 px and 7.3 px on the same frame, as in the frames after it), and the start is the
    rest shape of every displacement. So the second pass is taken where the two disagree by more
    than :attr:`~lipcal.tracking.anchor.AnchorSettings.blend_from`; elsewhere the first is kept
    (the edge refinement from either is as good, and a move of a pixel can change which edges it
    finds: docs/design/anchoring.md#the-start-frame).
    """
    from .anchor import disagreement

    again = mesh.find(fr.rgb())
    if again is None or np.max(disagreement(again.points, lips.points, settings)) <= settings.blend_from:
        return lips
    return again


def _find_start_landmarks(mesh, frames, search_frames, path, settings):
    """The first frame where the landmark model finds a face: (index, refined points, its landmarks, buffered)."""
    from .refine import refine_points

    searched, buffered, small = [], [], None
    for fr in frames:
        buffered.append(fr)
        searched.append(fr.index)
        lips = mesh.find(fr.rgb())
        if lips is not None:
            lips = _second_look(mesh, fr, lips, settings)
        if lips is not None and lips.mouth_width < MIN_MOUTH_PX:
            small, lips = lips.mouth_width, None
        if lips is not None:
            try:
                validate_points(lips.points, shape=fr.image.shape)
            except ParameterError:   # a face partly outside the picture
                lips = None
        if lips is not None:
            start_points = refine_points(fr.bgr(), fr.image, lips).points
            try:
                check_exposure(measure_exposure(fr.image, mouth_roi(start_points, fr.image.shape)))
            except ExposureError as exc:
                raise _in_video(exc, path, searched) from None
            return fr.index, start_points, lips, buffered
        if len(searched) >= search_frames:
            break
    if not searched:
        raise VideoError(f"{path}: no frames to track")
    what = (f"a face, but its mouth is only {small:.0f} px wide (at least {MIN_MOUTH_PX:.0f} px needed)"
            if small is not None else "no face the landmark model can find")
    raise NoFaceFoundError(f"{path}: {what} in frames {searched[0]}-{searched[-1]}; "
                           "give the six lip points of frame 0 with --init points.json "
                           "(format: see lipcal.tracking.face)", frames=tuple(searched))


def _flow_step(tracker, fr, last, ref):
    """One flow step on a frame level-matched to the reference where the light changed."""
    exposure = mouth_exposure(fr.image, last)
    img = match_level(fr.image, exposure, ref) if tracker.takes_level_matched_frames else fr.image
    return tracker.update(img), exposure


def _track_landmarks(*, path, total, frames, start, start_points, tracker, progress, redetect, mesh, landmarks0,
                     from_init, settings):
    """The landmark path: the flow anchored by the landmark model in every frame (:mod:`lipcal.tracking.anchor`)."""
    from .anchor import agreed, anchor_points, blend, confidence, disagreement, is_lost, learn_offset, offset_sample
    from .refine import refine_points

    S = settings
    eye = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    nan6 = np.full((6, 2), np.nan)
    ts, idxs, flow_pts, fconf, lms, heads, head_conf, fixed = [], [], [], [], [], [], [], []
    seen, limits = [], []
    samples, restarts = [], []
    base_head = eye.copy()
    rigid0 = None
    rest_width = float(np.linalg.norm(start_points[1] - start_points[0]))
    badly_lit, lost_run, started, unsure = False, 0, False, False
    last = start_points
    k = 0
    for fr in frames:
        ts.append(fr.t)
        idxs.append(fr.index)
        if fr.index < start:           # before the lips were found: flagged, filled in later
            flow_pts.append(start_points)
            fconf.append(np.zeros(6))
            limits.append(0.0)
            lms.append(nan6)
            heads.append(eye)
            head_conf.append(0.0)
            fixed.append(True)
            k += 1
            if progress is not None:
                progress(k, total)
            continue
        # The landmarks every frame on a small mouth; on a wide one (where they seldom move the
        # flow's points) every S.wide_every frames, and in any frame after one the flow was unsure of.
        wide = float(np.linalg.norm(last[1] - last[0])) > (S.widen_from if S.widen_from is not None else np.inf)
        looked = (not started or not wide or lost_run > 0 or unsure
                  or (fr.index - start) % S.wide_every == 0)
        if not started:
            lips = landmarks0 if landmarks0 is not None else mesh.find(fr.rgb())
        else:
            lips = mesh.find(fr.rgb()) if looked else None
        if lips is not None and lips.mouth_width < 0.5 * MIN_MOUTH_PX:
            lips = None
        m = lips.points if lips is not None else None
        if not started:
            tracker.start(fr.image, start_points)
            started = True
            rigid0 = lips.rigid if lips is not None else None
            ref_contrast = _lip_contrast(fr, start_points)
            ref_exposure = mouth_exposure(fr.image, start_points)
            span_ok = exposure_ok(ref_exposure)
            if m is not None:
                if from_init:
                    samples.append(offset_sample(start_points, m))
                else:
                    ref = refine_points(fr.bgr(), fr.image, lips)
                    samples.append(offset_sample(ref.points, m, which=ref.refined))
            flow_pts.append(start_points)
            fconf.append(np.ones(6))
            limits.append(1.0)
            heads.append(eye)
            head_conf.append(1.0)
            fixed.append(True)
        else:
            step, exposure = _flow_step(tracker, fr, last, ref_exposure)
            H = _compose(base_head, step.head)
            f, own = step.points, step.conf.copy()
            # What the picture allows, whatever the flow and the landmarks say (an upper bound):
            lim = 1.0
            if not _plausible(f, rest_width):
                lim = 0.05
            if ref_contrast > _MIN_CONTRAST:
                # The lips must still look like lips: redder than the skin above and below them
                # (a hand in front of the mouth is not; the landmark model would draw lips on it).
                lim *= float(np.clip(_lip_contrast(fr, f) / ref_contrast / 0.5, 0.0, 1.0))
            if not exposure_ok(exposure, grey_span=span_ok):
                lim = min(lim, 0.05)      # too dark or blown out to trust; the flow goes on
                badly_lit = True
            elif badly_lit:
                lim = min(lim, 0.5 * MIN_CONF)   # the first frame back (see lipcal.tracking.face)
                badly_lit = False
            c = np.minimum(own, lim)
            restarted = False
            if m is not None:
                if len(samples) < S.offset_frames:
                    if from_init and not restarts:
                        samples.append(offset_sample(f, m))
                    else:
                        ref = refine_points(fr.bgr(), fr.image, lips)
                        samples.append(offset_sample(ref.points, m, which=ref.refined))
                a = anchor_points(m, learn_offset(samples))
                D = disagreement(f, a, S)
                lost_run = lost_run + 1 if is_lost(D, c, S) else 0
                if redetect and lost_run >= S.lost_frames and not badly_lit:
                    # Lost: the flow starts again, its points that disagree with their anchors on
                    # the anchors (moved to the lip edges where the image shows them), the others
                    # where they were (a restart that moved them would step the displacements).
                    ref = refine_points(fr.bgr(), fr.image, lips)
                    p_new = np.where(ref.refined[:, None], ref.points, a)
                    p_new = np.where((D > S.blend_from)[:, None], p_new, f)
                    try:
                        p_new = validate_points(p_new, shape=fr.image.shape)
                    except ParameterError:
                        p_new = None
                    if (p_new is not None and ref_contrast > _MIN_CONTRAST
                            and _lip_contrast(fr, p_new) < 0.5 * ref_contrast):
                        p_new = None    # "lips" not as red as the speaker's: a hand, not the mouth
                    if p_new is not None:
                        # The face's motion from the start to here, for the displacements: from the
                        # mesh's rigid landmarks (the flow's own head estimate may be what was lost).
                        base_head = _rigid_motion(rigid0, lips.rigid, fallback=H)
                        tracker.start(fr.image, p_new)
                        ref_exposure = mouth_exposure(fr.image, p_new)
                        span_ok = exposure_ok(ref_exposure)
                        f, own = p_new, np.full(6, 0.5)
                        restarts.append(fr.index)
                        restarted = True
                        lost_run = 0
            elif looked:
                lim = min(lim, S.no_face_conf)     # no face to check the flow against
            unsure = float(np.median(np.minimum(own, lim))) < S.lost_flow_conf
            flow_pts.append(f)
            fconf.append(own)
            limits.append(lim)
            heads.append(H)
            head_conf.append(step.head_conf)
            fixed.append(restarted)
        lms.append(m if m is not None else nan6)
        seen.append(looked)
        last = flow_pts[-1]
        k += 1
        if progress is not None:
            progress(k, total)
    n = len(ts)
    f_all = np.array(flow_pts, np.float64).reshape(n, 6, 2)
    own = np.array(fconf, np.float64).reshape(n, 6)
    lim = np.array(limits, np.float64)[:, None]
    fc = np.minimum(own, lim)
    L = np.array(lms, np.float64).reshape(n, 6, 2)
    fixed = np.array(fixed, bool)
    # The output, with the offset learned over the whole learning window (the first frames used a
    # running median of it for the decisions above).
    o = learn_offset(samples) if samples else np.zeros((6, 2))
    pts, conf, weight = f_all.copy(), fc.copy(), _smoother_weight(fc)
    D_all = np.full((n, 6), np.nan)
    has = np.all(np.isfinite(L), axis=(1, 2))
    seen = np.array([True] * (n - len(seen)) + seen, bool)
    held = np.zeros(6)
    for i in range(n):
        if fixed[i]:
            held = np.zeros(6)
            continue
        if has[i]:
            a = anchor_points(L[i], o)
            D = held = D_all[i] = disagreement(f_all[i], a, S)
            pts[i] = blend(f_all[i], a, D, S)
            conf[i] = confidence(np.minimum(lim[i], agreed(own[i], D, S)), D, S)
            moved = D > S.blend_from
            # A point the anchor moved is measured by it: the smoother takes it (bridging it would
            # put it between the flow's and the anchor's), whatever its confidence.
            weight[i] = np.where(moved, 1.0, _smoother_weight(conf[i:i + 1])[0])
        elif not seen[i]:
            # between two frames the landmarks were looked at: the flow's points, with the
            # confidence the last look gave them
            conf[i] = confidence(fc[i], held, S)
            weight[i] = _smoother_weight(conf[i:i + 1])[0]
    return _Raw(t=np.asarray(ts, np.float64), frame=np.asarray(idxs, int), start=start, points=pts, conf=conf,
                weight=weight, heads=np.array(heads).reshape(n, 2, 3), head_conf=np.asarray(head_conf, np.float64),
                flow=f_all, landmarks=L, disagreement=D_all, restarts=tuple(restarts), rigid0=rigid0)


def _rigid_motion(rigid0, rigid, *, fallback):
    """The similarity (2, 3) taking the start frame's rigid landmarks to this frame's; ``fallback``
    where either is missing or the fit has fewer than 6 inliers."""
    if rigid0 is None or rigid is None:
        return fallback
    M, inliers = fit_similarity(np.asarray(rigid0), np.asarray(rigid), threshold=2.0)
    return M if int(np.sum(inliers)) >= 6 else fallback


def _track_colour(*, path, total, frames, start, start_points, tracker, progress, redetect, lost_frames):
    """The colour path: the flow alone, the lips searched by colour at the start and where it is lost."""
    # Frames whose light changed are rescaled to the reference's level (lipcal.tracking.face.match_level)
    # for every tracker that takes them (LipFlow.takes_level_matched_frames; not the torch backend).
    level_match = tracker.takes_level_matched_frames
    n_est = total + 16
    ts, idxs = [], []
    raw = np.zeros((n_est, 6, 2))
    conf = np.zeros((n_est, 6))
    heads = np.zeros((n_est, 2, 3))
    head_conf = np.zeros(n_est)

    def grow(k):
        nonlocal raw, conf, heads, head_conf
        if k < raw.shape[0]:
            return
        m = 2 * raw.shape[0]
        raw = np.concatenate([raw, np.zeros((m - raw.shape[0], 6, 2))])
        conf = np.concatenate([conf, np.zeros((m - conf.shape[0], 6))])
        heads = np.concatenate([heads, np.zeros((m - heads.shape[0], 2, 3))])
        head_conf = np.concatenate([head_conf, np.zeros(m - head_conf.shape[0])])

    eye = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    base_head = eye.copy()      # reference face -> face of the tracker's current start frame
    low_run, lost, wait = 0, False, 0
    badly_lit = False    # the previous frame was too dark or blown out to trust
    last_good = start_points  # the last points tracked with confidence
    redetect_every = 3   # frames between attempts to find the lips again while lost
    rest_width = float(np.linalg.norm(start_points[1] - start_points[0]))
    rest_height = float(np.linalg.norm(start_points[5] - start_points[2]))  # thinnest confident so far
    k = 0

    started = False
    for fr in frames:
        grow(k)
        ts.append(fr.t)
        idxs.append(fr.index)
        if fr.index < start:           # before the lips were found: flagged, filled in later
            raw[k] = start_points
            heads[k] = eye
            k += 1
            if progress is not None:
                progress(k, total)
            continue
        if not started:
            tracker.start(fr.image, start_points)
            started = True
            ref_contrast = _lip_contrast(fr, start_points)
            ref_exposure = mouth_exposure(fr.image, start_points)
            # False only where the start passed find_lips' check over its wider search region but
            # the mouth's own region spans few grey levels: then only clipping is judged later.
            span_ok = exposure_ok(ref_exposure)
            raw[k], conf[k], heads[k], head_conf[k] = start_points, 1.0, eye, 1.0
        else:
            exposure = mouth_exposure(fr.image, raw[k - 1])
            step = tracker.update(match_level(fr.image, exposure, ref_exposure) if level_match else fr.image)
            H = _compose(base_head, step.head)
            c = step.conf.copy()
            if not _plausible(step.points, rest_width):
                c[:] = np.minimum(c, 0.05)
            if ref_contrast > _MIN_CONTRAST:
                # The lips must still look like lips: redder than the skin above and below
                # them. A hand or a microphone in front of the mouth fails this check.
                ratio = _lip_contrast(fr, step.points) / ref_contrast
                c = c * float(np.clip(ratio / 0.5, 0.0, 1.0))
            low_run = low_run + 1 if float(np.median(c)) < MIN_CONF else 0
            if low_run >= lost_frames:
                lost = True
            if lost:
                # Lost: the flow may have followed whatever covered the mouth, so nothing it
                # says is trusted (flagged) until the lips are found again.
                c = np.minimum(c, 0.5 * MIN_CONF)
            if not exposure_ok(exposure, grey_span=span_ok):
                # The light changed: too dark or blown out to trust (flagged), but not lost: the
                # flow goes on, and re-registers to its reference lips when the light returns.
                c = np.minimum(c, 0.05)
                badly_lit = True
            elif badly_lit:
                # The first frame back: its flow step started from the badly lit frame, and the
                # re-registration to the reference lips needs this frame to pull it back.
                c = np.minimum(c, 0.5 * MIN_CONF)
                badly_lit = False
            raw[k], conf[k], heads[k], head_conf[k] = step.points, c, H, step.head_conf
            if np.all(c >= MIN_CONF):
                last_good = step.points
                rest_height = min(rest_height, float(np.linalg.norm(step.points[5] - step.points[2])))
            if redetect and lost and wait <= 0:
                image = fr.bgr()
                try:
                    det = find_lips(image)
                except NoFaceFoundError:
                    det = None
                if det is None and last_good is not None:
                    # No frontal face (a turned or tilted head; the colour segmentation needs
                    # none): search where the mouth last was.
                    try:
                        det = find_lips(image, face=_face_around(last_good))
                    except NoFaceFoundError:
                        det = None
                if det is not None and ref_contrast > _MIN_CONTRAST \
                        and _lip_contrast(fr, det.points) < 0.5 * ref_contrast:
                    det = None  # "lips" that are not as red as the speaker's were: not the lips
                if det is not None and not _plausible_redetection(det.points, rest_height=rest_height,
                                                                  rest_width=rest_width):
                    det = None  # one lip, or the opening alone: keep waiting for the whole mouth
                if det is not None:
                    base_head = H
                    tracker.start(fr.image, det.points)
                    ref_exposure = mouth_exposure(fr.image, det.points)
                    raw[k] = det.points
                    conf[k] = np.full(6, 0.5 * det.score + 0.25)
                    low_run, lost = 0, False
                else:
                    wait = redetect_every
            wait -= 1
        k += 1
        if progress is not None:
            progress(k, total)
    n = k
    raw, conf, heads, head_conf = raw[:n], conf[:n], heads[:n], head_conf[:n]
    return _Raw(t=np.asarray(ts, np.float64), frame=np.asarray(idxs, int), start=start, points=raw, conf=conf,
                weight=_smoother_weight(conf), heads=heads, head_conf=head_conf)


def _compose(A, B):
    """A then B as (2, 3) transforms: x -> B(A(x))."""
    A3 = np.vstack([A, [0.0, 0.0, 1.0]])
    B3 = np.vstack([B, [0.0, 0.0, 1.0]])
    return (B3 @ A3)[:2]


def lip_displacements(points, heads, *, start_index=0):
    """Head-compensated lip displacements and mouth width (px) from points and head transforms.

    Parameters
    ----------
    points : ndarray (n, 6, 2)
        The six points per frame (image px).
    heads : ndarray (n, 2, 3)
        Per frame, the similarity transform from the reference face to the frame's face.
    start_index : int
        The frame whose shape is the rest (the reference of the displacements).

    Returns
    -------
    upper, lower, width : ndarray (n,)
        As :class:`Tracks` has them (see the module).
    """
    n = points.shape[0]
    face = np.empty_like(points)
    for i in range(n):
        face[i] = apply_similarity(invert_similarity(heads[i]), points[i])
    rest = face[start_index]
    axis = rest[1] - rest[0]
    axis = axis / (np.linalg.norm(axis) + 1e-12)
    down = np.array([-axis[1], axis[0]])  # perpendicular, pointing down in the image
    if down[1] < 0:
        down = -down
    up = -((face[:, 2] - rest[2]) @ down)
    lo = (face[:, 5] - rest[5]) @ down
    width = np.linalg.norm(face[:, 1] - face[:, 0], axis=1)
    return up, lo, width


# ------------------------------------------------------------------ overlay
def _contours(p):
    """Outer and inner lip contour polylines through the six points (quadratic arcs)."""
    def arc(a, m, b, n=12):
        s = np.linspace(0.0, 1.0, n)[:, None]
        # A quadratic Bezier through a, m (at s = 1/2) and b.
        c = 2 * m - 0.5 * (a + b)
        return (1 - s) ** 2 * a + 2 * s * (1 - s) * c + s ** 2 * b

    L, R = p[0], p[1]
    outer = np.vstack([arc(L, p[2], R), arc(R, p[5], L)])
    inner = np.vstack([arc(L, p[3], R), arc(R, p[4], L)])
    return outer, inner


def write_overlay(path, tracks, out, *, progress=None):
    """Draw the tracked points and lip contours on the video's frames (H.264 MP4, atomic).

    Points are green where confident and red where not (below :data:`MIN_CONF`).
    """
    import cv2

    from .video import iter_frames, write_video

    scale = 1

    def frames():
        for fr in iter_frames(path):
            i = fr.index
            img = fr.image.copy()
            if i < tracks.n_frames:
                p = tracks.points[i]
                ok = tracks.conf[i] >= MIN_CONF
                col = (0, 220, 0) if ok.all() else (0, 0, 255)
                outer, inner = _contours(p)
                sh = 4
                for poly in (outer, inner):
                    cv2.polylines(img, [np.round(poly * (1 << sh)).astype(np.int32)], True, col, 1,
                                  cv2.LINE_AA, shift=sh)
                r = max(1, int(round(img.shape[1] / 320)))
                for k in range(6):
                    c = (0, 255, 255) if ok[k] else (0, 0, 255)
                    cv2.circle(img, (int(round(p[k, 0] * 16)), int(round(p[k, 1] * 16))), r * 16 * scale, c, -1,
                               cv2.LINE_AA, shift=4)
            if progress is not None:
                progress(i + 1, tracks.n_frames)
            yield img

    write_video(out, frames(), fps=tracks.fps if tracks.fps > 0 else 30.0)
