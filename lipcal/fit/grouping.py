"""Rate groups: utterances read at one rate, and the gestures measured in them.

The rule that forms them: the utterances of every video are sorted by rate, and a
new group starts where an utterance's rate exceeds the previous one's by more than
:data:`RATE_JUMP` (12%). A speaker asked for slow, habitual and fast speech (the
paper's 117, 190 and 286 syllables/min) changes rate by 50-60% between conditions
and by a few percent between the sentences of one, so one video holding all three,
with pauses between the sentences, gives the three groups. Where the rates of two
conditions overlap, give the groups instead: an utterances file with a ``group``
column (:mod:`lipcal.utterances`). A group enters the fit with at least
:data:`MIN_GESTURES` opening gestures per lip region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import NotEnoughDataError, ParameterError
from ..profile import REGIONS, Estimate
from .budget import COUNT_BIAS_SD, COUNT_SD, COUNT_SD_SHORT, EDGE_SD_SYLLABLES

__all__ = ["MIN_GESTURES", "RATE_JUMP", "RateGroup", "rate_labels", "group_utterances", "labelled_groups",
           "utterance_groups",
           "group_gestures", "groups_with_gestures"]

MIN_GESTURES = 5
"""Fewest opening gestures per region in a rate group for it to enter the fit."""


RATE_JUMP = 1.12
"""A rate more than 12% above the previous utterance's starts a new rate group."""


_LABELS = {1: ("single",), 2: ("slow", "fast"), 3: ("slow", "habitual", "fast")}


@dataclass(frozen=True)
class RateGroup:
    """Utterances read at one rate, and what their gestures measured.

    Attributes
    ----------
    label : str
        ``slow``, ``habitual``, ``fast`` (or ``rate1``...).
    utterances : tuple of (int, Utterance)
        ``(video index, utterance)``.
    rate : Estimate
        Syllables/min over the group (total syllables over total duration).
    start, end : float
        First start and last end (s, in each video's own time).
    syllables : int
    gestures : dict of str to tuple of Gesture
        Accepted opening gestures per region.
    """

    label: str
    utterances: tuple
    rate: Estimate
    start: float
    end: float
    syllables: int
    gestures: dict = field(default_factory=dict)


def _group_rate(utts, fps=30.0):
    syl = sum(u.syllables for _, u in utts)
    dur = sum(u.end - u.start for _, u in utts)
    rate = 60.0 * syl / dur
    rates = np.array([u.rate for _, u in utts])
    # spread between utterances, or (one utterance) a frame of timing error at each end
    timing = rate * math.sqrt(2.0) / (fps * dur)
    spread = float(rates.std(ddof=1) / math.sqrt(rates.size)) if rates.size > 1 else 0.0
    # syllables counted in the audio: a random error per utterance (COUNT_SD, which the spread
    # between utterances also holds, so the larger of the two is taken) and a systematic one common
    # to them all (COUNT_BIAS_SD); a count given or from a transcript has neither
    counted = [u.syllables for _, u in utts if u.source == "audio"]
    count = rate * math.sqrt(sum(((COUNT_SD_SHORT if n <= 6 else COUNT_SD) * n) ** 2 for n in counted)) / syl
    bias = rate * COUNT_BIAS_SD * sum(counted) / syl
    sd = max(spread, timing, count)
    # where the acoustic edges lie against the syllables (EDGE_SD_SYLLABLES at each end of each
    # utterance, the same for every utterance): a systematic error added to the random ones
    edge = rate * math.sqrt(2.0) * EDGE_SD_SYLLABLES * len(utts) / syl
    return Estimate.normal(rate, math.sqrt(sd ** 2 + edge ** 2 + bias ** 2))


def group_utterances(utterances, *, jump=RATE_JUMP, fps=30.0):
    """Group utterances ``(video index, Utterance)`` by rate.

    Sorted by rate, a new group starts where an utterance's rate exceeds the
    previous one's by more than ``jump`` (a factor). Utterances that all carry a
    ``group`` are grouped by it instead, the groups ordered by their mean rate.

    Returns
    -------
    list of tuple of (int, Utterance)

    Examples
    --------
    >>> from lipcal.rate import Utterance
    >>> u = [Utterance(0, 5, 14, 168, "audio"), Utterance(6, 10, 14, 210, "audio"),
    ...      Utterance(11, 14, 14, 280, "audio"), Utterance(15, 18, 14, 290, "audio")]
    >>> [[x.rate for _, x in g] for g in group_utterances([(0, x) for x in u])]
    [[168], [210], [280, 290]]
    """
    items = sorted(utterances, key=lambda vu: vu[1].rate)
    if not items:
        raise NotEnoughDataError("no utterances: no speech was found to measure a rate", found=0, needed=1)
    if all(u.group for _, u in items):
        named = {}
        for vu in items:
            named.setdefault(vu[1].group, []).append(vu)
        groups = sorted(named.values(), key=lambda g: _group_rate(g, fps).mean)
        for a, b in zip(groups, groups[1:]):
            ra, rb = _group_rate(a, fps).mean, _group_rate(b, fps).mean
            if rb < 1.01 * ra:
                raise ParameterError(f"the groups {a[0][1].group!r} and {b[0][1].group!r} have the same rate "
                                     f"({ra:.0f} and {rb:.0f} syllables/min): the model needs distinct rates; "
                                     "give them one group")
        return groups
    groups = [[items[0]]]
    for vu in items[1:]:
        if vu[1].rate > jump * groups[-1][-1][1].rate:
            groups.append([vu])
        else:
            groups[-1].append(vu)
    return groups


