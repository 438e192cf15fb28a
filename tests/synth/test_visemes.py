"""Viseme tables: initial classes, lip features of finals, region targets, the id enumeration."""

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.synth import visemes as vz
from lipcal.synth.text import _split, _valid_syllables


def test_initial_classes_are_model_md_tree_plus_n_and_zero():
    groups = {"d t l": "alveolar", "b p m": "bilabial", "f": "labiodental", "zh ch sh r": "retroflex",
              "j q x": "alveolopalatal", "z c s": "dental", "g k h": "velar"}
    for inis, cls in groups.items():
        assert {vz.initial_class(i) for i in inis.split()} == {cls}
    assert vz.initial_class("n") == "alveolar"
    assert vz.initial_class("") == "zero"
    with pytest.raises(ParameterError):
        vz.initial_class("y")      # y/w are not initials in the strict analysis


def test_every_syllable_pypinyin_knows_has_a_viseme():
    for syl in sorted(_valid_syllables()):
        initial, final = _split(syl)
        vz.initial_class(initial)
        vec = vz.final_vector(final, initial)
        assert vec.shape == (4,) and np.all((vec >= 0) & (vec <= 1)), syl
        assert vz.viseme_name(vz.final_viseme(final, initial)).startswith("final:")


def test_lip_features_order_the_vowels():
    f = vz.final_features
    for rounded in ("u", "o", "v", "uo", "ou", "ong"):
        for plain in ("a", "i", "e", "ai", "an"):
            assert f(rounded).rounding > f(plain).rounding, (rounded, plain)
    assert f("a").openness > f("e").openness > f("i").openness
    assert f("u").protrusion > f("v").protrusion > f("a").protrusion   # /u/ more protruded than /y/
    assert f("i").spreading > f("a").spreading > f("u").spreading
    assert f("i", initial="s").spreading < f("i").spreading            # apical -i


def test_targets_rounded_narrow_open_opens():
    t = {k: vz.targets(vz.final_features(k)) for k in ("a", "i", "u", "o", "v")}
    for r in ("u", "o", "v"):
        assert t[r].width_mm < 0 < t[r].protrusion_mm
        assert t[r].width_mm < t["a"].width_mm and t[r].width_mm < t["i"].width_mm
    assert t["a"].lower_rel > t["i"].lower_rel and t["a"].upper_rel > t["i"].upper_rel


def test_viseme_ids_are_a_stable_enumeration():
    assert vz.VISEMES[:8] == ("sil", "bilabial", "labiodental", "alveolar", "retroflex",
                              "alveolopalatal", "dental", "velar")
    assert vz.VISEMES[8] == "final:a" and vz.VISEMES.index("final:-i") == 8 + vz.FINAL_ORDER.index("-i")
    assert len(set(vz.VISEMES)) == len(vz.VISEMES)
    for i, name in enumerate(vz.VISEMES):
        assert vz.viseme_id(name) == i and vz.viseme_name(i) == name
    with pytest.raises(ParameterError):
        vz.viseme_name(len(vz.VISEMES))
    with pytest.raises(ParameterError):
        vz.initial_viseme("")
    with pytest.raises(ParameterError):
        vz.final_features("xyz")


def test_feature_vectors_give_distances():
    d = lambda a, b: float(np.linalg.norm(vz.final_vector(a) - vz.final_vector(b)))  # noqa: E731
    assert d("a", "a") == 0.0
    assert d("an", "ang") < d("an", "un" if "un" in vz.FINAL_PARTS else "uen")
    assert d("i", "u") > d("i", "in")
