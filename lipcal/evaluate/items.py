"""The VCMRT and DAM items: the paper's syllable pairs at three rates.

The VCMRT's single-syllable items are the syllable pairs of the paper's figure 9
(:data:`FIGURE9_PAIRS`, docs/model.md#vcmrt). Double- and triple-syllable items
join two or three different pairs member by member (target ``zai dai``, foil
``zhai gai``), so that every syllable position differs by one pair's
distance. Each item is given at every rate of :data:`PAPER_RATES` (slow 117,
habitual 190, fast 286 syllables/min, the paper's experiment).

Which member of a pair is the target, and which pairs a multi-syllable item
joins, is drawn from a seeded generator, so a study is reproducible from its
seed.

Practice items (:func:`practice_items`) open each test: single-syllable pairs
of :data:`PRACTICE_PAIRS` that the test does not use, and short DAM texts of
:data:`PRACTICE_DAM_TEXTS`, at the habitual rate (or the first one given). They
are shown and recorded like the others, marked as practice, and never scored.

Examples
--------
>>> len(FIGURE9_PAIRS)
32
>>> items = vcmrt_items(n_double=2, n_triple=1, seed=0, rates={"habitual": 190.0})
>>> [it.syllables for it in items].count(1), [it.syllables for it in items].count(3)
(32, 1)
>>> items[0].id, items[0].rate, sorted([items[0].target, items[0].foil])
('v1-habitual-zhai-zai', 'habitual', ['zai', 'zhai'])
>>> p_vcmrt, p_dam = practice_items(n=1, rates={"habitual": 190.0})
>>> p_vcmrt[0].id, p_dam[0].text
('p1-habitual-ma-na', '妈妈骂马')
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .distance import split_item

__all__ = ["FIGURE9_PAIRS", "PAPER_RATES", "DAM_FEATURES", "DAM_TEXT", "DEFAULT_CARRIER", "PRACTICE_PAIRS",
           "PRACTICE_DAM_TEXTS", "MAX_PRACTICE", "VcmrtItem", "DamItem", "vcmrt_items", "dam_items", "practice_items",
           "parse_rates", "check_carrier", "in_carrier"]

#: The syllable pairs of the paper's figure 9 (a part of its list), in its order.
FIGURE9_PAIRS = tuple(tuple(p.split("/")) for p in (
    "zai/zhai cai/chai dai/gai tai/kai san/shan nan/han zan/ran ban/fan "
    "zhang/dang chang/gang zang/nang cang/kang sao/bao zao/pao zhao/bao rao/pao "
    "zuan/zun cang/ceng song/sen zen/zeng qian/qin xian/xin jian/juan jian/jin "
    "zhen/zhan chang/chong dian/din nan/nuan gan/guan hun/hang pen/pian fen/feng"
).split())

#: The paper's three rates (syllables/min).
PAPER_RATES = {"slow": 117.0, "habitual": 190.0, "fast": 286.0}

#: DAM features: CSV code and what the viewer is asked to rate.
DAM_FEATURES = {
    "speed": "realism of lip speed",
    "transition": "mouth-shape transitions",
    "shape": "mouth-shape realism",
    "amplitude": "lip movement amplitude",
    "corners": "mouth-corner naturalness",
    "overall": "overall",
}

#: The carrier phrase an item is said in (``X`` = the item's syllables). The synthesizer scales an
#: utterance's vertical lip targets so that its mean consonant-vowel opening equals the profile's
#: ``s`` (CONTRACTS.md); a syllable said alone would therefore always open by ``s``, whatever its
#: vowel, and the visible difference of, say, ``ba`` and ``bi`` would be normalised away. Inside a
#: fixed carrier the item keeps its amplitude relative to the carrier's open ``ba``.
DEFAULT_CARRIER = "ba X ba"

#: Practice pairs: a labial against a lingual initial, so that the practice is easy (weight 4 each).
PRACTICE_PAIRS = (("ma", "na"), ("bu", "du"), ("fa", "ha"))

#: Practice DAM texts: short and lip-rich.
PRACTICE_DAM_TEXTS = ("妈妈骂马", "爸爸怕跑", "发放百分")

#: At most this many practice trials per test.
MAX_PRACTICE = len(PRACTICE_PAIRS)

#: The DAM clips' text when no real video gives one: the bilabial-rich tongue twister of the sample
#: videos, whose lip gestures are large and many. (The paper's example 中国科大 has few lip gestures.)
DAM_TEXT = "八百标兵奔北坡"


@dataclass(frozen=True)
class VcmrtItem:
    """One VCMRT item: a target and its foil at one rate.

    Attributes
    ----------
    id : str
        Unique, e.g. ``v2-fast-zai_dai-zhai_gai``.
    rate : str
        Rate label (a key of the rates mapping).
    rate_spm : float
        That rate in syllables/min.
    syllables : int
        Syllables per member.
    target, foil : str
        Pinyin, space-separated per syllable.
    """

    id: str
    rate: str
    rate_spm: float
    syllables: int
    target: str
    foil: str


@dataclass(frozen=True)
class DamItem:
    """One DAM item: a real (or reference) clip and its synthetic counterpart at one rate."""

    id: str
    rate: str
    rate_spm: float
    text: str


def parse_rates(spec):
    """Rates from ``"slow=117,habitual=190,fast=286"`` (or a dict); labels must be CSV-safe.

    Examples
    --------
    >>> parse_rates("slow=100,fast=250")
    {'slow': 100.0, 'fast': 250.0}
    """
    if spec is None:
        return dict(PAPER_RATES)
    if isinstance(spec, dict):
        pairs = list(spec.items())
    else:
        pairs = []
        for part in str(spec).split(","):
            label, sep, value = part.partition("=")
            if not sep:
                raise ParameterError(f"rate {part!r} must be LABEL=SYLLABLES_PER_MIN, e.g. habitual=190")
            pairs.append((label.strip(), value.strip()))
    out = {}
    for label, value in pairs:
        if not label or not label.replace("_", "").isalnum():
            raise ParameterError(f"rate label {label!r} must be letters, digits or _")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f"rate {label}={value!r} is not a number of syllables/min") from None
        if not 0 < v < 1000:
            raise ParameterError(f"rate {label}={v:g} must be in (0, 1000) syllables/min")
        out[label] = v
    if not out:
        raise ParameterError("give at least one rate")
    return out


def check_carrier(carrier):
    """Validate a carrier phrase (pinyin with one ``X``); ``None`` or ``""`` means no carrier.

    Returns
    -------
    str or None
        The normalised carrier (single spaces), or None.
    """
    if carrier is None or not str(carrier).strip() or str(carrier).strip().lower() == "none":
        return None
    tokens = str(carrier).split()
    if tokens.count("X") != 1:
        raise ParameterError(f"carrier {carrier!r} must contain the placeholder X exactly once, e.g. 'ba X ba'")
    split_item(" ".join(t for t in tokens if t != "X") or "ba")
    return " ".join(tokens)


def in_carrier(text, carrier):
    """``text`` said in ``carrier``, and the index of its first syllable.

    Examples
    --------
    >>> in_carrier("zai dai", "ba X ba")
    ('ba zai dai ba', 1)
    >>> in_carrier("zai", None)
    ('zai', 0)
    """
    carrier = check_carrier(carrier)
    if carrier is None:
        return text, 0
    tokens = carrier.split()
    k = tokens.index("X")
    return " ".join(tokens[:k] + text.split() + tokens[k + 1:]), k


def _item_id(n, rate, target, foil):
    return f"v{n}-{rate}-{target.replace(' ', '_')}-{foil.replace(' ', '_')}"


def vcmrt_items(*, pairs=FIGURE9_PAIRS, n_double=8, n_triple=8, rates=None, seed=0):
    """The VCMRT items: every pair as a single-syllable item, plus joined double and triple items.

    Parameters
    ----------
    pairs : sequence of (str, str)
        Syllable pairs (default: :data:`FIGURE9_PAIRS`). Repeated pairs are used once.
    n_double, n_triple : int
        Number of double- and triple-syllable items per rate (each joins different pairs).
    rates : dict of str to float, optional
        Rate label to syllables/min (default :data:`PAPER_RATES`).
    seed : int
        Draws which member is the target and which pairs are joined.

    Returns
    -------
    tuple of VcmrtItem
        Rate by rate; within a rate single, then double, then triple items.
    """
    rates = parse_rates(rates)
    uniq = []
    for p in pairs:
        if len(p) != 2:
            raise ParameterError(f"a pair has two syllables, got {p!r}")
        a, b = (str(x).strip() for x in p)
        split_item(a), split_item(b)
        if len(a.split()) != 1 or len(b.split()) != 1:
            raise ParameterError(f"pair {a}/{b}: pairs are single syllables; multi-syllable items are built from them")
        if (a, b) not in uniq:
            uniq.append((a, b))
    for name, n in (("n_double", n_double), ("n_triple", n_triple)):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ParameterError(f"{name} must be a whole number >= 0, got {n!r}")
    if (n_double and len(uniq) < 2) or (n_triple and len(uniq) < 3):
        raise ParameterError("multi-syllable items need at least as many distinct pairs as syllables")
    rng = np.random.default_rng(seed)
    # draw once, use at every rate: the same items at each rate make rates comparable
    orient = [(a, b) if rng.random() < 0.5 else (b, a) for a, b in uniq]
    combos = {}
    for n, count in ((2, n_double), (3, n_triple)):
        chosen = []
        for _ in range(count):
            idx = rng.choice(len(orient), size=n, replace=False)
            chosen.append(idx)
        combos[n] = chosen
    items, seen = [], set()
    for label, spm in rates.items():
        for t, f in orient:
            items.append(VcmrtItem(_item_id(1, label, t, f), label, spm, 1, t, f))
        for n in (2, 3):
            for idx in combos[n]:
                t = " ".join(orient[i][0] for i in idx)
                f = " ".join(orient[i][1] for i in idx)
                iid = _item_id(n, label, t, f)
                if iid in seen:
                    continue
                seen.add(iid)
                items.append(VcmrtItem(iid, label, spm, n, t, f))
    return tuple(items)


def dam_items(*, rates=None, texts=None):
    """One DAM item per rate; ``texts`` maps rate label to the clip's text (default :data:`DAM_TEXT`)."""
    rates = parse_rates(rates)
    texts = texts or {}
    return tuple(DamItem(f"d-{label}", label, spm, texts.get(label, DAM_TEXT)) for label, spm in rates.items())


