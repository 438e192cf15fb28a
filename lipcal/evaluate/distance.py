"""Visual distances of Mandarin syllables: the weights of the VCMRT.

The paper weighs each VCMRT item by how different its two syllables look:
identical visemes weigh 0 (the item is dropped), large differences weigh more.
It measures initials on the visual confusion tree (:mod:`lipcal.evaluate.tree`)
and leaves the finals open. Here a syllable's distance is the sum of

* the **initial distance**: the tree height of the two initials' lowest common
  ancestor (0 in the same class);
* the **final distance**, defined here: the Euclidean distance of the two
  finals' lip-feature vectors (openness, rounding, spreading, protrusion, each in
  [0, 1]) from the synthesizer's viseme table
  (:func:`lipcal.synth.visemes.final_vector`: a final is the weighted mean of its
  medial, nucleus and coda, a nasal coda closing the jaw a little), scaled so that
  *a* vs *u* (the most different plain vowels) equals the tree's root height.
  Initials and finals are thus on one scale: the most different finals count as
  much as the most different initials, and the weights use the same lip shapes
  that the animations show.

The apical vowel of ``zi ci si zhi chi shi ri`` (pypinyin spells it ``i``) is
the synthesizer's ``-i``, less spread than ``i``.

An item's weight is the sum over its syllables of the two distances
(:func:`item_weight`).

Examples
--------
>>> round(syllable_distance("ban", "dan"), 3)     # b p m vs d t l: root
4.0
>>> syllable_distance("zai", "zhai")               # z c s vs zh ch sh r
2.0
>>> syllable_distance("ba", "pa")                  # one viseme
0.0
>>> round(final_distance("a", "u"), 3)
4.0
>>> round(item_weight("zai dai", "zhai gai"), 3)   # 2 + 1
3.0
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import LipcalError, ParameterError
from .tree import default_tree

__all__ = ["final_features", "split_syllable", "split_item",
           "initial_distance", "final_distance", "syllable_distance", "item_weight"]

_ALIASES = {"iu": "iou", "ui": "uei", "un": "uen", "ü": "v", "üe": "ve", "üan": "van", "ün": "vn"}
_APICAL_INITIALS = frozenset({"z", "c", "s", "zh", "ch", "sh", "r"})
_SYLLABLE = re.compile(r"^[a-zü]+[1-5]?$")


def final_features(final):
    """The lip-feature vector of a final: ``[openness, rounding, spreading, protrusion]``.

    ``final`` is pypinyin's strict spelling (``v`` for ü) or ``-i`` (the apical
    vowel); the table is the synthesizer's (:func:`lipcal.synth.visemes.final_vector`).

    Examples
    --------
    >>> bool(final_features("i")[2] > final_features("-i")[2])      # i is more spread
    True
    """
    from ..synth.visemes import final_vector

    key = _ALIASES.get(final, final)
    if key in ("", "m", "n", "ng"):
        raise ParameterError(f"final {final!r} is not a vowel final; the VCMRT compares syllables with vowels")
    return np.asarray(final_vector(key), dtype=float)


def _a_u():
    return float(np.linalg.norm(final_features("a") - final_features("u")))


def split_syllable(syllable):
    """``(initial, final)`` of one pinyin syllable (tone digit optional; ``-i`` for the apical vowel).

    Examples
    --------
    >>> split_syllable("zhang1"), split_syllable("zi"), split_syllable("yuan")
    (('zh', 'ang'), ('z', '-i'), ('', 'van'))
    """
    from pypinyin.contrib.tone_convert import to_finals, to_initials

    s = str(syllable).strip().lower().replace("u:", "ü")
    if not _SYLLABLE.match(s):
        raise ParameterError(f"{syllable!r} is not a pinyin syllable (letters, optional tone digit 1-5)")
    s = s.rstrip("12345")
    initial = to_initials(s, strict=True)
    final = to_finals(s, strict=True).replace("ü", "v")
    final = _ALIASES.get(final, final)
    if final == "i" and initial in _APICAL_INITIALS:
        final = "-i"
    try:
        final_features(final)
    except LipcalError:
        raise ParameterError(f"{syllable!r} is not a Mandarin syllable lipcal knows (initial {initial!r}, "
                             f"final {final!r})") from None
    return initial, final


def split_item(text):
    """The syllables of an item's pinyin (space-separated), validated."""
    sylls = str(text).split()
    if not sylls:
        raise ParameterError("an item needs at least one pinyin syllable")
    for s in sylls:
        split_syllable(s)
    return sylls


def initial_distance(a, b, *, tree=None):
    """Distance of two initials on the confusion tree (default tree if ``tree`` is None)."""
    return (tree or default_tree()).distance(a, b)


def final_distance(a, b, *, tree=None):
    """Lip-feature distance of two finals, scaled so that a vs u equals the tree's root height."""
    height = (tree or default_tree()).root_height
    d = np.linalg.norm(final_features(a) - final_features(b))
    return float(height * d / _a_u())


def syllable_distance(a, b, *, tree=None):
    """Visual distance of two pinyin syllables: initial distance + final distance."""
    tree = tree or default_tree()
    ia, fa = split_syllable(a)
    ib, fb = split_syllable(b)
    return tree.distance(ia, ib) + final_distance(fa, fb, tree=tree)


def item_weight(target, foil, *, tree=None):
    """VCMRT weight of an item: the sum over syllables of :func:`syllable_distance`.

    Parameters
    ----------
    target, foil : str
        Pinyin, space-separated per syllable, with the same number of syllables.
    """
    ts, fs = split_item(target), split_item(foil)
    if len(ts) != len(fs):
        raise ParameterError(f"target {target!r} and foil {foil!r} have different numbers of syllables")
    tree = tree or default_tree()
    return float(sum(syllable_distance(a, b, tree=tree) for a, b in zip(ts, fs)))
