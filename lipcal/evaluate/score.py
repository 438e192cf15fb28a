"""Scoring VCMRT and DAM responses the paper's way.

A responses CSV (what the study page downloads) has the columns
:data:`COLUMNS`, one row per answer in the order shown (a DAM trial gives six
rows, one per feature)::

    viewer,test,item,rate,syllables,target,foil,chosen,rating,feature,
    practice,trial,target_side,rt_ms,choice_ms,replays,lang

* ``test`` is ``vcmrt`` or ``dam``;
* VCMRT rows: ``target`` and ``foil`` are the pair's two members in pinyin
  (space-separated per syllable), ``chosen`` is one of them, ``rating`` 0-100;
* DAM rows: ``feature`` is one of ``speed, transition, shape, amplitude,
  corners, overall`` (:data:`lipcal.evaluate.items.DAM_FEATURES`) and only
  ``rating`` counts;
* per trial (:data:`TRIAL_COLUMNS`, optional when reading: files of studies
  made before they existed still score): ``practice`` 1 for a practice trial
  (left out of the scores), else 0; ``trial`` its position in the viewer's
  sequence (1 = first shown, practice included); ``target_side`` ``A`` or ``B``,
  where the VCMRT target appeared (empty for DAM); ``rt_ms`` the response time,
  ms from the moment the answer opened (the clips' first complete play-through
  ended) to the click on Next; ``choice_ms`` VCMRT only, from then to the last
  pick of A or B; ``replays`` how often the viewer pressed "Play again"; ``lang``
  the page's language.

VCMRT (paper section 5): an item scores its rating if ``chosen == target``,
else 0; its weight is the visual distance of target and foil
(:func:`lipcal.evaluate.distance.item_weight`: summed over syllables, initials
on the confusion tree, finals by lip features); items of weight 0 are
dropped; a cell (rate x syllable count) scores sum(weight x score) /
sum(weight) over all its rows (all viewers pooled). DAM: mean and sample
standard deviation (ddof=1; ``None`` with a single rating) of the ratings per
rate x feature.

Examples
--------
>>> rows = [
...     {"viewer": "a", "test": "vcmrt", "item": "1", "rate": "fast", "syllables": "1",
...      "target": "ban", "foil": "dan", "chosen": "ban", "rating": "80", "feature": ""},
...     {"viewer": "a", "test": "vcmrt", "item": "2", "rate": "fast", "syllables": "1",
...      "target": "zai", "foil": "zhai", "chosen": "zhai", "rating": "90", "feature": ""},
...     {"viewer": "a", "test": "dam", "item": "d", "rate": "fast", "syllables": "4",
...      "target": "", "foil": "", "chosen": "", "rating": "70", "feature": "overall"}]
>>> s = score_responses(parse_responses(rows))
>>> round(s.vcmrt["fast"]["1"], 3)          # (4 * 80 + 2 * 0) / (4 + 2)
53.333
>>> s.dam["fast"]["overall"]
{'mean': 70.0, 'sd': None}
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import LipcalError, ParameterError
from ..textfile import read_text
from .distance import item_weight, split_item
from .items import DAM_FEATURES
from .tree import default_tree

__all__ = ["COLUMNS", "ANSWER_COLUMNS", "TRIAL_COLUMNS", "TESTS", "PAPER_TABLE1", "Response", "Scores",
           "parse_responses", "read_responses", "format_responses", "score_responses", "paper_table"]

ANSWER_COLUMNS = ("viewer", "test", "item", "rate", "syllables", "target", "foil", "chosen", "rating", "feature")
"""The columns every responses file has."""

TRIAL_COLUMNS = ("practice", "trial", "target_side", "rt_ms", "choice_ms", "replays", "lang")
"""Per-trial columns, written by the page, optional when reading."""

COLUMNS = ANSWER_COLUMNS + TRIAL_COLUMNS
"""The columns of a responses CSV, in the page's order."""
TESTS = ("vcmrt", "dam")