def practice_items(*, n=1, rates=None, pairs=()):
    """Practice items: ``n`` VCMRT and ``n`` DAM items, at the habitual rate (else the first).

    Parameters
    ----------
    n : int
        Practice trials per test, 0 to :data:`MAX_PRACTICE`.
    rates : dict or str, optional
        The study's rates (:func:`parse_rates`).
    pairs : sequence of (str, str)
        The test's pairs: practice pairs among them are used last.

    Returns
    -------
    (tuple of VcmrtItem, tuple of DamItem)
        Ids start with ``p`` (VCMRT) and ``pd`` (DAM).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= MAX_PRACTICE:
        raise ParameterError(f"practice trials per test must be a whole number 0-{MAX_PRACTICE}, got {n!r}")
    rates = parse_rates(rates)
    label = "habitual" if "habitual" in rates else next(iter(rates))
    spm = rates[label]
    used = {frozenset(str(x).strip() for x in p) for p in pairs}
    order = sorted(PRACTICE_PAIRS, key=lambda p: frozenset(p) in used)   # unused first, stable
    vcmrt = tuple(VcmrtItem(f"p{k + 1}-{label}-{t}-{f}", label, spm, 1, t, f)
                  for k, (t, f) in enumerate(order[:n]))
    dam = tuple(DamItem(f"pd{k + 1}-{label}", label, spm, text) for k, text in enumerate(PRACTICE_DAM_TEXTS[:n]))
    return vcmrt, dam
