"""The confusion tree: the paper's two stated distances, validation, replacement by a file."""

import json

import pytest

from lipcal.errors import ParameterError
from lipcal.evaluate.tree import DEFAULT_TREE, default_tree, load_tree, tree_from_dict


def test_default_tree_matches_the_paper():
    t = default_tree()
    # the two distances the paper prints (docs/model.md#confusion-tree)
    assert t.distance("z", "j") == 1.0
    assert t.distance("c", "q") == 1.0
    assert t.distance("s", "m") == 4.0
    # the seven visual classes (plus n with d t l), each initial once
    assert sorted(t.classes) == sorted(["d t l", "b p m", "f", "zh ch sh r", "j q x", "z c s", "g k h"])
    assert len(t.initials) == 21
    for cls, members in t.classes.items():
        for a in members:
            for b in members:
                assert t.distance(a, b) == 0.0
    # symmetric, and the reconstruction's other joins
    assert t.distance("j", "z") == t.distance("z", "j")
    assert t.distance("zh", "z") == 2.0
    assert t.distance("d", "k") == 1.0
    assert t.distance("zh", "g") == 3.0
    assert t.distance("m", "f") == 2.0
    assert t.root_height == 4.0


def test_zero_initial_is_at_the_root():
    t = default_tree()
    assert t.distance("", "") == 0.0
    assert t.distance("", "b") == t.root_height


def test_unknown_initial_names_it():
    with pytest.raises(ParameterError, match="'v'"):
        default_tree().distance("v", "b")


def test_tree_from_file_replaces_the_default(tmp_path):
    flat = {"format": "lipcal-confusion-tree", "version": 1,
            "classes": {"lab": ["b", "p", "m", "f"], "rest": ["d", "t", "n", "l", "g", "k", "h", "j", "q", "x",
                                                               "zh", "ch", "sh", "r", "z", "c", "s"]},
            "root": {"height": 1, "children": ["lab", "rest"]}}
    path = tmp_path / "tree.json"
    path.write_text(json.dumps(flat))
    t = load_tree(path)
    assert t.distance("z", "b") == 1.0
    assert t.distance("z", "j") == 0.0
    assert load_tree(None).distance("z", "b") == 4.0


def _copy():
    return json.loads(json.dumps(DEFAULT_TREE))


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["root"]["children"][1]["children"].append("f"), "appears twice"),
    (lambda d: d["root"]["children"].__setitem__(1, "b p m"), "are not in the tree"),
    (lambda d: d["classes"]["f"].append("b"), "in two confusion tree classes"),
    (lambda d: d["root"]["children"][0].__setitem__("height", 4), "heights must decrease"),
    (lambda d: d["root"]["children"][0].__setitem__("height", -1), "positive number"),
    (lambda d: d["root"]["children"].append("nosuch"), "not in 'classes'"),
    (lambda d: d.__setitem__("format", "x"), "not a confusion tree"),
    (lambda d: d["root"].__setitem__("children", ["f"]), "at least two children"),
])
def test_invalid_trees_are_rejected(mutate, message):
    d = _copy()
    mutate(d)
    with pytest.raises(ParameterError, match=message):
        tree_from_dict(d)


def test_bad_tree_files(tmp_path):
    with pytest.raises(ParameterError, match="does not exist"):
        load_tree(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ParameterError, match="not valid JSON"):
        load_tree(bad)