#: Table 1 of the paper (10 untrained native viewers): DAM means, their std, VCMRT by syllable count.
PAPER_TABLE1 = {
    "habitual": {"speed": 92.9, "transition": 92.5, "shape": 87.6, "amplitude": 85.6, "corners": 85.3,
                 "overall": 88.8, "std": 3.30, "1": 89.2, "2": 87.4, "3": 82.5},
    "fast": {"speed": 90.2, "transition": 90.2, "shape": 86.3, "amplitude": 84.8, "corners": 86.4,
             "overall": 87.6, "std": 2.21, "1": 87.7, "2": 81.2, "3": 78.8},
    "slow": {"speed": 89.8, "transition": 90.0, "shape": 87.2, "amplitude": 85.5, "corners": 86.5,
             "overall": 88.8, "std": 2.06, "1": 90.1, "2": 88.9, "3": 82.6},
}


@dataclass(frozen=True)
class Response:
    """One validated row of a responses CSV (``where`` names it in messages)."""

    viewer: str
    test: str
    item: str
    rate: str
    syllables: int
    target: str
    foil: str
    chosen: str
    rating: float
    feature: str
    where: str = ""
    practice: bool = False
    trial: int | None = None
    target_side: str = ""
    rt_ms: float | None = None
    choice_ms: float | None = None
    replays: int | None = None
    lang: str = ""


@dataclass(frozen=True)
class Scores:
    """The scores of a set of responses.

    Attributes
    ----------
    vcmrt : dict
        ``{rate: {"1": score, "2": score, "3": score}}``; a cell without a
        scorable item (none, or all of weight 0) is absent.
    dam : dict
        ``{rate: {feature: {"mean": m, "sd": s}}}``.
    n_vcmrt, n_dam : int
        Scored rows of each test (practice left out).
    n_dropped : int
        VCMRT rows of weight 0 (identical visemes).
    viewers : tuple of str
    n_practice : int
        Practice rows, left out.
    """

    vcmrt: dict
    dam: dict
    n_vcmrt: int = 0
    n_dam: int = 0
    n_dropped: int = 0
    viewers: tuple = field(default=())
    n_practice: int = 0

    def to_dict(self):
        """The ``scores.json`` layout: ``{"vcmrt": ..., "dam": ...}``."""
        return {"vcmrt": self.vcmrt, "dam": self.dam}

    def to_json(self):
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"


def _fail(where, column, message):
    raise ParameterError(f"{where}, column {column}: {message}")


def _optional_number(get, where, column, *, whole=False):
    text = get[column]
    if text == "":
        return None
    try:
        value = int(text) if whole else float(text)
    except ValueError:
        _fail(where, column, f"{text!r} is not a {'whole ' if whole else ''}number")
    if not math.isfinite(value) or value < 0:
        _fail(where, column, f"{text} must be >= 0")
    return value


def _trial_fields(get, where, test):
    practice = get["practice"]
    if practice not in ("", "0", "1"):
        _fail(where, "practice", f"{practice!r} must be 1 (a practice trial), 0 or empty")
    side = get["target_side"].upper()
    if side not in ("", "A", "B") or (side and test != "vcmrt"):
        _fail(where, "target_side", f"{get['target_side']!r} must be A or B for a VCMRT row, empty for DAM")
    trial = _optional_number(get, where, "trial", whole=True)
    if trial == 0:
        _fail(where, "trial", "counts from 1")
    return {"practice": practice == "1", "trial": trial, "target_side": side,
            "rt_ms": _optional_number(get, where, "rt_ms"), "choice_ms": _optional_number(get, where, "choice_ms"),
            "replays": _optional_number(get, where, "replays", whole=True), "lang": get["lang"]}


