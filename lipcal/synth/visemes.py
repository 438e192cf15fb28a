"""Visemes: the lip targets of Mandarin initials and finals, as data tables.

**Initials** fall into the 7 visual classes of the visual confusion tree
(Wang, Cai & Ai 2005; docs/model.md#confusion-tree) plus the zero initial:

=============== ================ =====================================================
class           initials         lips
=============== ================ =====================================================
bilabial        b p m            closed, pressed together (target beyond contact)
labiodental     f                lower lip raised to the upper incisors
alveolar        d t n l          free: follow the vowel, jaw partly raised
retroflex       zh ch sh r       slightly open, slightly protruded
alveolopalatal  j q x            nearly closed teeth, spread
dental          z c s            nearly closed teeth, slightly spread
velar           g k h            free: follow the vowel, jaw fairly open
zero            (y, w, none)     no consonant gesture: the final starts the syllable
=============== ================ =====================================================

docs/model.md#confusion-tree lists ``d t l``; ``n`` is an alveolar with the same (lip-free) visible
articulation and is put in that class.

**Finals** are described by four lip features in [0, 1]: *openness* (jaw and
lip opening), *rounding* (narrowing of the mouth corners), *spreading*
(corners pulled apart, teeth shown) and *protrusion* (lips pushed forward).
The features of the vowel qualities (:data:`VOWEL_FEATURES`) follow the usual
phonetic descriptions of Standard Chinese: /a/ open unrounded, /o/ and /u/
rounded and protruded (u more closed and more protruded), /ɤ/ (``e``) half-open
unrounded, /i/ close and spread, /y/ (``ü``) close, rounded and protruded but
less than /u/, the apical vowel of zhi/zi weakly spread, ``er`` half-open with
slight rounding (Lee & Zee 2003, "Standard Chinese (Beijing)", JIPA 33:109-112;
Duanmu 2007, "The Phonology of Standard Chinese", ch. 3; lip rounding of /y/
vs /u/ from Linker 1982's lip-shape measurements of rounded vowels, which
report more protrusion for /u/ than for front rounded vowels). The numbers are
a lipcal choice on that ordinal basis, not measurements.

A final is a sequence of medial, nucleus and coda (:data:`FINAL_PARTS`); its
feature vector is the weighted mean of its parts' vowel features with weights
:data:`PART_WEIGHTS` (nucleus 0.6, medial 0.2, coda 0.2), and a nasal coda
closes the jaw a little (openness x 0.85 for ``-n``, x 0.9 for ``-ng``). So
``ao`` is open and somewhat rounded, ``ia`` open and slightly spread, ``uo``
rounded and half-open.

**Region targets.** :func:`targets` turns features into a
:class:`RegionTargets`: the vertical targets of the upper and lower lip have a
*relative* part (the dynamics scales it by a per-region factor, so that the
mean consonant-vowel opening step equals the profile's ``s`` at the rate; see
:mod:`lipcal.synth.dynamics`) and an *absolute* part in mm (lip compression at
bilabial closure, the lower lip's contact with the teeth for ``f``: anatomical
positions that do not shrink with rate). Width and protrusion are in mm at the
reference rate (the dynamics scales them with the lower lip's amplitude):

* ``upper_rel = 0.55 openness + 0.25 spreading + 0.15 rounding``
  (the upper lip rises with the jaw less than the lower lip does; spreading
  and rounding both lift it a little, showing the upper teeth);
* ``lower_rel = openness + 0.1 spreading``;
* ``width_mm = 5 spreading - 10 rounding`` (mouth corners; rest width ~50 mm);
* ``protrusion_mm = 5 protrusion``.

Bilabial closure: the target is 0.75 mm *beyond* contact for each lip
(``upper_mm = lower_mm = -0.75``, 1.5 mm of compression in all). Lip closing
movements aim at a virtual target past contact (Löfqvist & Gracco 1997, JSLHR
40:877-893; Westbury & Hashi 1997), so that contact is reached early in the
closure even when the preceding vowel's gesture has not settled; the visible
lips stop at contact (:attr:`lipcal.synth.animation.Animation.aperture` >= 0).
The dynamics deepens the compression further where a fast rate would
otherwise leave a bilabial open (closure is always reached).

**Viseme ids** (:data:`VISEMES`) are a stable enumeration: 0 ``sil`` (rest,
pauses), 1-7 the consonant classes in the order of the table above, then the
finals in the order of :data:`FINAL_ORDER` (id = 8 + position). New finals
will only ever be appended.

Examples
--------
>>> initial_class("zh"), initial_class(""), initial_class("n")
('retroflex', 'zero', 'alveolar')
>>> f = final_features("u")
>>> (f.rounding, f.protrusion) > (final_features("a").rounding, final_features("a").protrusion)
True
>>> [round(float(x), 2) for x in final_vector("ao")]
[0.79, 0.25, 0.19, 0.25]
>>> VISEMES[viseme_id("bilabial")], VISEMES[viseme_id("final:a")]
('bilabial', 'final:a')
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = [
    "INITIAL_CLASSES",
    "VOWEL_FEATURES",
    "FINAL_PARTS",
    "FINAL_ORDER",
    "PART_WEIGHTS",
    "FEATURES",
    "VISEMES",
    "LipFeatures",
    "RegionTargets",
    "initial_class",
    "final_features",
    "final_vector",
    "viseme_id",
    "viseme_name",
    "final_viseme",
    "initial_viseme",
    "consonant_features",
    "targets",
    "REST",
    "BILABIAL_COMPRESSION_MM",
    "LABIODENTAL_LOWER_MM",
    "LABIODENTAL_UPPER_REL",
]

INITIAL_CLASSES = {
    "bilabial": ("b", "p", "m"),
    "labiodental": ("f",),
    "alveolar": ("d", "t", "n", "l"),
    "retroflex": ("zh", "ch", "sh", "r"),
    "alveolopalatal": ("j", "q", "x"),
    "dental": ("z", "c", "s"),
    "velar": ("g", "k", "h"),
    "zero": ("",),
}
"""Visual class of each initial (ordered; the order fixes viseme ids 1-7)."""

_CLASS_OF = {ini: cls for cls, inis in INITIAL_CLASSES.items() for ini in inis}

FEATURES = ("openness", "rounding", "spreading", "protrusion")
"""Names of the lip-feature vector's components, in order."""

