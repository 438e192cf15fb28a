"""Viseme distances and item weights, and the items of the study."""

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.evaluate.distance import final_distance, final_features, item_weight, split_syllable, syllable_distance
from lipcal.evaluate.items import FIGURE9_PAIRS, PAPER_RATES, parse_rates, vcmrt_items
from lipcal.evaluate.tree import tree_from_dict


def test_finals_distance_is_the_scaled_feature_distance():
    # the documented formula, re-derived: root height * |f(x) - f(y)| / |f(a) - f(u)|
    au = np.linalg.norm(final_features("a") - final_features("u"))
    for x, y in [("an", "ang"), ("ian", "in"), ("ong", "ang"), ("en", "eng")]:
        expected = 4.0 * np.linalg.norm(final_features(x) - final_features(y)) / au
        assert final_distance(x, y) == pytest.approx(expected, rel=1e-12)
    assert final_distance("a", "u") == pytest.approx(4.0)
    assert final_distance("ai", "ai") == 0.0


def test_syllable_distance_sums_initial_and_final():
    assert syllable_distance("ban", "dan") == 4.0          # b p m vs d t l, same final
    assert syllable_distance("ban", "pan") == 0.0          # one viseme: weight 0
    assert syllable_distance("zai", "zhai") == 2.0
    assert syllable_distance("fen", "feng") == pytest.approx(final_distance("en", "eng"))
    assert syllable_distance("hun", "hang") == pytest.approx(final_distance("uen", "ang"))
    # apical -i after z/zh differs from i after j
    assert split_syllable("zi") == ("z", "-i")
    assert syllable_distance("zi", "ji") == pytest.approx(1.0 + final_distance("-i", "i"))


def test_item_weight_sums_over_syllables():
    assert item_weight("zai dai ban", "zhai gai pan") == pytest.approx(2.0 + 1.0 + 0.0)
    with pytest.raises(ParameterError, match="different numbers of syllables"):
        item_weight("zai dai", "zhai")


def test_item_weight_follows_a_replaced_tree():
    t = tree_from_dict({"format": "lipcal-confusion-tree", "version": 1,
                        "classes": {"lab": ["b", "p", "m"], "other": ["d", "t", "n", "l", "z", "zh"]},
                        "root": {"height": 2, "children": ["lab", "other"]}})
    assert item_weight("ban", "dan", tree=t) == 2.0
    assert item_weight("zai", "zhai", tree=t) == 0.0
    # the finals scale with the root height
    assert final_distance("a", "u", tree=t) == pytest.approx(2.0)


@pytest.mark.parametrize("bad", ["", "xyz", "ba9", "ng", "b a"])
def test_bad_syllables_are_rejected(bad):
    with pytest.raises(ParameterError):
        split_syllable(bad)


def test_every_figure9_pair_has_positive_weight():
    assert len(FIGURE9_PAIRS) == 32
    for a, b in FIGURE9_PAIRS:
        assert item_weight(a, b) > 0, (a, b)


def test_items_cover_every_pair_at_every_rate():
    items = vcmrt_items(n_double=3, n_triple=2, seed=4)
    for rate in PAPER_RATES:
        mine = [it for it in items if it.rate == rate]
        singles = {frozenset((it.target, it.foil)) for it in mine if it.syllables == 1}
        assert singles == {frozenset(p) for p in FIGURE9_PAIRS}
        assert sum(it.syllables == 2 for it in mine) == 3
        assert sum(it.syllables == 3 for it in mine) == 2
        for it in mine:
            assert it.rate_spm == PAPER_RATES[rate]
            assert len(it.target.split()) == len(it.foil.split()) == it.syllables
            # every syllable position is one pair
            for t, f in zip(it.target.split(), it.foil.split()):
                assert frozenset((t, f)) in singles
    assert len({it.id for it in items}) == len(items)
    # reproducible from the seed, different for another seed
    assert vcmrt_items(n_double=3, n_triple=2, seed=4) == items
    assert vcmrt_items(n_double=3, n_triple=2, seed=5) != items


def test_parse_rates():
    assert parse_rates(None) == PAPER_RATES
    assert parse_rates("a=100, b=200") == {"a": 100.0, "b": 200.0}
    for bad in ["fast", "fast=abc", "fast=-3", "f,st=100"]:
        with pytest.raises(ParameterError):
            parse_rates(bad)
