"""lipcal: speech-rate-dependent lip dynamics, calibrated from video, for Mandarin lip animation.

The package reads as the pipeline: video in -> lips found -> points tracked ->
gestures measured -> model identified -> profile out -> synthesizer ->
evaluation. ``import lipcal`` is light: it imports no video, plotting or torch
code; import the module you need (``lipcal.viscoelastic``, ``lipcal.profile``...).

Examples
--------
>>> import lipcal
>>> lipcal.__version__
'0.1.0'
"""

from ._version import __version__

__all__ = ["__version__"]