VOWEL_FEATURES = {
    # quality: (openness, rounding, spreading, protrusion)
    "a": (1.00, 0.00, 0.25, 0.00),
    "o": (0.55, 0.80, 0.00, 0.65),
    "e": (0.50, 0.00, 0.30, 0.00),   # /ɤ/
    "ê": (0.50, 0.00, 0.45, 0.00),   # /ɛ/ of ie, ve, ê
    "i": (0.15, 0.00, 1.00, 0.00),
    "-i": (0.20, 0.00, 0.40, 0.00),  # apical vowel of zi ci si zhi chi shi ri
    "u": (0.15, 1.00, 0.00, 1.00),
    "v": (0.15, 0.85, 0.00, 0.75),   # ü /y/
    "er": (0.45, 0.20, 0.10, 0.10),
    "m": (0.00, 0.00, 0.00, 0.00),   # syllabic nasals: lips closed (m) or neutral
    "n": (0.15, 0.00, 0.10, 0.00),
    "ng": (0.20, 0.00, 0.00, 0.00),
}
"""Lip features of the vowel qualities (and syllabic nasals), see the module docstring."""

FINAL_PARTS = {
    # final: (medial, nucleus, coda); "" = none; coda "n"/"ng" only lowers openness
    "a": ("", "a", ""), "o": ("", "o", ""), "e": ("", "e", ""), "ê": ("", "ê", ""),
    "er": ("", "er", ""), "ai": ("", "a", "i"), "ei": ("", "ê", "i"), "ao": ("", "a", "u"),
    "ou": ("", "o", "u"), "an": ("", "a", "n"), "en": ("", "e", "n"), "ang": ("", "a", "ng"),
    "eng": ("", "e", "ng"), "ong": ("", "u", "ng"), "i": ("", "i", ""), "-i": ("", "-i", ""),
    "ia": ("i", "a", ""), "ie": ("i", "ê", ""), "iao": ("i", "a", "u"), "iou": ("i", "o", "u"),
    "ian": ("i", "ê", "n"), "in": ("", "i", "n"), "iang": ("i", "a", "ng"), "ing": ("", "i", "ng"),
    "iong": ("v", "u", "ng"), "io": ("i", "o", ""), "u": ("", "u", ""), "ua": ("u", "a", ""),
    "uo": ("u", "o", ""), "uai": ("u", "a", "i"), "uei": ("u", "ê", "i"), "uan": ("u", "a", "n"),
    "uen": ("u", "e", "n"), "uang": ("u", "a", "ng"), "ueng": ("u", "e", "ng"), "v": ("", "v", ""),
    "ve": ("v", "ê", ""), "van": ("v", "ê", "n"), "vn": ("", "v", "n"),
    "m": ("", "m", ""), "n": ("", "n", ""), "ng": ("", "ng", ""),
}
"""Phonological parts of each final (pypinyin strict spelling; ``-i`` is the apical i)."""