def _row(raw, where):
    get = {c: ("" if raw.get(c) is None else str(raw.get(c)).strip()) for c in COLUMNS}
    test = get["test"].lower()
    if test not in TESTS:
        _fail(where, "test", f"unknown test {get['test']!r}; use vcmrt or dam")
    if not get["rate"]:
        _fail(where, "rate", "is empty; give the rate label (e.g. habitual)")
    try:
        rating = float(get["rating"])
    except ValueError:
        _fail(where, "rating", f"{get['rating']!r} is not a number 0-100")
    if not math.isfinite(rating) or not 0 <= rating <= 100:
        _fail(where, "rating", f"{get['rating']} is outside 0-100")
    syllables = 0
    if get["syllables"]:
        try:
            syllables = int(get["syllables"])
        except ValueError:
            _fail(where, "syllables", f"{get['syllables']!r} is not a whole number")
    target, foil, chosen, feature = get["target"], get["foil"], get["chosen"], get["feature"]
    if test == "vcmrt":
        sylls = {}
        for col in ("target", "foil", "chosen"):
            try:
                sylls[col] = split_item(get[col])
            except LipcalError as exc:
                _fail(where, col, str(exc))
        target, foil, chosen = (" ".join(sylls[c]) for c in ("target", "foil", "chosen"))
        if len(sylls["target"]) != len(sylls["foil"]):
            _fail(where, "foil", f"{foil!r} has {len(sylls['foil'])} syllables, target {target!r} "
                                 f"{len(sylls['target'])}")
        if syllables != len(sylls["target"]):
            _fail(where, "syllables", f"{get['syllables'] or 'empty'} but target {target!r} has "
                                      f"{len(sylls['target'])} syllables")
        if target == foil:
            _fail(where, "foil", f"is the same as the target {target!r}")
        if chosen not in (target, foil):
            _fail(where, "chosen", f"{chosen!r} is neither the target {target!r} nor the foil {foil!r}")
    else:
        feature = feature.lower()
        if feature not in DAM_FEATURES:
            _fail(where, "feature", f"unknown DAM feature {get['feature']!r}; use one of "
                                    f"{', '.join(DAM_FEATURES)}")
    return Response(get["viewer"], test, get["item"], get["rate"], syllables, target, foil, chosen,
                    rating, feature, where, **_trial_fields(get, where, test))


def parse_responses(rows, *, source="responses"):
    """Validate rows (dicts keyed by :data:`COLUMNS`) into :class:`Response` items.

    Rows are numbered as lines of the CSV (the header is line 1); the
    :data:`TRIAL_COLUMNS` may be absent.
    """
    rows = list(rows)
    if rows:
        missing = [c for c in ANSWER_COLUMNS if c not in rows[0]]
        if missing:
            raise ParameterError(f"{source}: missing column(s) {', '.join(missing)}; the header must be "
                                 f"{','.join(COLUMNS)}")
    return tuple(_row(r, f"{source} line {i + 2}") for i, r in enumerate(rows))


def read_responses(paths):
    """Read and validate one or more responses CSV files (UTF-8, optional BOM)."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    out = []
    for path in paths:
        path = Path(path)
        text = read_text(path, what="responses file", hint="give the CSV the study page saved")
        reader = csv.DictReader(io.StringIO(text))
        header = reader.fieldnames or []
        missing = [c for c in ANSWER_COLUMNS if c not in header]
        if missing:
            raise ParameterError(f"{path} line 1: missing column(s) {', '.join(missing)}; the header must be "
                                 f"{','.join(COLUMNS)}")
        rows = []
        for i, row in enumerate(reader):
            if None in row:
                raise ParameterError(f"{path} line {i + 2}: more fields than the header has columns")
            rows.append(row)
        out.extend(parse_responses(rows, source=str(path)))
    return tuple(out)


def format_responses(responses):
    """Responses as CSV text in the study page's format (for tools and tests)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    def opt(x):
        return "" if x is None else f"{x:g}"

    for r in responses:
        w.writerow([r.viewer, r.test, r.item, r.rate, r.syllables or "", r.target, r.foil, r.chosen,
                    f"{r.rating:g}", r.feature, int(r.practice), opt(r.trial), r.target_side, opt(r.rt_ms),
                    opt(r.choice_ms), opt(r.replays), r.lang])
    return buf.getvalue()


