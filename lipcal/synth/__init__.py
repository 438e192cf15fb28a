"""The bundled synthesizer: Mandarin text + speech rate + speaker profile -> lip animation.

The stages read as a pipeline: :mod:`~lipcal.synth.text` (characters or pinyin
to syllables), :mod:`~lipcal.synth.visemes` (lip targets of initials and
finals), :mod:`~lipcal.synth.timing` (when each syllable is spoken),
:mod:`~lipcal.synth.coarticulation` (context-dependent targets),
:mod:`~lipcal.synth.dynamics` (the profile's second-order lip dynamics, giving
an :class:`~lipcal.synth.animation.Animation`) and
:mod:`~lipcal.synth.export` (curves for other tools: ARKit blendshapes in
:mod:`~lipcal.synth.arkit`, Rhubarb mouth cues in :mod:`~lipcal.synth.rhubarb`). Importing this package is
light: no video or plotting library is imported until a function needs it.

Examples
--------
>>> from lipcal.synth import animate
>>> anim = animate("中国科大", rate=190)
>>> len(anim.syllables), anim.fps
(4, 30.0)
"""

from .animation import Animation, GestureTruth, RegionTruth, SyllableTiming
from .dynamics import animate

__all__ = ["animate", "render_video", "render_frames", "Animation", "GestureTruth", "RegionTruth",
           "SyllableTiming"]


def __getattr__(name):
    # The renderer (OpenCV, scikit-image, PyAV) is imported only when asked for.
    if name in ("render_video", "render_frames", "RenderResult"):
        from . import render

        return getattr(render, name)
    raise AttributeError(f"module 'lipcal.synth' has no attribute {name!r}")
