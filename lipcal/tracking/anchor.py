"""The improved flow anchored by a landmark model: per-frame blend, confidence, when the track is lost.

The improved flow (:class:`~lipcal.tracking.flow.LipFlow`) follows the lips to a fraction of
a pixel, but where it loses them it goes on, confidently, on whatever it holds; a
landmark model (:mod:`lipcal.tracking.landmarks`) never loses a face it sees, but its
points wander by a pixel or a few from frame to frame, and by a different constant from
the lip edges on every face. So each frame:

1. **the anchor** ``a = m + W R o``: the landmark points ``m`` plus the landmark model's
   offset from the lip edges on this face, ``o`` (in mouth widths, in the mouth's frame
   ``R``: it turns and scales with the mouth), learned as the median over the first
   :attr:`AnchorSettings.offset_frames` frames of each frame's edge-refined points
   (:func:`lipcal.tracking.refine.refine_points`) minus its landmarks
   (:func:`offset_sample`, :func:`learn_offset`);
2. **the disagreement** ``D`` of each point (:func:`disagreement`): its distance from the
   flow's, in mouth widths (with a floor for small mouths, and widened on large ones, where
   the flow is the better of the two by far);
3. **the output** (:func:`blend`): the flow's point where ``D`` is under
   :attr:`~AnchorSettings.blend_from`, the anchor's from :attr:`~AnchorSettings.blend_to`,
   linear between. Nothing accumulates: the blend of one frame does not move the next
   frame's flow (a landmark glitch taken into a correction stayed for over 100 frames
   when it did; docs/design/anchoring.md);
4. **the confidence** (:func:`confidence`): the flow's, times a ramp from 1 at
   :attr:`~AnchorSettings.conf_from` to 0 at :attr:`~AnchorSettings.conf_to`: a point on which
   the two disagree by more than ``conf_to`` mouth widths is not confident;
5. **lost** (:func:`is_lost`): at least :attr:`~AnchorSettings.lost_points` points over
   :attr:`~AnchorSettings.lost_disagreement` for :attr:`~AnchorSettings.lost_frames` frames in
   a row (or the flow's median confidence under :attr:`~AnchorSettings.lost_flow_conf`): the
   flow is restarted on the anchors, refined to the edges.

Examples
--------
>>> import numpy as np
>>> from lipcal.tracking.anchor import AnchorSettings, blend, confidence, disagreement
>>> flow = np.array([[0, 0], [40, 0], [20, -6], [20, -1], [20, 1], [20, 7]], float)
>>> anchor = flow + [[0.8, 0], [0, 0], [0, 0], [0, 2.4], [0, 4.0], [0, 0]]
>>> s = AnchorSettings()
>>> D = disagreement(flow, anchor, s)
>>> D.round(3).tolist()
[0.02, 0.0, 0.0, 0.06, 0.1, 0.0]
>>> blend(flow, anchor, D, s)[3:5].round(2).tolist()      # half-way, and all the anchor's
[[20.0, 0.2], [20.0, 5.0]]
>>> confidence(np.ones(6), D, s).round(2).tolist()
[1.0, 1.0, 1.0, 1.0, 0.5, 1.0]
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .refine import mouth_frame

__all__ = ["AnchorSettings", "disagreement", "blend", "confidence", "agreed", "is_lost", "offset_sample",
           "learn_offset", "anchor_points"]


@dataclass(frozen=True)
class AnchorSettings:
    """How the landmarks anchor the flow; every field has a measured default (docs/design/anchoring.md).

    Parameters
    ----------
    blend_from, blend_to : float
        Disagreement (mouth widths) where the output starts to take the anchor, and where it is
        the anchor. 0.04 is about the spread of two landmark models on real faces (MediaPipe
        against dlib on the GRID clips: 0.02-0.035 median); 0.08 is twice the worst the
        landmark model is off on the sample videos in most frames.
    conf_from, conf_to : float
        Disagreement where the confidence starts to fall, and where it is 0.
    min_width : float
        Mouth width (px) below which disagreements are measured in ``min_width`` px: on a small
        mouth a pixel of the model's jitter is a large share of it.
    widen_from : float or None
        Mouth width (px) above which the gates widen in proportion to the width: on a large
        mouth the flow's windows are no longer at their minimum, and the flow is right where
        the landmarks are a few px off. None: never.
    lost_points, lost_disagreement, lost_frames : int, float, int
        The track is lost when at least ``lost_points`` points disagree by more than
        ``lost_disagreement`` for ``lost_frames`` frames in a row.
    lost_flow_conf : float
        ... or when the flow's median confidence stays under this for ``lost_frames`` frames.
    wide_every : int
        On a mouth wider than ``widen_from`` the landmarks are looked at every ``wide_every`` frames
        (and in every frame after one whose flow was unsure): there they seldom move the flow's points,
        and they cost as much as the flow.
    offset_frames : int
        Frames (with a face) over which the landmark model's offset from the lip edges is learned.
    no_face_conf : float
        Largest confidence of a frame in which the landmark model finds no face (the flow goes on).
    agree_conf : float
        Least confidence of a point on which the flow and the landmarks agree (:func:`agreed`).
    """

    blend_from: float = 0.04
    blend_to: float = 0.08
    conf_from: float = 0.08
    conf_to: float = 0.12
    min_width: float = 40.0
    widen_from: float | None = 60.0
    lost_points: int = 1
    lost_disagreement: float = 0.08
    lost_frames: int = 3
    lost_flow_conf: float = 0.3
    wide_every: int = 6
    offset_frames: int = 20
    no_face_conf: float = 0.5
    agree_conf: float = 0.5

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None and f.name == "widen_from":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ParameterError(f"AnchorSettings.{f.name} must be a number >= 0, got {v!r}")
            if f.type == "int" and (int(v) != v or v < 1):
                raise ParameterError(f"AnchorSettings.{f.name} must be a whole number >= 1, got {v!r}")
        if not self.blend_from < self.blend_to or not self.conf_from < self.conf_to:
            raise ParameterError("AnchorSettings: blend_from < blend_to and conf_from < conf_to are needed")


def _unit(width, settings):
    """The length (px) that disagreements are measured in, for a mouth ``width`` px wide."""
    unit = max(float(width), settings.min_width)
    if settings.widen_from is not None:
        unit *= max(1.0, float(width) / settings.widen_from)
    return unit


def disagreement(flow_points, anchor_points, settings, *, width=None):
    """Distance (6,) of each flow point from its anchor, in (floored, widened) mouth widths.

    ``width``: the mouth width (px); default the anchors' corner-to-corner distance.
    """
    a = np.asarray(anchor_points, np.float64)
    W = float(np.linalg.norm(a[1] - a[0])) if width is None else float(width)
    return np.linalg.norm(np.asarray(flow_points, np.float64) - a, axis=1) / _unit(W, settings)


def blend(flow_points, anchor_points, D, settings):
    """The output points (6, 2): the flow's where it agrees with the anchor, the anchor's where not."""
    f = np.asarray(flow_points, np.float64)
    w = np.clip((np.asarray(D) - settings.blend_from) / (settings.blend_to - settings.blend_from), 0.0, 1.0)
    return f + w[:, None] * (np.asarray(anchor_points, np.float64) - f)


def confidence(flow_conf, D, settings):
    """The flow's confidence (6,) times a ramp from 1 (``D <= conf_from``) to 0 (``D >= conf_to``)."""
    ramp = np.clip((settings.conf_to - np.asarray(D)) / (settings.conf_to - settings.conf_from), 0.0, 1.0)
    return np.asarray(flow_conf, np.float64) * ramp


