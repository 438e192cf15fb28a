"""The visual confusion tree of Mandarin initials, as data.

The paper (Zhou & Wang 2009, section 5) weighs each VCMRT item by the visual
distance between the initials of its two syllables, measured on the visual
confusion tree of Wang, Cai and Ai (2005): initials fall into seven visual
classes (``d t l | b p m | f | zh ch sh r | j q x | z c s | g k h``) and the
distance of two initials is the height of their classes' lowest common
ancestor (0 within a class: the same viseme). The paper prints only two
distances (z c s to j q x is 1 level, z c s to b p m is 4 levels), not the
tree. The default here is the reconstruction of docs/model.md#confusion-tree that agrees with
both::

    height 4  root
    height 3  ├── lingual:  height 2 (height 1 (z c s, j q x), zh ch sh r)
              │             height 1 (d t l n, g k h)
    height 2  └── labial:   b p m, f

Two additions the paper's list lacks, stated so that they can be changed:
``n`` joins ``d t l`` (tongue-tip alveolar, lips as for d/t/l), and a syllable
without an initial (pypinyin's ``""``: a, e, yi, wu, yu...) has no class; its
distance to any initial class is the root height, to another zero initial 0.

A tree can be replaced by a JSON file (:func:`load_tree`)::

    {"format": "lipcal-confusion-tree", "version": 1,
     "classes": {"dtln": ["d", "t", "l", "n"], ...},
     "root": {"height": 4, "children": [{"height": 3, "children": [...]}, "bpm", ...]}}

A node is a class name (a leaf, height 0) or ``{"height": h, "children": [...]}``
with at least two children, each lower than ``h``. :func:`tree_from_dict`
checks that every class appears exactly once, that no initial is in two
classes and that heights decrease from the root down.

Examples
--------
>>> tree = default_tree()
>>> tree.distance("z", "j"), tree.distance("z", "b"), tree.distance("b", "p")
(1.0, 4.0, 0.0)
>>> tree.class_of("sh")
'zh ch sh r'
>>> tree.distance("d", "g"), tree.distance("b", "f"), tree.distance("zh", "d")
(1.0, 2.0, 3.0)
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ParameterError
from ..textfile import read_text

__all__ = ["TREE_FORMAT", "ConfusionTree", "default_tree", "tree_from_dict", "load_tree", "DEFAULT_TREE"]

TREE_FORMAT = "lipcal-confusion-tree"

#: The reconstruction of docs/model.md#confusion-tree, with ``n`` added to ``d t l``.
DEFAULT_TREE = {
    "format": TREE_FORMAT,
    "version": 1,
    "source": "docs/model.md#confusion-tree: reconstruction consistent with Zhou & Wang 2009 "
              "(z c s - j q x: 1 level; z c s - b p m: 4 levels); n added to d t l",
    "classes": {
        "d t l": ["d", "t", "l", "n"],
        "b p m": ["b", "p", "m"],
        "f": ["f"],
        "zh ch sh r": ["zh", "ch", "sh", "r"],
        "j q x": ["j", "q", "x"],
        "z c s": ["z", "c", "s"],
        "g k h": ["g", "k", "h"],
    },
    "root": {"height": 4, "children": [
        {"height": 3, "children": [
            {"height": 2, "children": [{"height": 1, "children": ["z c s", "j q x"]}, "zh ch sh r"]},
            {"height": 1, "children": ["d t l", "g k h"]},
        ]},
        {"height": 2, "children": ["b p m", "f"]},
    ]},
}


@dataclass(frozen=True)
class ConfusionTree:
    """A validated confusion tree of initials (build with :func:`tree_from_dict`).

    Attributes
    ----------
    classes : dict of str to tuple of str
        Class name to its initials.
    root_height : float
        Height of the root: the largest distance, also used for a zero initial.
    source : str
        Where the tree comes from.
    """

    classes: dict
    root_height: float
    source: str = ""
    _class_of: dict = field(repr=False, default_factory=dict)
    _lca: dict = field(repr=False, default_factory=dict)

    @property
    def initials(self):
        """Every initial the tree knows, sorted."""
        return tuple(sorted(self._class_of))

    def class_of(self, initial):
        """The class name of ``initial`` (``None`` for the zero initial ``""``)."""
        if initial == "":
            return None
        try:
            return self._class_of[initial]
        except KeyError:
            raise ParameterError(
                f"initial {initial!r} is in no class of the confusion tree; "
                f"known initials: {' '.join(self.initials)}") from None

    def distance(self, a, b):
        """Visual distance of two initials: height of their classes' lowest common ancestor."""
        ca, cb = self.class_of(a), self.class_of(b)
        if ca == cb:
            return 0.0
        if ca is None or cb is None:
            return self.root_height
        return self._lca[frozenset((ca, cb))]


