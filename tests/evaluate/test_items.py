"""The study's items: practice items beside the paper's."""

import pytest

from lipcal.errors import ParameterError
from lipcal.evaluate.distance import item_weight
from lipcal.evaluate.items import FIGURE9_PAIRS, MAX_PRACTICE, PRACTICE_PAIRS, practice_items, vcmrt_items


def test_practice_items_are_easy_and_apart_from_the_test():
    vc, dam = practice_items(n=MAX_PRACTICE, rates={"slow": 117.0, "habitual": 190.0})
    assert len(vc) == len(dam) == MAX_PRACTICE
    assert {it.rate for it in vc + dam} == {"habitual"}                  # the habitual rate when there is one
    assert all(it.id.startswith("p") for it in vc) and all(it.id.startswith("pd") for it in dam)
    assert all(item_weight(it.target, it.foil) == 4 for it in vc)      # labial against lingual: the root
    test_ids = {it.id for it in vcmrt_items(n_double=8, n_triple=8)}
    assert not test_ids & {it.id for it in vc}
    assert not {frozenset(p) for p in PRACTICE_PAIRS} & {frozenset(p) for p in FIGURE9_PAIRS}
    # a test that uses a practice pair gets it last; the first rate when there is no habitual
    vc, _ = practice_items(n=1, rates={"fast": 286.0}, pairs=[("na", "ma")])
    assert (vc[0].target, vc[0].foil, vc[0].rate) == ("bu", "du", "fast")
    assert practice_items(n=0) == ((), ())


@pytest.mark.parametrize("n", [-1, MAX_PRACTICE + 1, 1.5, True, "1"])
def test_practice_count_is_checked(n):
    with pytest.raises(ParameterError, match="practice trials per test"):
        practice_items(n=n)