def rate_labels(n):
    """Names of ``n`` rate groups, slowest first.

    ``single``; ``slow``, ``fast``; ``slow``, ``habitual``, ``fast``; else ``rate1``, ``rate2``...
    """
    return _LABELS.get(n, tuple(f"rate{i + 1}" for i in range(n)))


def labelled_groups(utterances_by_video, *, fps=30.0):
    """``[(label, members)]``: :func:`group_utterances` over every video, with the groups' names.

    Named by :func:`rate_labels`, or by the ``group`` the utterances were given.
    """
    items = [(vi, u) for vi, utts in enumerate(utterances_by_video) for u in utts]
    raw = group_utterances(items, fps=fps)
    given = [m[0][1].group for m in raw]
    return list(zip(given if all(given) else rate_labels(len(raw)), raw))


def utterance_groups(utterances_by_video, *, fps=30.0):
    """RateGroups (without gestures) from utterances per video, grouped by rate."""
    return [RateGroup(label=lab, utterances=tuple(m), rate=_group_rate(m, fps), start=min(u.start for _, u in m),
                      end=max(u.end for _, u in m), syllables=sum(u.syllables for _, u in m), gestures={})
            for lab, m in labelled_groups(utterances_by_video, fps=fps)]


def group_gestures(groups, gesture_fits, utterances_by_video):
    """Each rate group's gestures, per region: those of its own utterances.

    Parameters
    ----------
    groups : sequence of RateGroup
        From :func:`utterance_groups` over ``utterances_by_video``.
    gesture_fits : sequence of dict
        Per video, ``{region: GestureFit}`` (:func:`lipcal.gestures.fit_lips`).
    utterances_by_video : sequence of sequence of Utterance

    Returns
    -------
    dict
        ``{(group label, region): tuple of Gesture}`` (with ``utterance`` set,
        :func:`lipcal.gestures.assign_utterances`): the ``fallback_gestures`` of
        :func:`fit_trajectories`.

    Examples
    --------
    >>> import numpy as np
    >>> from lipcal.model import viscoelastic as ve
    >>> from lipcal.gestures import fit_lips
    >>> from lipcal.rate import Utterance
    >>> t = np.arange(0, 2.0, 1 / 60)
    >>> def lip(s):
    ...     return s * (ve.step_response(t - 0.3, xi=0.35, wn=30.0) - ve.step_response(t - 1.1, xi=0.35, wn=30.0))
    >>> fits = fit_lips(t, lip(2.0), lip(6.0))
    >>> utts = (Utterance(0.25, 1.5, 3, 144.0, "given"),)
    >>> groups = utterance_groups([utts], fps=60.0)
    >>> got = group_gestures(groups, [fits], [utts])
    >>> [(g.kind, g.utterance, round(g.s, 2)) for g in got[(groups[0].label, "lower_lip")]]
    [('opening', 0, 6.0), ('closing', 0, -6.0)]
    """
    from ..gestures import assign_utterances

    out = {}
    for g in groups:
        for r in REGIONS:
            sel = []
            for vi in sorted({v for v, _ in g.utterances}):
                utts = list(utterances_by_video[vi])
                wanted = {utts.index(u) for v, u in g.utterances if v == vi}
                sel += [x for x in assign_utterances(gesture_fits[vi][r].gestures, utts) if x.utterance in wanted]
            out[(g.label, r)] = tuple(sel)
    return out


def groups_with_gestures(gestures_by_video, utterances_by_video, *, fps=30.0, min_gestures=MIN_GESTURES):
    """RateGroups with their opening gestures; groups with too few gestures are dropped (with a warning)."""
    from ..gestures import assign_utterances

    groups, warnings, counts = [], [], []
    raw = labelled_groups(utterances_by_video, fps=fps)
    for lab, members in raw:
        gests = {}
        for r in REGIONS:
            sel = []
            for vi in {v for v, _ in members}:
                utts = list(utterances_by_video[vi])
                wanted = {utts.index(u) for v, u in members if v == vi}
                assigned = assign_utterances(gestures_by_video[vi].get(r, ()), utts)
                sel += [g for g in assigned if g.utterance in wanted and g.kind == "opening" and g.s > 0
                        and g.v > 0]
            gests[r] = tuple(sel)
        n = min(len(v) for v in gests.values())
        counts.append(n)
        g = RateGroup(label=lab, utterances=tuple(members), rate=_group_rate(members, fps),
                      start=min(u.start for _, u in members), end=max(u.end for _, u in members),
                      syllables=sum(u.syllables for _, u in members), gestures=gests)
        if n < min_gestures:
            warnings.append(f"rate group {lab} ({g.rate.mean:.0f} syllables/min) has {n} opening gestures "
                            f"in a region; {min_gestures} are needed: left out")
            continue
        groups.append(g)
    if not groups:
        found = max(counts) if counts else 0
        raise NotEnoughDataError(
            f"too few gestures: the best rate group has {found} opening gestures per lip region, "
            f"{min_gestures} are needed; record longer speech (a few sentences per rate) or check the tracking",
            found=found, needed=min_gestures)
    if len(groups) < len(raw) and not all(u.group for g in groups for _, u in g.utterances):
        groups = [RateGroup(label=lab, utterances=g.utterances, rate=g.rate, start=g.start, end=g.end,
                            syllables=g.syllables, gestures=g.gestures)
                  for lab, g in zip(rate_labels(len(groups)), groups)]
    return groups, warnings
