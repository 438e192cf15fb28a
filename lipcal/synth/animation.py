"""The result of the synthesizer's dynamics: per-frame lip region curves with their truth.

:class:`Animation` is the contract between the synthesizer's stages: the
front end (text, visemes, timing, coarticulation, dynamics) produces it; the
muscle model, the renderer and the exporters consume it. Sample videos record it
as ground truth.

Sign conventions (all in mm, from the rest shape: lips lightly closed):

* ``upper_lip``: vertical displacement of the upper lip's midpoint, positive up
  (opening);
* ``lower_lip``: vertical displacement of the lower lip's midpoint, positive down
  (opening);
* ``width``: change of the corner-to-corner mouth width, positive wider;
* ``protrusion``: forward movement of the lips, positive forward.

``upper_lip`` and ``lower_lip`` are the visible displacements: where the
dynamics would press the lips into each other (bilabial closure) they meet, so
``upper_lip + lower_lip >= 0`` always; ``upper_raw`` and ``lower_raw`` keep the
unclamped state of the second-order dynamics.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SyllableTiming", "GestureTruth", "RegionTruth", "Animation"]


@dataclass(frozen=True)
class SyllableTiming:
    """When one syllable is spoken.

    Attributes
    ----------
    index : int
        Position in the utterance (pauses not counted).
    text : str
        The character (or the pinyin when the input was pinyin).
    pinyin : str
        Pinyin with tone digit, e.g. ``"zhong1"``.
    initial, final : str
        pypinyin's initial (``""`` for none) and final.
    start, initial_end, end : float
        Onset, end of the initial (= onset of the final), end (s).
    """

    index: int
    text: str
    pinyin: str
    initial: str
    final: str
    start: float
    initial_end: float
    end: float


@dataclass(frozen=True)
class GestureTruth:
    """One target change of one region: a step of the second-order dynamics.

    Attributes
    ----------
    region : str
        ``upper_lip``, ``lower_lip``, ``width`` or ``protrusion``.
    onset : float
        Time the target changes (s).
    start_target, target : float
        Target before and after the change (mm).
    kind : str
        ``opening`` (target moves away from closure) or ``closing``.
    syllable : int
        Index of the syllable whose segment begins at ``onset`` (-1 for a pause).
    """

    region: str
    onset: float
    start_target: float
    target: float
    kind: str
    syllable: int

    @property
    def step(self):
        """Size of the target change, mm (positive)."""
        return abs(self.target - self.start_target)


@dataclass(frozen=True)
class RegionTruth:
    """The dynamics a region was driven with at the animation's rate.

    ``s`` and ``v`` are the model's gesture displacement and mean speed at this
    rate (:meth:`lipcal.profile.Profile.kinematics`), ``wn`` and ``xi`` the
    second-order system's natural frequency and damping ratio, ``force_per_mass``
    ``F(R)/m`` (mm/s^2).
    """

    xi: float
    wn: float
    s: float
    v: float
    force_per_mass: float


@dataclass(frozen=True)
class Animation:
    """Per-frame lip curves of one synthesized utterance.

    Attributes
    ----------
    fps : float
        Frames per second.
    t : ndarray, shape (n,)
        Frame times (s), ``t[i] = i / fps``.
    upper_lip, lower_lip, width, protrusion : ndarray, shape (n,)
        Visible region displacements (mm), see the module's sign conventions.
    upper_raw, lower_raw : ndarray, shape (n,)
        Unclamped vertical displacements of the dynamics (mm).
    viseme : ndarray of int, shape (n,)
        Viseme id shown at each frame (see :mod:`lipcal.synth.visemes`).
    rate : float
        Target speech rate (syllables/min).
    text : str
        The input text.
    syllables : tuple of SyllableTiming
    gestures : tuple of GestureTruth
    regions : dict of str to RegionTruth
        The dynamics of each driven region.
    """

    fps: float
    t: np.ndarray
    upper_lip: np.ndarray
    lower_lip: np.ndarray
    width: np.ndarray
    protrusion: np.ndarray
    upper_raw: np.ndarray
    lower_raw: np.ndarray
    viseme: np.ndarray
    rate: float
    text: str
    syllables: tuple = ()
    gestures: tuple = ()
    regions: dict = field(default_factory=dict)

    @property
    def n_frames(self):
        return int(self.t.size)

    @property
    def duration(self):
        """Duration (s): ``n_frames / fps``."""
        return self.n_frames / self.fps

    @property
    def aperture(self):
        """Vertical lip opening (mm): ``upper_lip + lower_lip`` (0 when the lips touch)."""
        return self.upper_lip + self.lower_lip