def score_responses(responses, *, tree=None):
    """Score validated responses (see the module docstring); practice rows are left out.

    Parameters
    ----------
    responses : sequence of Response
    tree : ConfusionTree, optional
        The tree for the weights (default: :func:`lipcal.evaluate.tree.default_tree`).

    Returns
    -------
    Scores
    """
    responses = tuple(responses)
    if not responses:
        raise ParameterError("no responses to score: the file(s) hold a header but no answers")
    n_practice = sum(1 for r in responses if r.practice)
    responses = tuple(r for r in responses if not r.practice)
    if not responses:
        raise ParameterError(f"no responses to score: all {n_practice} rows are practice trials")
    tree = tree or default_tree()
    weight_cache = {}
    num, den = {}, {}
    ratings = {}
    n_v = n_d = dropped = 0
    for r in responses:
        if r.test == "vcmrt":
            n_v += 1
            key = (r.target, r.foil)
            if key not in weight_cache:
                weight_cache[key] = item_weight(r.target, r.foil, tree=tree)
            w = weight_cache[key]
            if w == 0:
                dropped += 1
                continue
            score = r.rating if r.chosen == r.target else 0.0
            cell = (r.rate, str(r.syllables))
            num[cell] = num.get(cell, 0.0) + w * score
            den[cell] = den.get(cell, 0.0) + w
        else:
            n_d += 1
            ratings.setdefault((r.rate, r.feature), []).append(r.rating)
    vcmrt = {}
    for (rate, n) in sorted(den, key=lambda c: (c[0], int(c[1]))):
        vcmrt.setdefault(rate, {})[n] = num[(rate, n)] / den[(rate, n)]
    dam = {}
    order = list(DAM_FEATURES)
    for (rate, feat) in sorted(ratings, key=lambda c: (c[0], order.index(c[1]))):
        x = ratings[(rate, feat)]
        m = sum(x) / len(x)
        sd = math.sqrt(sum((v - m) ** 2 for v in x) / (len(x) - 1)) if len(x) > 1 else None
        dam.setdefault(rate, {})[feat] = {"mean": m, "sd": sd}
    viewers = tuple(sorted({r.viewer for r in responses}))
    return Scores(vcmrt, dam, n_v, n_d, dropped, viewers, n_practice)


def paper_table(scores):
    """A rich Table of the scores beside the paper's Table 1 (a renderable; the CLI prints it).

    ``std`` is the standard deviation of the ``overall`` ratings (the paper
    prints one std per rate).
    """
    from rich import box
    from rich.table import Table

    table = Table(title="lipcal scores beside Zhou & Wang 2009, Table 1", box=box.MINIMAL_HEAVY_HEAD, show_edge=False,
                  pad_edge=False, padding=(0, 1), collapse_padding=True)
    cols = list(DAM_FEATURES) + ["std", "1", "2", "3"]
    heads = ["speed", "trans", "shape", "ampl", "corner", "overall", "std", "1-syl", "2-syl", "3-syl"]
    table.add_column("rate")
    for h in heads:
        table.add_column(h, justify="right")
    rates = list(dict.fromkeys(list(scores.dam) + list(scores.vcmrt)))
    for rate in rates:
        ours = []
        dam, v = scores.dam.get(rate, {}), scores.vcmrt.get(rate, {})
        for c in cols:
            if c in DAM_FEATURES:
                val = dam.get(c, {}).get("mean")
            elif c == "std":
                val = dam.get("overall", {}).get("sd")
            else:
                val = v.get(c)
            ours.append("-" if val is None else (f"{val:.2f}" if c == "std" else f"{val:.1f}"))
        table.add_row(rate, *ours)
        paper = PAPER_TABLE1.get(rate)
        if paper is not None:
            table.add_row("  paper", *[f"{paper[c]:.2f}" if c == "std" else f"{paper[c]:.1f}" for c in cols],
                          style="dim")
    return table