FINAL_ORDER = tuple(FINAL_PARTS)
"""Finals in viseme-id order (id = 8 + index). Append only."""

PART_WEIGHTS = {"medial": 0.2, "nucleus": 0.6, "coda": 0.2}
"""Weights of a final's parts in its feature vector (renormalised over the parts present)."""

_NASAL_OPENNESS = {"n": 0.85, "ng": 0.9}

VISEMES = ("sil", *[c for c in INITIAL_CLASSES if c != "zero"], *[f"final:{f}" for f in FINAL_ORDER])
"""Viseme names by id: 0 sil, 1-7 consonant classes, 8.. finals."""

_VISEME_ID = {name: i for i, name in enumerate(VISEMES)}


@dataclass(frozen=True)
class LipFeatures:
    """Lip features of a final (or a consonant), each in [0, 1]."""

    openness: float
    rounding: float
    spreading: float
    protrusion: float

    def vector(self):
        """``[openness, rounding, spreading, protrusion]`` as an ndarray."""
        return np.array([self.openness, self.rounding, self.spreading, self.protrusion])


@dataclass(frozen=True)
class RegionTargets:
    """Targets of the four lip regions for one segment.

    Vertical target of a lip (mm) = ``scale * <lip>_rel + <lip>_mm`` with the
    dynamics' per-region scale; width and protrusion in mm at the reference rate.
    """

    upper_rel: float
    lower_rel: float
    upper_mm: float
    lower_mm: float
    width_mm: float
    protrusion_mm: float