def agreed(flow_conf, D, settings):
    """The flow's confidence (6,), raised to :attr:`~AnchorSettings.agree_conf` where it agrees with the anchor.

    Two independent estimates within ``blend_from`` mouth widths of each other: the flow's helpers
    may disagree among themselves (light changing, a blurred frame), but the point is where the
    landmark model, within its own spread, says it is.
    """
    return np.where(np.asarray(D) <= settings.blend_from, np.maximum(flow_conf, settings.agree_conf), flow_conf)


def is_lost(D, flow_conf, settings):
    """Whether this frame counts toward losing the track (see :class:`AnchorSettings`)."""
    return (int(np.sum(np.asarray(D) > settings.lost_disagreement)) >= settings.lost_points
            or float(np.median(flow_conf)) < settings.lost_flow_conf)


def offset_sample(points, landmarks, *, which=None):
    """``points - landmarks`` in the mouth's frame and in mouth widths (6, 2); NaN where ``which`` is False."""
    m = np.asarray(landmarks, np.float64)
    W, R = mouth_frame(m)
    o = ((np.asarray(points, np.float64) - m) @ R) / max(W, 1e-9)
    if which is not None:
        o[~np.asarray(which, bool)] = np.nan
    return o


def learn_offset(samples):
    """The landmark model's offset (6, 2): the median of the samples, 0 where a point has none."""
    S = np.asarray(samples, np.float64).reshape(-1, 6, 2)
    out = np.zeros((6, 2))
    for k in range(6):
        good = np.all(np.isfinite(S[:, k]), axis=1)
        if good.any():
            out[k] = np.median(S[good, k], axis=0)
    return out


def anchor_points(landmarks, offset):
    """The anchors (6, 2) px: the landmark points moved by the learned ``offset`` (in the mouth's frame)."""
    m = np.asarray(landmarks, np.float64)
    W, R = mouth_frame(m)
    return m + W * (np.asarray(offset, np.float64) @ R.T)
