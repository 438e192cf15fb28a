"""The evaluation kit: the paper's DAM and VCMRT as a browser study, scored the paper's way, and objective measures.

The modules read as the evaluation's steps:

* :mod:`~lipcal.evaluate.tree` - the visual confusion tree of initials, as data;
* :mod:`~lipcal.evaluate.distance` - visual distances of syllables (the VCMRT weights);
* :mod:`~lipcal.evaluate.items` - the paper's figure-9 pairs as items at three rates, and practice items;
* :mod:`~lipcal.evaluate.strings` - the page's visible text in English and Chinese;
* :mod:`~lipcal.evaluate.study` - the static study page and its stimuli (``lipcal eval make``);
* :mod:`~lipcal.evaluate.score` - scoring a responses CSV (``lipcal eval score``);
* :mod:`~lipcal.evaluate.objective` - trajectory agreement and a machine VCMRT
  (``lipcal eval objective``).

Importing this package is light: nothing renders or opens a video until asked.

Examples
--------
>>> from lipcal.evaluate import default_tree, item_weight
>>> default_tree().distance("z", "j"), item_weight("ban", "dan")
(1.0, 4.0)
"""

from .distance import item_weight, syllable_distance
from .items import DEFAULT_CARRIER, FIGURE9_PAIRS, PAPER_RATES, vcmrt_items
from .objective import dtw, machine_vcmrt, read_tracks_curves, trajectory_agreement
from .score import read_responses, score_responses
from .study import make_study
from .tree import default_tree, load_tree

__all__ = ["default_tree", "load_tree", "item_weight", "syllable_distance", "FIGURE9_PAIRS", "PAPER_RATES",
           "DEFAULT_CARRIER", "vcmrt_items", "make_study", "read_responses", "score_responses", "dtw",
           "trajectory_agreement", "read_tracks_curves", "machine_vcmrt"]
