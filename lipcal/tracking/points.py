"""The six lip points lipcal tracks, and where they are in the landmark layouts other tools use.

=============  ==================================================  ==============  ==========
name           where                                               MediaPipe mesh  68-point
=============  ==================================================  ==============  ==========
left_corner    the mouth corner on the image's left (cheilion)     61              48
right_corner   the mouth corner on the image's right               291             54
upper_outer    upper lip's outer edge (vermilion border) mid-line  0               51
upper_inner    upper lip's inner edge on the mid-line              13              62
lower_inner    lower lip's inner edge on the mid-line              14              66
lower_outer    lower lip's outer edge on the mid-line              17              57
=============  ==================================================  ==============  ==========

The 68-point layout is iBUG 300-W's (dlib's shape predictor, OpenFace 2.0's
``x_48 ... y_67`` columns, numbered from 0). The image's left corner is the
speaker's right one.

Examples
--------
>>> from lipcal.tracking.points import POINT_NAMES, MEDIAPIPE_INDEX, IBUG68_INDEX
>>> [(n, MEDIAPIPE_INDEX[n], IBUG68_INDEX[n]) for n in POINT_NAMES[:2]]
[('left_corner', 61, 48), ('right_corner', 291, 54)]
"""

from __future__ import annotations

__all__ = ["POINT_NAMES", "MEDIAPIPE_INDEX", "IBUG68_INDEX"]

POINT_NAMES = ("left_corner", "right_corner", "upper_outer", "upper_inner", "lower_inner", "lower_outer")
"""The six points, in the order of every (6, 2) array of lip points in lipcal."""

MEDIAPIPE_INDEX = {"left_corner": 61, "right_corner": 291, "upper_outer": 0, "upper_inner": 13,
                   "lower_inner": 14, "lower_outer": 17}
"""MediaPipe Face Mesh landmark of each point (468-point canonical mesh)."""

IBUG68_INDEX = {"left_corner": 48, "right_corner": 54, "upper_outer": 51, "upper_inner": 62,
                "lower_inner": 66, "lower_outer": 57}
"""iBUG 300-W 68-point landmark of each point (0-based, as dlib and OpenFace number them)."""