REST = RegionTargets(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
"""The rest shape (lips lightly closed): all targets 0."""


# ------------------------------------------------------------------ lookup
def initial_class(initial):
    """Visual class of an initial (``""`` is the zero initial).

    Raises
    ------
    ParameterError
        Not a Mandarin initial.
    """
    try:
        return _CLASS_OF[initial]
    except (KeyError, TypeError):
        raise ParameterError(f"{initial!r} is not a Mandarin initial; use one of "
                             f"{' '.join(sorted(k for k in _CLASS_OF if k))} or '' (zero initial)") from None


def _final_key(final, initial=None):
    if final == "i" and initial is not None and _CLASS_OF.get(initial) in ("retroflex", "dental"):
        return "-i"
    if final not in FINAL_PARTS:
        raise ParameterError(f"{final!r} is not a Mandarin final (pypinyin strict spelling, v for ü); "
                             f"use one of {' '.join(FINAL_ORDER)}")
    return final


def final_features(final, initial=None):
    """Lip features of a final.

    Parameters
    ----------
    final : str
        pypinyin strict spelling (``v`` for ü, ``iou``, ``uei``, ``uen``), or ``-i``.
    initial : str, optional
        When given, ``i`` after z c s zh ch sh r is read as the apical vowel ``-i``.

    Returns
    -------
    LipFeatures

    Examples
    --------
    >>> final_features("i").spreading > final_features("i", initial="sh").spreading
    True
    """
    key = _final_key(final, initial)
    medial, nucleus, coda = FINAL_PARTS[key]
    parts = [(PART_WEIGHTS["nucleus"], VOWEL_FEATURES[nucleus])]
    if medial:
        parts.append((PART_WEIGHTS["medial"], VOWEL_FEATURES[medial]))
    if coda in ("i", "u"):
        parts.append((PART_WEIGHTS["coda"], VOWEL_FEATURES[coda]))
    w = np.array([p[0] for p in parts])
    f = np.array([p[1] for p in parts])
    vec = (w[:, None] * f).sum(axis=0) / w.sum()
    if coda in _NASAL_OPENNESS:
        vec[0] *= _NASAL_OPENNESS[coda]
    return LipFeatures(*(float(x) for x in vec))


def final_vector(final, initial=None):
    """The lip-feature vector ``[openness, rounding, spreading, protrusion]`` of a final.

    For viseme distances (e.g. Euclidean distance between two finals' vectors).
    """
    return final_features(final, initial).vector()


def viseme_id(name):
    """Id of a viseme name (``"sil"``, a consonant class, or ``"final:<final>"``)."""
    try:
        return _VISEME_ID[name]
    except KeyError:
        raise ParameterError(f"unknown viseme {name!r}; see lipcal.synth.visemes.VISEMES") from None


def viseme_name(vid):
    """Name of a viseme id."""
    if not isinstance(vid, (int, np.integer)) or not 0 <= vid < len(VISEMES):
        raise ParameterError(f"viseme id must be an integer in [0, {len(VISEMES) - 1}], got {vid!r}")
    return VISEMES[int(vid)]


def final_viseme(final, initial=None):
    """Viseme id of a final (``i`` after z c s zh ch sh r is ``final:-i``)."""
    return _VISEME_ID[f"final:{_final_key(final, initial)}"]


def initial_viseme(initial):
    """Viseme id of an initial's class (the zero initial has none: ParameterError)."""
    cls = initial_class(initial)
    if cls == "zero":
        raise ParameterError("the zero initial has no consonant viseme; the final starts the syllable")
    return _VISEME_ID[cls]


# ----------------------------------------------------------------- targets
_CONSONANT_FEATURES = {
    # class: (openness, rounding, spreading, protrusion, weight of own openness vs the vowel's)
    "alveolar": (0.30, 0.00, 0.15, 0.00, 0.5),
    "retroflex": (0.25, 0.30, 0.00, 0.35, 0.7),
    "alveolopalatal": (0.15, 0.00, 0.55, 0.00, 0.8),
    "dental": (0.12, 0.00, 0.40, 0.00, 0.8),
    "velar": (0.40, 0.00, 0.05, 0.00, 0.4),
}


def consonant_features(cls):
    """Lip features and openness weight of a lingual consonant class.

    Returns ``(LipFeatures, own_weight)``: the consonant's vertical target is
    ``own_weight`` times its own openness plus the rest times the following
    vowel's (lingual consonants leave the lips to the vowel,
    :mod:`lipcal.synth.coarticulation`). Bilabial and labiodental targets are
    fixed (see :func:`targets`).
    """
    if cls not in _CONSONANT_FEATURES:
        raise ParameterError(f"{cls!r} is not a lingual consonant class; use one of "
                             f"{', '.join(_CONSONANT_FEATURES)}")
    *feat, w = _CONSONANT_FEATURES[cls]
    return LipFeatures(*feat), w


BILABIAL_COMPRESSION_MM = 0.75
"""Target beyond contact for each lip at bilabial closure (mm)."""

LABIODENTAL_LOWER_MM = -1.0
"""Lower lip target for f: raised 1 mm above rest, against the upper incisors."""

LABIODENTAL_UPPER_REL = 0.2
"""Upper lip for f: slightly raised (relative units), showing the incisors' edge."""


def targets(features):
    """Region targets of lip features (the module docstring gives the formulas).

    Examples
    --------
    >>> t = targets(final_features("a"))
    >>> round(t.lower_rel, 3), round(t.width_mm, 2), t.protrusion_mm
    (1.025, 1.25, 0.0)
    """
    f = features
    return RegionTargets(
        upper_rel=0.55 * f.openness + 0.25 * f.spreading + 0.15 * f.rounding,
        lower_rel=f.openness + 0.1 * f.spreading,
        upper_mm=0.0,
        lower_mm=0.0,
        width_mm=5.0 * f.spreading - 10.0 * f.rounding,
        protrusion_mm=5.0 * f.protrusion,
    )
