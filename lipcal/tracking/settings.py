"""The tunables of the improved optical flow (:class:`~lipcal.tracking.flow.LipFlow`), in one frozen object.

Lengths given "in mouth widths" scale with the corner-to-corner distance of the
start frame, so one setting serves a 16 px and a 160 px mouth. Each default was
chosen by measurement on the sample videos, renderings of them and the real
carphone clip; the studies are in docs/design/lip-point-refinements.md and
docs/design/dis-settings.md.

Examples
--------
>>> from lipcal.tracking.settings import LipFlowSettings
>>> s = LipFlowSettings(corner_gate=0.12)
>>> s.corner_gate, s.dense_fallback
(0.12, True)
>>> LipFlowSettings(fb_max=-1)
Traceback (most recent call last):
...
lipcal.errors.ParameterError: LipFlowSettings.fb_max must be > 0, got -1
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import ParameterError

__all__ = ["LipFlowSettings"]

_MIDLINES = ("head", "fraction")


@dataclass(frozen=True)
class LipFlowSettings:
    """How :class:`~lipcal.tracking.flow.LipFlow` follows the lips; every field has a measured default.

    Parameters
    ----------
    win : int or None
        LK window (px); None: an eighth of the mouth width, odd, in [9, 21].
    levels : int
        LK pyramid levels.
    fb_max : float
        Forward-backward threshold (px): a helper point that does not come back to within
        this is rejected.
    drift_correction : bool
        Register the helpers to the reference frame every frame, so errors do not accumulate.
    reregister_conf : float
        A re-registration at least this confident replaces the chained estimate even where it
        lands far from it (the chain had drifted); above 1, never.
    head_compensation : bool
        Track rigid skin points (nose, upper cheeks) and remove the head's similarity transform.
    skin_levels : int
        Pyramid levels of the skin points' LK.
    dense : bool
        Predict each frame's lip motion with DIS dense flow on the mouth's crop, refined by LK;
        False: LK alone, faster, but it loses lips that move tens of px per frame.
    dense_fallback : bool
        Run the dense step only in frames where LK from the motion model's prediction fails
        (a point whose helpers' confidence is under ``fallback_conf``); False: every frame.
    fallback_conf : float
        Helper confidence under which LK from the prediction counts as failed.
    fallback_levels : int
        Pyramid levels of the LK that refines the dense prediction.
    fallback_min_crop : int
        Crop area (px) under which DIS costs what the first LK pass does: the dense step then
        runs every frame.
    dense_margin : float
        Margin of the dense step's crop around the mouth (mouth widths).
    dense_finest_scale : int or None
        DIS's finest pyramid level; None: OpenCV's for the crop size.
    dense_conf : float
        Confidence of a point placed by the dense step alone.
    corner_refine : bool
        Re-locate each corner every frame by matching the reference frame's intensity profiles
        along and across the corner line: a corner is where the lip contours meet, not a point
        of tissue the flow could follow.
    corner_radius : float
        Half-length of the corner profiles (mouth widths).
    corner_gate, corner_perp_gate : float
        Largest move of a corner per frame along and across the corner line (mouth widths).
    corner_inside : float
        Share of the profile along the line that lies inside the mouth (the lips inside stretch
        as the mouth spreads, the skin outside much less).
    corner_inside_min : float
        Least length of that inside part (px), for small mouths.
    corner_step : float
        Sampling step of the profiles (px).
    corner_min_ncc : float
        Least normalised cross-correlation of an accepted profile match.
    corner_feedback : bool
        Whether re-located corners also feed the next frame's flow; off, a wrong match stays in
        its frame.
    corner_row_min_width : float
        Corner helpers in a row along the corner line only on mouths at least this wide (px);
        narrower mouths get a square of helpers.
    outer_refine : bool
        Re-locate the two outer points every frame by matching the reference profile across the
        corner line through each (skin to vermilion border; output only, like the corners).
    outer_radius : float
        Half-length outward of the outer points' profiles (mouth widths).
    outer_inside : float
        Share of that half-length taken inward, onto the lip.
    outer_gate : float
        Largest move of an outer point per frame (mouth widths).
    outer_refine_min_width : float
        Outer points are re-located only on mouths at least this wide (px).
    edge_refine : bool
        Snap the inner points to the seam of closed lips on the mouth's middle column
        (:func:`~lipcal.tracking.flow.refine_inner_edges`).
    edge_refine_open : bool
        Snap them to open lips' edges too (ambiguous between the lip's dark inner line, the
        teeth and the dark gap).
    edge_radius : float
        Search radius of the edge snap (mouth widths); wider, it takes the teeth's edges.
    edge_gate : float
        Largest move of an inner point to an open edge (mouth widths, at least 1.5 px).
    seam_snap_gate : float or None
        Largest move of the inner points to a seam found in the search (mouth widths, at least
        1.5 px): a seam is one dark line with no teeth to mistake for it; None: as ``edge_gate``.
    seam_gap : float or None
        Where the outer points are no further apart than at rest plus this (mouth widths), the
        lips are taken as closed and a seam next to one inner point takes both; None: off.
    midline : {"head", "fraction"}
        Where the four middle points sit along the corner line: where the head's motion takes
        their reference place (``"head"``), or at their rest fraction of the corner line.
    midline_head_conf : float
        Least share of skin points in the head estimate for ``midline="head"`` to apply.
    """

    win: int | None = None
    levels: int = 3
    fb_max: float = 0.7
    drift_correction: bool = True
    reregister_conf: float = 0.8
    head_compensation: bool = True
    skin_levels: int = 2
    dense: bool = True
    dense_fallback: bool = True
    fallback_conf: float = 0.5
    fallback_levels: int = 2
    fallback_min_crop: int = 2500
    dense_margin: float = 0.3
    dense_finest_scale: int | None = None
    dense_conf: float = 0.5
    corner_refine: bool = True
    corner_radius: float = 0.08
    corner_gate: float = 0.1
    corner_perp_gate: float = 0.02
    corner_inside: float = 0.25
    corner_inside_min: float = 3.0
    corner_step: float = 0.25
    corner_min_ncc: float = 0.8
    corner_feedback: bool = False
    corner_row_min_width: float = 40.0
    outer_refine: bool = True
    outer_radius: float = 0.08
    outer_inside: float = 0.5
    outer_gate: float = 0.03
    outer_refine_min_width: float = 40.0
    edge_refine: bool = True
    edge_refine_open: bool = False
    edge_radius: float = 0.025
    edge_gate: float = 0.011
    seam_snap_gate: float | None = 0.02
    seam_gap: float | None = None
    midline: str = "head"
    midline_head_conf: float = 0.8

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            where = f"LipFlowSettings.{f.name}"
            if f.type == "bool":
                if not isinstance(value, bool):
                    raise ParameterError(f"{where} must be True or False, got {value!r}")
                continue
            if f.name == "midline":
                if value not in _MIDLINES:
                    raise ParameterError(f"{where} must be one of {', '.join(_MIDLINES)}, got {value!r}")
                continue
            if value is None and "None" in f.type:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
                raise ParameterError(f"{where} must be a number, got {value!r}")
            if f.type.startswith("int") and int(value) != value:
                raise ParameterError(f"{where} must be a whole number, got {value!r}")
            if f.name == "corner_inside" or f.name.endswith("_inside"):
                ok = 0 <= value <= 1
                bound = "in [0, 1]"
            elif f.name in ("fallback_conf", "dense_conf", "reregister_conf", "corner_min_ncc",
                            "midline_head_conf"):
                ok = value >= 0
                bound = ">= 0"
            else:
                ok = value > 0
                bound = "> 0"
            if not ok:
                raise ParameterError(f"{where} must be {bound}, got {value!r}")

    def replace(self, **changes):
        """A copy with ``changes`` (field names as keywords), checked like a new one."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ParameterError(f"LipFlowSettings has no field {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)
