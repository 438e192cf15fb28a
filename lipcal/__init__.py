"""lipcal: speech-rate-dependent lip dynamics, calibrated from video, for Mandarin lip animation.

The package reads as the pipeline: video in -> lips found -> points tracked
(:mod:`lipcal.tracking`) -> speech rate (:mod:`lipcal.rate`) -> gestures measured
(:mod:`lipcal.gestures`) -> model identified (:mod:`lipcal.identify`,
:mod:`lipcal.infer`, the equations in :mod:`lipcal.model`) -> profile out
(:mod:`lipcal.profile`, :mod:`lipcal.fit`) -> synthesizer (:mod:`lipcal.synth`)
-> evaluation (:mod:`lipcal.evaluate`).

The names a notebook needs resolve from ``import lipcal``, which stays light: each
is imported on first use, so ``import lipcal`` loads no video, plotting or torch code.

Examples
--------
>>> import lipcal
>>> lipcal.__version__
'0.1.0'
>>> lipcal.default_profile().strategy.label
'keep_velocity'
>>> anim = lipcal.animate("中国科大", rate=190)
>>> anim.t.size
62
"""

from . import _compat
from ._version import __version__
from .errors import LipcalError

_compat.install()

_API = {
    # video in, points tracked
    "track_video": "lipcal.tracking.track",
    "Tracks": "lipcal.tracking.track",
    "write_overlay": "lipcal.tracking.track",
    "LipFlow": "lipcal.tracking.flow",
    "LipFlowSettings": "lipcal.tracking.settings",
    "find_lips": "lipcal.tracking.face",
    # speech rate
    "measure_rate": "lipcal.rate",
    "combine_with_lips": "lipcal.witness",
    # gestures and the model
    "pixel_scale": "lipcal.scale",
    "fit_lips": "lipcal.gestures",
    "LipDynamicsIdentifier": "lipcal.identify",
    # the whole fit
    "fit_videos": "lipcal.fit",
    "fit_trajectories": "lipcal.fit",
    "fit_observations": "lipcal.fit",
    "FitResult": "lipcal.fit",
    "fit_corpus": "lipcal.corpus",
    # profiles and reports
    "Profile": "lipcal.profile",
    "load_profile": "lipcal.profile",
    "save_profile": "lipcal.profile",
    "default_profile": "lipcal.profile",
    "write_report": "lipcal.report",
    "redraw_report": "lipcal.report",
    "FitRecord": "lipcal.results",
    "write_results": "lipcal.results",
    "read_results": "lipcal.results",
    # synthesizer
    "animate": "lipcal.synth.dynamics",
    "render_video": "lipcal.synth.render",
    # evaluation
    "make_study": "lipcal.evaluate.study",
    "score_responses": "lipcal.evaluate.score",
}

__all__ = ["__version__", "LipcalError", *_API]


def __getattr__(name):
    """Import a name of the top-level API on first use (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'lipcal' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