def _walk(node, path, classes, seen, heights):
    """Collect leaf -> ancestor heights; validate node shape and heights."""
    if isinstance(node, str):
        if node not in classes:
            raise ParameterError(f"confusion tree node at {path} names class {node!r}, "
                                 f"which is not in 'classes'; add it there or fix the name")
        if node in seen:
            raise ParameterError(f"confusion tree class {node!r} appears twice (at {seen[node]} and {path}); "
                                 "each class must appear exactly once")
        seen[node] = path
        return 0.0, [node]
    if not isinstance(node, dict) or set(node) != {"height", "children"}:
        raise ParameterError(f"confusion tree node at {path} must be a class name or "
                             "{'height': h, 'children': [...]}")
    h = node["height"]
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not math.isfinite(h) or h <= 0:
        raise ParameterError(f"confusion tree node at {path}: height must be a positive number, got {h!r}")
    kids = node["children"]
    if not isinstance(kids, list) or len(kids) < 2:
        raise ParameterError(f"confusion tree node at {path} must have a list of at least two children")
    groups = []
    for i, kid in enumerate(kids):
        kh, leaves = _walk(kid, f"{path}.children[{i}]", classes, seen, heights)
        if kh >= h:
            raise ParameterError(f"confusion tree node at {path}.children[{i}] has height {kh:g}, "
                                 f"not below its parent's {h:g}; heights must decrease from the root down")
        groups.append(leaves)
    for i in range(len(groups)):
        for j in range(i + 1, len(groups)):
            for a in groups[i]:
                for b in groups[j]:
                    heights[frozenset((a, b))] = float(h)
    return float(h), [leaf for g in groups for leaf in g]


def tree_from_dict(data):
    """Validate a confusion tree given as a dict and return a :class:`ConfusionTree`.

    Raises
    ------
    ParameterError
        Naming what is wrong (unknown format, an initial in two classes, a class
        missing from the tree or in it twice, a child not lower than its parent).

    Examples
    --------
    >>> t = tree_from_dict({"format": "lipcal-confusion-tree", "version": 1,
    ...                     "classes": {"lab": ["b", "p", "m"], "den": ["d", "t"]},
    ...                     "root": {"height": 2, "children": ["lab", "den"]}})
    >>> t.distance("b", "t")
    2.0
    """
    if not isinstance(data, dict):
        raise ParameterError(f"a confusion tree is a JSON object, got {type(data).__name__}")
    if data.get("format") != TREE_FORMAT:
        raise ParameterError(f"not a confusion tree (format is {data.get('format')!r}, "
                             f"expected {TREE_FORMAT!r})")
    if data.get("version") != 1:
        raise ParameterError(f"unknown confusion tree version {data.get('version')!r}; this lipcal reads version 1")
    classes = data.get("classes")
    if not isinstance(classes, dict) or len(classes) < 2:
        raise ParameterError("confusion tree 'classes' must map at least two class names to lists of initials")
    class_of = {}
    for name, members in classes.items():
        if not isinstance(members, list) or not members or not all(isinstance(m, str) and m for m in members):
            raise ParameterError(f"confusion tree class {name!r} must be a non-empty list of initials")
        for m in members:
            if m in class_of:
                raise ParameterError(f"initial {m!r} is in two confusion tree classes "
                                     f"({class_of[m]!r} and {name!r}); put it in one")
            class_of[m] = name
    if "root" not in data:
        raise ParameterError("confusion tree has no 'root' node")
    seen, heights = {}, {}
    root_height, _ = _walk(data["root"], "root", classes, seen, heights)
    missing = [c for c in classes if c not in seen]
    if missing:
        raise ParameterError(f"confusion tree classes {', '.join(map(repr, missing))} are not in the tree; "
                             "every class must appear exactly once")
    return ConfusionTree(classes={k: tuple(v) for k, v in classes.items()}, root_height=root_height,
                         source=str(data.get("source", "")), _class_of=class_of, _lca=heights)


def default_tree():
    """The default tree: the reconstruction of docs/model.md#confusion-tree (see the module docstring)."""
    return tree_from_dict(DEFAULT_TREE)


def load_tree(path):
    """Read and validate a confusion tree JSON file (``None``: the default tree)."""
    if path is None:
        return default_tree()
    path = Path(path)
    text = read_text(path, what="confusion tree", hint="give a tree JSON or omit --tree")
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ParameterError(f"confusion tree {path} is not valid JSON: {exc}") from None
    return tree_from_dict(data)
