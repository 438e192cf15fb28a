"""Population priors over a corpus: an empirical-Bayes normal-normal model per parameter.

Each speaker's fit gives, per region and parameter, a posterior summarised by
its mean and 95% interval. On a transformed scale ``y = g(theta)`` (``log``
for the positive parameters ``xi, wn, s_ref, v_ref``; identity for the force
slope, which may be of either sign) the model is

    y_i | theta_i ~ N(theta_i, se_i^2),    theta_i ~ N(mu, tau^2),

with ``se_i`` = the speaker's 95% interval width on that scale / (2 * 1.96).
``mu`` and ``tau`` are estimated by restricted maximum likelihood (REML,
less biased toward ``tau = 0`` than plain ML with few speakers) from the
marginal ``y_i ~ N(mu, se_i^2 + tau^2)``; each speaker's pooled estimate is
the normal posterior ``(1 - B_i) y_i + B_i mu`` with ``B_i = se_i^2 /
(se_i^2 + tau^2)`` and variance ``(1 - B_i) se_i^2 + B_i^2 Var(mu_hat)`` (the
second term: the population mean is itself estimated, Morris 1983).

Assumptions (stated, not checked beyond the interval symmetry): each
speaker's posterior is roughly normal on the transformed scale; speakers are
exchangeable draws from one population; parameters are pooled one at a time
(their posterior correlations are ignored); the within-speaker intervals are
taken as known. A speaker with a wide interval (little data) moves most
toward ``mu``; ``narrowing = 1 - pooled sd / own sd``.

Examples
--------
>>> rows = [("s%d" % i, "lower_lip", "xi", m, m * 0.9, m * 1.1) for i, m in enumerate([0.3, 0.32, 0.28, 0.31])]
>>> rows.append(("weak", "lower_lip", "xi", 0.4, 0.2, 0.8))
>>> pop = PopulationModel().fit(rows)
>>> round(pop.mu_[("lower_lip", "xi")], 2)
0.3
>>> mean, lo, hi, narrowing = pop.pooled_[("weak", "lower_lip", "xi")]
>>> mean < 0.4 and narrowing > 0.5
True
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from .errors import NotEnoughDataError, NotFittedError, ParameterError
from .speaker_results import SUMMARY_PARAMETERS, is_finished, speaker_values

__all__ = ["LOG_PARAMETERS", "MIN_SPEAKERS", "PopulationModel", "speaker_table"]

LOG_PARAMETERS = ("xi", "wn", "s_ref", "v_ref")
"""Parameters pooled on the log scale (positive); others (the force slope) on their own scale."""

MIN_SPEAKERS = 3
"""Fewest speakers with an interval for a parameter to be pooled."""

_Z = 1.959964


def speaker_table(jobs, outdir):
    """Rows ``(speaker, region, parameter, mean, lo, hi)`` of every finished speaker in ``outdir``."""
    rows = []
    for job in jobs:
        folder = Path(outdir) / job.speaker
        if not is_finished(folder):
            continue
        vals, _, _ = speaker_values(json.loads((folder / "profile.json").read_text("utf-8")))
        for (r, p), v in sorted(vals.items()):
            if p in SUMMARY_PARAMETERS and v is not None:
                rows.append((job.speaker, r, p, *v))
    return rows


def _transform(p, x):
    return np.log(x) if p in LOG_PARAMETERS else np.asarray(x, dtype=float)


def _back(p, y):
    return np.exp(y) if p in LOG_PARAMETERS else y


def _reml(y, se2):
    def nll(log_tau):
        v = se2 + math.exp(2 * log_tau)
        w = 1.0 / v
        mu = np.sum(w * y) / np.sum(w)
        return 0.5 * (np.sum(np.log(v)) + math.log(np.sum(w)) + np.sum(w * (y - mu) ** 2))

    spread = float(np.std(y)) + float(np.sqrt(np.mean(se2))) + 1e-12
    res = minimize_scalar(nll, bounds=(math.log(spread) - 12, math.log(spread) + 3), method="bounded")
    tau = math.exp(res.x)
    w = 1.0 / (se2 + tau**2)
    return float(np.sum(w * y) / np.sum(w)), tau, float(1.0 / np.sum(w))


class PopulationModel:
    """Population mean and spread of each parameter, and every speaker's pooled estimate.

    Parameters
    ----------
    min_speakers : int
        Fewest speakers per parameter (default :data:`MIN_SPEAKERS`).

    Attributes
    ----------
    mu_, tau_ : dict
        ``{(region, parameter): value}`` on the transformed scale's back-transform for ``mu_``
        (the population median for log parameters) and on the transformed scale for ``tau_``
        (a log-scale sd for the log parameters).
    pooled_ : dict
        ``{(speaker, region, parameter): (mean, lo, hi, narrowing)}``.
    n_speakers_ : dict
        ``{(region, parameter): n}``.
    """

    def __init__(self, *, min_speakers=MIN_SPEAKERS):
        self.min_speakers = min_speakers

    def fit(self, rows):
        """Fit from rows ``(speaker, region, parameter, mean, lo, hi)``; returns self.

        Raises
        ------
        NotEnoughDataError
            No parameter has ``min_speakers`` speakers with an interval.
        """
        if not isinstance(self.min_speakers, int) or self.min_speakers < 2:
            raise ParameterError(f"min_speakers must be an integer >= 2, got {self.min_speakers!r}")
        groups = {}
        for row in rows:
            spk, r, p, m, lo, hi = row
            if not all(math.isfinite(float(x)) for x in (m, lo, hi)) or not lo <= m <= hi:
                raise ParameterError(f"speaker {spk} {r}.{p}: need finite mean inside [lo, hi], got {m}, [{lo}, {hi}]")
            if p in LOG_PARAMETERS and lo <= 0:
                raise ParameterError(f"speaker {spk} {r}.{p}: must be positive, got interval [{lo}, {hi}]")
            if hi > lo:
                groups.setdefault((r, p), []).append((spk, float(m), float(lo), float(hi)))
        self.mu_, self.tau_, self.pooled_, self.n_speakers_ = {}, {}, {}, {}
        for key, items in groups.items():
            if len(items) < self.min_speakers:
                continue
            _, p = key
            y = np.array([_transform(p, m) for _, m, _, _ in items], dtype=float)
            width = np.array([_transform(p, hi) - _transform(p, lo) for _, _, lo, hi in items], dtype=float)
            se2 = (width / (2 * _Z)) ** 2
            mu, tau, var_mu = _reml(y, se2)
            self.mu_[key], self.tau_[key], self.n_speakers_[key] = float(_back(p, mu)), tau, len(items)
            B = se2 / (se2 + tau**2)
            post_mean = (1 - B) * y + B * mu
            post_sd = np.sqrt((1 - B) * se2 + B**2 * var_mu)
            for (spk, *_), pm, ps, s2 in zip(items, post_mean, post_sd, se2):
                narrowing = float(max(0.0, 1.0 - ps / math.sqrt(s2)))
                self.pooled_[(spk, *key)] = (float(_back(p, pm)), float(_back(p, pm - _Z * ps)),
                                             float(_back(p, pm + _Z * ps)), narrowing)
        if not self.mu_:
            raise NotEnoughDataError(f"population priors need at least {self.min_speakers} fitted speakers with "
                                     "intervals per parameter; fit more speakers first",
                                     found=max((len(v) for v in groups.values()), default=0),
                                     needed=self.min_speakers)
        return self

    def _check(self):
        if not hasattr(self, "mu_"):
            raise NotFittedError("this PopulationModel is not fitted yet; call fit(rows) first")

    def summary(self):
        """``[{region, parameter, n, mu, tau, scale}]``: the population, one dict per parameter."""
        self._check()
        return [{"region": r, "parameter": p, "n": self.n_speakers_[(r, p)], "mu": self.mu_[(r, p)],
                 "tau": self.tau_[(r, p)], "scale": "log" if p in LOG_PARAMETERS else "linear"}
                for r, p in sorted(self.mu_)]
