r"""The posterior of a speaker's lip parameters, by emcee.

Given, per lip region and per measured rate ``R_k``, the mean displacement
``s`` and mean speed ``v`` of the region's opening gestures (with their
standard errors) and the damping ratio identified from the trajectories
(:mod:`lipcal.identify`), :func:`infer` samples the posterior of

* per region: the damping ratio ``xi``, the displacement ``s_ref`` and speed
  ``v_ref`` at the reference rate, and the force-per-mass/rate relation
  (:mod:`lipcal.model.force`): lower lip linear, ``a(R) = a_ref (1 + b (R - R_ref))``;
  upper lip piecewise linear, relative slopes ``b_low``, ``b_high`` either side
  of a knee ``R2`` (a parameter), where three or more rates can show the knee (with
  two rates it is linear, as the lower lip). ``a_ref = F(R_ref)/m`` follows from
  ``(s_ref, v_ref, xi)`` by eq. 11, so the three agree exactly. Only ``F/m``
  is identifiable (docs/model.md#identifiability): no mass, no force;
* the speed share ``lambda`` of :mod:`lipcal.model.strategy`, shared by the regions;
* (not sampled) a per-region spread ``tau_xi`` of the damping ratio
  identified at the different rates, beyond their white-noise standard errors
  (model misfit): estimated beforehand by the DerSimonian-Laird moment estimator
  (never below ``xi_spread_floor``) and added to each rate's variance.

Predictions at each rate follow :func:`lipcal.model.strategy.kinematics` exactly:
``v = v_ref**lambda * v_ka(R)**(1 - lambda)`` with ``v_ka`` the speed that keeps
``s_ref`` (eq. 11), ``s`` from eq. 12.

Priors (stated; all independent)
--------------------------------
=================== ============================================================
``lambda``           uniform on [0, 1]
``xi``               uniform on [0.02, 0.98] (underdamped, eq. 4)
``s_ref``            log-uniform on [0.2, 30] mm
``v_ref``            log-uniform on [2, 1000] mm/s
``b``                lower lip's relative slope ``(da/dR)/a_ref``: normal, mean
                     0.003, sd 0.003 per syllable/min (lip EMG grows with rate,
                     Wohlert & Hammen 2000; the default profile's 0.2-0.4%)
``d_low, d_high``    upper lip's relative change of ``a`` from ``R_ref`` to each
                     end of the valid range: the same slope prior carried over
                     that distance (normal, mean ``0.003 (R - R_ref)``, sd
                     ``0.003 |R - R_ref|``); the two slopes follow from them and
                     the knee. Sampling these instead of the slopes keeps the
                     posterior of the knee, which three rates barely inform, from
                     twisting the slopes into a ridge the sampler crawls along.
``knee``             normal, mean 200, sd 40 syllables/min (the default profile's
                     knee with twice its spread), truncated to the valid range
=================== ============================================================

``a(R) > 0`` over the whole valid range is required of every sample.
Intervals are central 95% intervals, except for the bounded ``lambda``:
there the highest-density 95% interval (densest of 40 histogram bins on
[0, 1]), which reaches the bound when the density rises towards it (a speaker
who keeps speed exactly has ``lambda = 1``, which no central interval contains).

Noise model
-----------
``(log s_k, log v_k)`` of each region at each rate is bivariate Student-t with
``n_k - 2`` degrees of freedom around the prediction, scaled by the sample
covariance of the mean times ``(n_k - 1) / (n_k - 2)`` (the gestures' own
spread; Student-t because that covariance is itself estimated from ``n_k``
gestures, with Hotelling's T^2 for its degrees of freedom): log-normal errors on
``s`` and ``v`` per rate, correlated as they are. The damping ratio identified at
rate ``k`` is normal around ``xi`` with variance ``se_k^2 + tau_xi^2``.

Measurement gain (``gain_sd > 0``): a displacement in millimetres is the
tracked pixels times a scale, and both carry a multiplicative error that is the
same for every gesture of a region at every rate (an assumed mouth width is
about 7% off for a given person, :mod:`lipcal.gestures`; an optical-flow
tracker follows the lip's texture with a gain slightly off 1). Gesture-to-gesture
scatter cannot reveal it and more gestures do not shrink it. Each region's
measured ``s`` and ``v`` are therefore the model's times ``exp(gamma)``, with
``gamma = <region>.log_gain`` sampled under a normal prior of sd ``gain_sd``:
the intervals of ``s`` and ``v`` (and ``F/m``) include it; ``wn``, ``xi`` and the
rate elasticities (the strategy), which depend on ratios, do not.

Per-rate offset (``offset_sd > 0``): the steps at each rate come from an
estimator whose systematic error depends on the rate (how much of each gesture
lip contact hides, whether the pooled or the gesture-by-gesture fit measured
it): a log error ``delta_k`` common to ``s_k`` and ``v_k``, normal with sd
``offset_sd`` and independent between rates, marginalised by adding
``offset_sd^2`` to every element of the rate's 2x2 scale matrix. It leaves
``v_k / s_k`` (``wn``) as the data give it and widens the rate elasticities.

Per-rate speed error (``speed_sd > 0``): ``v = s / (T/4)`` takes the period from the
gesture fits' dynamics, and at a few frames per period those carry a systematic
error at each rate that more gestures do not shrink: a log error ``epsilon_k`` on
``v_k`` alone (so on ``v_k / s_k``, which sets ``wn``), normal with sd ``speed_sd`` and
independent between rates and regions, marginalised by adding ``speed_sd^2`` to the
``log v`` variance of the rate's scale matrix.

Convergence (emcee's advice)
----------------------------
The chain runs in blocks until it is at least 50 integrated autocorrelation
times long and the estimate of ``tau`` moved by less than 5% over the last
block; burn-in is ``2 max(tau)``, thinning ``min(tau) / 2``. If ``max_steps`` is
reached first, :class:`~lipcal.errors.ConvergenceError` carries ``tau`` and says
what to try. The run is deterministic given ``seed``.

Strategy
--------
From the posterior, the elasticities of ``v`` and ``s`` with respect to rate
over the measured span, ``e_v = d log v / d log R`` (and ``e_s``), are compared
with a region of practical equivalence ``|e| < rope`` (default 0.1: a doubling
of the rate changes the quantity by less than 7%). Each posterior sample is
classed keep_velocity (``|e_v| < rope <= |e_s|``), keep_amplitude
(``|e_s| < rope <= |e_v|``), mixed (both outside) or flat (both inside: the force
hardly changes with rate), pooled over the regions; the label is the most probable of the first
three, and the probabilities are the evidence. With a single rate nothing of
this is identifiable: the label is ``"undetermined"`` and no slope is sampled.

Examples
--------
Gestures of the default speaker at one rate (a fit at three rates works the
same way and also gives the strategy; see ``tests/test_infer.py``):

>>> from lipcal.profile import default_profile
>>> obs = observations_from_profile(default_profile(), [190], n=20)
>>> post = infer(obs, seed=1)
>>> post.strategy.label
'undetermined'
>>> bool(post.converged and post.n_steps >= 50 * post.tau.max())
True
>>> post.estimates["lower_lip.xi"].contains(0.35), post.estimates["lower_lip.v_ref"].contains(110.0)
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ConvergenceError, NotEnoughDataError, ParameterError
from .model import viscoelastic as ve
from .profile import Estimate

__all__ = ["Observation", "StrategyDecision", "Posterior", "infer", "predict_kinematics",
           "observations_from_profile", "sample_prior_profile", "classify_strategy",
           "PRIOR_SLOPE_MEAN", "PRIOR_SLOPE_SD", "KNEE_PRIOR", "ROPE", "POSTERIOR_FORMAT"]

POSTERIOR_FORMAT = "lipcal-posterior/1"
"""The ``format`` of :meth:`Posterior.to_arrays` (a new number where the arrays change meaning)."""

PRIOR_SLOPE_MEAN = 0.003
PRIOR_SLOPE_SD = 0.003
ROPE = 0.1
KNEE_PRIOR = (200.0, 40.0)
_LOG_S_BOUNDS = (np.log(0.2), np.log(30.0))
_LOG_V_BOUNDS = (np.log(2.0), np.log(1000.0))


# ----------------------------------------------------------------- data
def _between_rate_spread(x, se):
    """DerSimonian-Laird estimate of the spread of ``x`` beyond its standard errors."""
    x, se = np.asarray(x, dtype=float), np.asarray(se, dtype=float)
    if x.size < 2:
        return 0.0
    w = 1.0 / se**2
    mean = np.sum(w * x) / np.sum(w)
    q = np.sum(w * (x - mean) ** 2)
    denom = np.sum(w) - np.sum(w**2) / np.sum(w)
    return float(np.sqrt(max(0.0, (q - (x.size - 1)) / denom))) if denom > 0 else 0.0


@dataclass(frozen=True)
class Observation:
    """What the gestures of one region at one rate say.

    Attributes
    ----------
    region : str
        ``upper_lip``, ``lower_lip`` (others are treated like the lower lip).
    rate : float
        Speech rate (syllables/min).
    s, v : float
        Mean displacement (mm) and mean speed (mm/s) of the opening gestures.
    s_se, v_se : float
        Their standard errors (mm, mm/s).
    n : int
        Number of gestures (the Student-t has ``n - 2`` degrees of freedom).
    corr : float
        Correlation of the errors of ``s`` and ``v`` (in [-1, 1]).
    xi, xi_se : float, optional
        Damping ratio identified at this rate and its standard error.
    label : str, optional
        Name of the rate group (``slow``...).
    """

    region: str
    rate: float
    s: float
    v: float
    s_se: float
    v_se: float
    n: int
    corr: float = 0.0
    xi: float | None = None
    xi_se: float | None = None
    label: str | None = None

    def __post_init__(self):
        for name in ("rate", "s", "v", "s_se", "v_se"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not np.isfinite(value) or value <= 0:
                raise ParameterError(f"observation {name} must be a positive finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if int(self.n) < 3:
            raise NotEnoughDataError(f"an observation needs at least 3 gestures to have an error, got {self.n}",
                                     found=int(self.n), needed=3)
        object.__setattr__(self, "n", int(self.n))
        if not -1.0 <= float(self.corr) <= 1.0:
            raise ParameterError(f"corr must be in [-1, 1], got {self.corr!r}")
        object.__setattr__(self, "corr", float(np.clip(self.corr, -0.999, 0.999)))
        if (self.xi is None) != (self.xi_se is None):
            raise ParameterError("give xi and xi_se together, or neither")
        if self.xi is not None:
            if not (0 < self.xi < 1 and np.isfinite(self.xi)) or not (self.xi_se > 0 and np.isfinite(self.xi_se)):
                raise ParameterError(f"xi must be in (0, 1) and xi_se > 0, got {self.xi!r}, {self.xi_se!r}")
            object.__setattr__(self, "xi", float(self.xi))
            object.__setattr__(self, "xi_se", float(self.xi_se))

    @classmethod
    def from_gestures(cls, region, rate, s, v, *, xi=None, xi_se=None, label=None):
        """Summarise gesture arrays ``s`` and ``v`` (one value per gesture) into an observation.

        The standard errors and correlation are those of the sample means (delta
        method for ``log`` of the mean).
        """
        s = np.asarray(s, dtype=float)
        v = np.asarray(v, dtype=float)
        if s.shape != v.shape or s.ndim != 1:
            raise ParameterError("s and v must be 1-D arrays of the same length")
        if s.size < 3:
            raise NotEnoughDataError(f"{region} at {rate:.0f} syllables/min has {s.size} gesture(s); "
                                     "at least 3 are needed", found=int(s.size), needed=3)
        if np.any(~np.isfinite(s)) or np.any(~np.isfinite(v)) or np.any(s <= 0) or np.any(v <= 0):
            raise ParameterError("gesture s and v must be positive finite numbers")
        ms, mv = s.mean(), v.mean()
        c = np.cov(np.vstack([s / ms, v / mv]), ddof=1) / s.size
        # a floor of 0.1% keeps a degenerate (noise-free) sample usable
        sd_s, sd_v = np.sqrt(max(c[0, 0], 1e-6)), np.sqrt(max(c[1, 1], 1e-6))
        corr = float(np.clip(c[0, 1] / (sd_s * sd_v), -0.999, 0.999)) if c[0, 0] > 0 and c[1, 1] > 0 else 0.0
        return cls(region=region, rate=float(rate), s=float(ms), v=float(mv), s_se=float(sd_s * ms),
                   v_se=float(sd_v * mv), n=int(s.size), corr=corr, xi=xi, xi_se=xi_se, label=label)


def observations_from_profile(profile, rates, *, n=20, spread=0.15, speed_noise=0.05, xi_se=0.01, gain_sd=0.0,
                              offset_sd=0.0, xi_spread=0.0, speed_spread=0.0, rng=None):
    """Observations of every region of ``profile`` at ``rates``, from its kinematics.

    Without ``rng`` the means are exact (the profile's kinematics) with the
    standard errors ``n`` gestures of that spread would give. With a generator,
    ``n`` gestures per region and rate are drawn: steps ``s_i`` log-normal around
    ``s`` (relative spread ``spread``, mean ``s``: the synthesizer's targets vary
    from syllable to syllable), speeds ``v_i = v s_i / s`` (same ``wn`` at one
    rate) times a log-normal measurement error ``speed_noise``, and the damping
    ratio identified with error ``xi_se``; they are summarised by
    :meth:`Observation.from_gestures`. With ``gain_sd > 0`` every ``s_i`` and
    ``v_i`` of a region is also multiplied by one log-normal measurement gain
    ``exp(N(0, gain_sd))`` drawn per region (the error :func:`infer`'s
    ``gain_sd`` allows for), and with ``offset_sd > 0`` those of one rate by a
    further ``exp(N(0, offset_sd))`` drawn per region and rate, and with
    ``speed_spread > 0`` the ``v_i`` of one region and rate by ``exp(N(0, speed_spread))``
    (the error :func:`infer`'s ``speed_sd`` allows for). A fit to them is a
    calibration test.

    Parameters
    ----------
    profile : lipcal.profile.Profile
    rates : sequence of float
    n : int
        Gestures per region and rate.
    spread, speed_noise : float
        Relative spread of the steps and relative error of the speeds.
    xi_se : float
        Standard error of the identified damping ratio.
    gain_sd, offset_sd : float
        Sd of the log measurement gain per region and of the per-rate log
        offset (drawn only with ``rng``).
    xi_spread : float
        Sd of a per-rate error of the identified damping ratio beyond ``xi_se``
        (drawn only with ``rng``; the reported standard error stays ``xi_se``).
    speed_spread : float
        Sd of a per-region, per-rate log error of the speeds alone (drawn only
        with ``rng``).
    rng : numpy.random.Generator, optional

    Examples
    --------
    >>> from lipcal.profile import default_profile
    >>> obs = observations_from_profile(default_profile(), [190], n=25)
    >>> [(o.region, round(o.s, 3)) for o in obs]
    [('upper_lip', 3.0), ('lower_lip', 6.0)]
    """
    out = []
    for name in profile.region_names:
        xi = profile.region(name).xi.mean
        gain = float(np.exp(rng.normal(0.0, gain_sd))) if (rng is not None and gain_sd > 0) else 1.0
        for rate in rates:
            k = profile.kinematics(name, rate, extrapolate=True)
            if rng is None:
                se = spread / np.sqrt(n)
                se_v = np.hypot(spread, speed_noise) / np.sqrt(n)
                rho = spread / np.hypot(spread, speed_noise)
                out.append(Observation(region=name, rate=float(rate), s=float(k.s), v=float(k.v),
                                       s_se=se * k.s, v_se=se_v * k.v, n=n, corr=rho, xi=xi, xi_se=xi_se))
                continue
            ratio = np.exp(rng.normal(-0.5 * spread**2, spread, n))
            off = gain * (float(np.exp(rng.normal(0.0, offset_sd))) if offset_sd > 0 else 1.0)
            s_i = off * k.s * ratio
            v_i = off * k.v * ratio * np.exp(rng.normal(-0.5 * speed_noise**2, speed_noise, n))
            if speed_spread > 0:
                v_i = v_i * float(np.exp(rng.normal(0.0, speed_spread)))
            x = float(np.clip(xi + rng.normal(0, np.hypot(xi_se, xi_spread)), 0.01, 0.99))
            out.append(Observation.from_gestures(name, float(rate), s_i, v_i, xi=x, xi_se=xi_se))
    return tuple(out)


def classify_strategy(e_v, e_s, *, rope=ROPE):
    """The strategy class of elasticities ``d log v / d log R`` and ``d log s / d log R``.

    Examples
    --------
    >>> classify_strategy(0.01, -0.5), classify_strategy(0.3, 0.0), classify_strategy(0.2, -0.3)
    ('keep_velocity', 'keep_amplitude', 'mixed')
    """
    fv, fs = abs(e_v) < rope, abs(e_s) < rope
    if fv and not fs:
        return "keep_velocity"
    if fs and not fv:
        return "keep_amplitude"
    if not fv and not fs:
        return "mixed"
    return "flat"


def sample_prior_profile(rng, *, rates=(117.0, 190.0, 286.0), reference_rate=None, max_tries=1000):
    """A synthetic speaker drawn from :func:`infer`'s prior, as a :class:`~lipcal.profile.Profile`.

    ``lambda``, the force slopes and the knee are drawn from the stated priors;
    ``xi`` (0.15-0.6), ``s_ref`` (upper lip 1.5-4 mm, lower lip 3-9 mm, log-uniform)
    and ``wn`` at the reference rate (20-50 rad/s) from plausible sub-ranges of
    their broad priors (the data decide them, the prior barely matters). Draws
    that eq. 12 cannot realise over the valid range are rejected.

    Parameters
    ----------
    rng : numpy.random.Generator
    rates : sequence of float
        The measured rates; the valid range is their span.
    reference_rate : float, optional
        Default: the middle rate.

    Examples
    --------
    >>> import numpy as np
    >>> p = sample_prior_profile(np.random.default_rng(3))
    >>> p.region("upper_lip").force_block["model"], p.strategy.label in ("keep_velocity", "keep_amplitude", "mixed")
    ('piecewise_linear', True)
    """
    from .errors import LipcalError
    from .profile import Profile, default_profile

    rates = sorted(float(r) for r in rates)
    lo, hi = rates[0], rates[-1]
    ref = float(reference_rate) if reference_rate is not None else rates[len(rates) // 2]
    base = default_profile().to_dict()
    for _ in range(max_tries):
        lam = float(rng.uniform(0, 1))
        regions = {}
        for name, (s_lo, s_hi) in (("upper_lip", (1.5, 4.0)), ("lower_lip", (3.0, 9.0))):
            xi = float(rng.uniform(0.15, 0.6))
            s_ref = float(np.exp(rng.uniform(np.log(s_lo), np.log(s_hi))))
            wn = float(rng.uniform(20, 50))
            v_ref = 2 * s_ref * wn * np.sqrt(1 - xi**2) / np.pi
            a_ref = ve.force_per_mass_from_gesture(s=s_ref, v=v_ref, xi=xi)
            if name == "upper_lip":
                knee = float(rng.normal(*KNEE_PRIOR))
                while not lo <= knee <= hi:
                    knee = float(rng.normal(*KNEE_PRIOR))
                d_lo = float(rng.normal(PRIOR_SLOPE_MEAN * (lo - ref), PRIOR_SLOPE_SD * abs(lo - ref)))
                d_hi = float(rng.normal(PRIOR_SLOPE_MEAN * (hi - ref), PRIOR_SLOPE_SD * abs(hi - ref)))
                slopes = _piecewise_slopes(np.r_[knee], np.r_[d_lo], np.r_[d_hi], ref, lo, hi)
                b_lo, b_hi, k_rel = (float(np.ravel(x)[0]) for x in slopes)
                force = {"model": "piecewise_linear", "knee": knee, "at_knee": a_ref * k_rel,
                         "slope_low": b_lo * a_ref, "slope_high": b_hi * a_ref, "valid_range": [lo, hi]}
            else:
                b = float(rng.normal(PRIOR_SLOPE_MEAN, PRIOR_SLOPE_SD))
                force = {"model": "linear", "slope": b * a_ref, "intercept": a_ref * (1 - b * ref),
                         "valid_range": [lo, hi]}
            regions[name] = {"xi": xi, "wn": wn, "s_ref": s_ref, "v_ref": v_ref, "force": force}
        data = dict(base)
        data["name"] = "speaker drawn from lipcal.infer's prior"
        data.pop("sources", None)
        data["model"] = {"alpha": ve.DEFAULT_ALPHA, "reference_rate": ref, "eq12": "corrected"}
        data["regions"] = {
            name: {**{k: Estimate.exact(r[k]).to_dict() for k in ("xi", "wn", "s_ref", "v_ref")},
                   "force": {k: (Estimate.exact(v).to_dict() if k not in ("model", "valid_range") else v)
                             for k, v in r["force"].items()}}
            for name, r in regions.items()}
        data["strategy"] = {"label": "mixed", "speed_share": Estimate.exact(lam).to_dict(),
                            "evidence": {"method": "drawn from the prior"}}
        try:
            prof = Profile.from_dict(data)
            labels = []
            for name in prof.region_names:
                k = prof.kinematics(name, [lo, hi])
                dlr = np.log(hi / lo)
                labels.append(classify_strategy(np.log(k.v[1] / k.v[0]) / dlr, np.log(k.s[1] / k.s[0]) / dlr))
        except LipcalError:
            continue
        label = max(("keep_velocity", "keep_amplitude", "mixed"), key=labels.count)
        if labels.count("flat") > labels.count(label):
            label = "keep_velocity" if lam >= 0.5 else "keep_amplitude"
        data["strategy"]["label"] = label
        return Profile.from_dict(data)
    raise ParameterError("no realisable speaker drawn from the prior; widen the rates")


# ------------------------------------------------------------- physics
def _speed_keep_amplitude(s_ref, a, xi, alpha, unit):
    return np.sqrt(4.0 * s_ref * (1.0 - xi**2) * a / (np.pi**2 * (1.0 + (s_ref / unit) ** 2) ** alpha))


def _displacement(v, a, xi, alpha, unit):
    """Eq. 12 (corrected), vectorised; NaN beyond the speed limit."""
    q = np.pi**2 * v**2 / (4.0 * (1.0 - xi**2) * a) / unit
    if alpha == 0.5:
        with np.errstate(invalid="ignore", divide="ignore"):
            s_u = np.where(q < 1.0, q / np.sqrt(np.maximum(1.0 - q**2, 1e-300)), np.nan)
        return unit * s_u
    if alpha < 0.5:
        hi = np.full_like(q, 1.0)
        for _ in range(200):
            small = hi / (1 + hi**2) ** alpha < q
            if not small.any():
                break
            hi = np.where(small, 2 * hi, hi)
        sup = np.inf
    else:
        s_star = 1.0 / np.sqrt(2.0 * alpha - 1.0) if alpha > 0.5 else np.inf
        sup = s_star / (1 + s_star**2) ** alpha
        hi = np.full_like(q, s_star)
    lo = np.zeros_like(q)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        below = mid / (1 + mid**2) ** alpha < q
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    s_u = 0.5 * (lo + hi)
    return unit * np.where(q < sup, s_u, np.nan)


def _piecewise_slopes(knee, d_lo, d_hi, ref, lo, hi):
    """Relative slopes (b_low, b_high) and a(knee)/a_ref of the piecewise line through
    (lo, 1 + d_lo), (ref, 1), (hi, 1 + d_hi) (in units of a_ref) with its knee at ``knee``."""
    with np.errstate(invalid="ignore", divide="ignore"):
        below = knee <= ref
        # knee below ref: the upper segment holds ref and hi
        b_hi_1 = d_hi / (hi - ref) if hi > ref else np.zeros_like(d_hi)
        k_1 = 1.0 + b_hi_1 * (knee - ref)
        b_lo_1 = np.where(knee > lo, (k_1 - (1.0 + d_lo)) / (knee - lo), b_hi_1)
        # knee above ref: the lower segment holds lo and ref
        b_lo_2 = -d_lo / (ref - lo) if ref > lo else np.zeros_like(d_lo)
        k_2 = 1.0 + b_lo_2 * (knee - ref)
        b_hi_2 = np.where(hi > knee, ((1.0 + d_hi) - k_2) / (hi - knee), b_lo_2)
    return (np.where(below, b_lo_1, b_lo_2), np.where(below, b_hi_1, b_hi_2), np.where(below, k_1, k_2))


def _force(kind, a_ref, rate, ref, params):
    """a(R) per sample: kind 'linear' params (b,), 'piecewise' params (knee, b_low, b_high)."""
    rate = np.asarray(rate, dtype=float)
    if kind == "linear":
        (b,) = params
        return a_ref[..., None] * (1.0 + b[..., None] * (rate - ref))
    knee, b_lo, b_hi = params
    k = knee[..., None]
    # a at the knee, from a_ref at the reference rate on its side of the knee
    at_knee = np.where(ref < knee, a_ref * (1.0 + b_lo * (knee - ref)), a_ref * (1.0 - b_hi * (ref - knee)))
    slope = np.where(rate < k, b_lo[..., None], b_hi[..., None]) * a_ref[..., None]
    return at_knee[..., None] + slope * (rate - k)


def predict_kinematics(*, xi, s_ref, v_ref, share, force_per_mass, alpha=ve.DEFAULT_ALPHA,
                       nonlinear_unit_mm=ve.DEFAULT_NONLINEAR_UNIT_MM):
    """``(s, v, wn)`` under the strategy family, vectorised over samples (NaN where impossible).

    The same formulas as :func:`lipcal.model.strategy.kinematics`, on arrays:
    ``xi``, ``s_ref``, ``v_ref``, ``share`` of shape ``(n,)`` and
    ``force_per_mass`` of shape ``(n, m)`` (``m`` rates).

    Examples
    --------
    >>> import numpy as np
    >>> s, v, wn = predict_kinematics(xi=np.r_[0.35], s_ref=np.r_[6.0], v_ref=np.r_[110.0],
    ...                               share=np.r_[1.0], force_per_mass=np.array([[4000.0]]))
    >>> round(float(v[0, 0]), 6)
    110.0
    """
    xi, s_ref, v_ref, lam = (np.asarray(a, dtype=float)[..., None] for a in (xi, s_ref, v_ref, share))
    a = np.asarray(force_per_mass, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        v_ka = _speed_keep_amplitude(s_ref, a, xi, alpha, nonlinear_unit_mm)
        v = np.exp(lam * np.log(v_ref) + (1.0 - lam) * np.log(v_ka))
        s = _displacement(v, a, xi, alpha, nonlinear_unit_mm)
        s = np.where(lam <= 0.0, s_ref, s)
        wn = np.pi * v / (2.0 * s * np.sqrt(1.0 - xi**2))
    return s, v, wn


# -------------------------------------------------------------- results
@dataclass(frozen=True)
class StrategyDecision:
    """The speaking strategy and its evidence.

    Attributes
    ----------
    label : str
        ``keep_velocity``, ``keep_amplitude``, ``mixed`` or ``undetermined``.
    probabilities : dict
        Posterior probability of each class (``keep_velocity``,
        ``keep_amplitude``, ``mixed``, ``flat``).
    elasticity_v, elasticity_s : dict of str to Estimate
        ``d log v / d log R`` and ``d log s / d log R`` per region.
    rope : float
        Region of practical equivalence of the elasticities.
    note : str
    """

    label: str
    probabilities: dict
    elasticity_v: dict
    elasticity_s: dict
    rope: float
    note: str

    def evidence(self):
        """A JSON-ready evidence block for the profile."""
        return {
            "method": "posterior elasticities of v and s with respect to rate against a region of "
                      "practical equivalence",
            "rope": self.rope,
            "probabilities": {k: float(v) for k, v in self.probabilities.items()},
            "elasticity_v": {k: e.to_dict() for k, e in self.elasticity_v.items()},
            "elasticity_s": {k: e.to_dict() for k, e in self.elasticity_s.items()},
            "note": self.note,
        }


@dataclass(frozen=True)
class Posterior:
    """Posterior samples and their summaries.

    Attributes
    ----------
    names : tuple of str
        Sampled parameter names (``lambda``, ``lower_lip.xi``, ...).
    samples : ndarray, shape (n, len(names))
        Thinned samples after burn-in.
    log_prob : ndarray, shape (n,)
    tau : ndarray
        Integrated autocorrelation time of each parameter (steps).
    acceptance_fraction : float
        Mean acceptance fraction of the walkers.
    n_steps, n_walkers, burn, thin : int
    converged : bool
    reference_rate : float
    valid_range : (float, float)
    rates : tuple of float
        The measured rates.
    regions : tuple of str
    estimates : dict of str to Estimate
        Every sampled and derived quantity: ``<region>.xi``, ``.wn``, ``.s_ref``,
        ``.v_ref``, ``.force_per_mass_ref``, the force coefficients in
        :mod:`lipcal.model.force` terms (``.slope``, ``.intercept``; ``.knee``,
        ``.at_knee``, ``.slope_low``, ``.slope_high``; or ``.value``), ``lambda``.
    at_rates : dict
        ``at_rates[region][i]`` = ``{"s", "v", "wn", "force_per_mass"}`` Estimates at ``rates[i]``.
    strategy : StrategyDecision
    observations : tuple of Observation
    seed : int
    alpha, nonlinear_unit_mm : float
    """

    names: tuple
    samples: np.ndarray = field(repr=False)
    log_prob: np.ndarray = field(repr=False)
    tau: np.ndarray
    acceptance_fraction: float
    n_steps: int
    n_walkers: int
    burn: int
    thin: int
    converged: bool
    reference_rate: float
    valid_range: tuple
    rates: tuple
    regions: tuple
    estimates: dict = field(repr=False)
    at_rates: dict = field(repr=False)
    strategy: StrategyDecision = field(repr=False)
    observations: tuple = field(repr=False)
    seed: int = 0
    alpha: float = ve.DEFAULT_ALPHA
    nonlinear_unit_mm: float = ve.DEFAULT_NONLINEAR_UNIT_MM
    single_rate: bool = False
    gain_sd: float = 0.0
    offset_sd: float = 0.0
    xi_spread_floor: float = 0.0
    speed_sd: float = 0.0

    def column(self, name):
        """The samples of one parameter."""
        try:
            return self.samples[:, self.names.index(name)]
        except ValueError:
            raise ParameterError(f"no parameter {name!r}; the posterior has {', '.join(self.names)}") from None

    def _model(self):
        return _Model(self.observations, self.reference_rate, self.valid_range, self.alpha,
                      self.nonlinear_unit_mm, self.gain_sd, self.offset_sd, self.xi_spread_floor, self.speed_sd)

    def predict(self, region, rates):
        """Posterior samples of ``(s, v, wn, force_per_mass)`` at ``rates``, each ``(n_samples, len(rates))``."""
        return self._model().predict(self.samples, region, np.atleast_1d(np.asarray(rates, dtype=float)))

    def quantities(self):
        """Samples of every reported quantity in natural units (mm, mm/s, rad/s, mm/s^2, syllables/min).

        ``{name: array of shape (n_samples,)}``, named as :attr:`estimates` (``lambda``,
        ``lower_lip.s_ref``, ``upper_lip.knee``, ...) plus the rate elasticities
        ``<region>.elasticity_v`` and ``.elasticity_s``; from these a median and any
        interval can be read (the force slopes are heavy-tailed: their mean and sd say little).

        Examples
        --------
        >>> from lipcal.profile import default_profile
        >>> post = infer(observations_from_profile(default_profile(), [190], n=20), seed=1)
        >>> q = post.quantities()
        >>> bool(abs(float(np.median(q["lower_lip.s_ref"])) - 6.0) < 0.5)
        True
        """
        return _quantities(self._model(), self.samples)

    def to_arrays(self):
        """The posterior as named numpy arrays (:func:`numpy.savez`-ready; :meth:`from_arrays` reads them).

        Everything a later session needs to rebuild this :class:`Posterior` without
        sampling again: the samples and their names, the chain's diagnostics, the
        observations and the model's settings. Strings are unicode arrays, so
        ``numpy.load(..., allow_pickle=False)`` reads them.
        """
        obs = self.observations
        nan = float("nan")
        return {
            "format": np.array(POSTERIOR_FORMAT),
            "names": np.array(self.names, dtype=str),
            "samples": np.asarray(self.samples, dtype=float),
            "log_prob": np.asarray(self.log_prob, dtype=float),
            "tau": np.asarray(self.tau, dtype=float),
            "chain": np.array([self.acceptance_fraction, self.n_steps, self.n_walkers, self.burn, self.thin,
                               self.seed], dtype=float),
            "settings": np.array([self.reference_rate, *self.valid_range, self.alpha, self.nonlinear_unit_mm,
                                  self.gain_sd, self.offset_sd, self.xi_spread_floor, self.speed_sd,
                                  self.strategy.rope], dtype=float),
            "obs_region": np.array([o.region for o in obs], dtype=str),
            "obs_label": np.array([o.label or "" for o in obs], dtype=str),
            "obs_values": np.array([[o.rate, o.s, o.v, o.s_se, o.v_se, o.n, o.corr,
                                     nan if o.xi is None else o.xi, nan if o.xi_se is None else o.xi_se]
                                    for o in obs], dtype=float).reshape(len(obs), 9),
        }

    @classmethod
    def from_arrays(cls, arrays):
        """The :class:`Posterior` of :meth:`to_arrays`, its summaries and strategy computed again from the samples.

        Raises
        ------
        ParameterError
            The arrays are not a lipcal posterior (a key missing, of the wrong shape or format).

        Examples
        --------
        >>> from lipcal.profile import default_profile
        >>> post = infer(observations_from_profile(default_profile(), [117, 190, 286], n=20), seed=1)
        >>> back = Posterior.from_arrays(post.to_arrays())
        >>> back.strategy.label == post.strategy.label, back.estimates["lower_lip.wn"] == post.estimates["lower_lip.wn"]
        (True, True)
        """
        try:
            fmt = str(arrays["format"])
            if fmt != POSTERIOR_FORMAT:
                raise ParameterError(f"format {fmt!r}, not {POSTERIOR_FORMAT!r}")
            names = tuple(str(n) for n in arrays["names"])
            samples = np.asarray(arrays["samples"], dtype=float)
            log_prob = np.asarray(arrays["log_prob"], dtype=float)
            tau = np.asarray(arrays["tau"], dtype=float)
            acc, n_steps, n_walkers, burn, thin, seed = (float(x) for x in arrays["chain"])
            ref, lo, hi, alpha, unit, gain_sd, offset_sd, xi_floor, speed_sd, rope = (
                float(x) for x in arrays["settings"])
            values = np.asarray(arrays["obs_values"], dtype=float)
            regions, labels = list(arrays["obs_region"]), list(arrays["obs_label"])
            if samples.ndim != 2 or samples.shape[1] != len(names) or log_prob.shape != samples.shape[:1] \
                    or tau.shape != (len(names),) or values.shape != (len(regions), 9) or len(labels) != len(regions):
                raise ParameterError("arrays of inconsistent shapes")
            obs = tuple(Observation(region=str(r), rate=v[0], s=v[1], v=v[2], s_se=v[3], v_se=v[4], n=int(v[5]),
                                    corr=v[6], xi=None if np.isnan(v[7]) else v[7],
                                    xi_se=None if np.isnan(v[8]) else v[8], label=str(lab) or None)
                        for r, lab, v in zip(regions, labels, values))
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            raise ParameterError(f"not a lipcal posterior ({type(exc).__name__}: {exc})") from None
        model = _Model(obs, ref, (lo, hi), alpha, unit, gain_sd, offset_sd, xi_floor, speed_sd)
        if model.names != names:
            raise ParameterError(f"not a lipcal posterior: its parameters {', '.join(names)} are not the model's "
                                 f"for its observations ({', '.join(model.names)})")
        est, at_rates, ev, es, classes = _summaries(model, samples)
        decision = _decide(model, ev, es, classes, rope, None if model.single else samples[:, model.idx["lambda"]])
        return cls(names=names, samples=samples, log_prob=log_prob, tau=tau, acceptance_fraction=acc,
                   n_steps=int(n_steps), n_walkers=int(n_walkers), burn=int(burn), thin=int(thin), converged=True,
                   reference_rate=ref, valid_range=(lo, hi), rates=model.rates, regions=model.regions,
                   estimates=est, at_rates=at_rates, strategy=decision, observations=obs, seed=int(seed),
                   alpha=alpha, nonlinear_unit_mm=unit, single_rate=model.single, gain_sd=gain_sd,
                   offset_sd=offset_sd, xi_spread_floor=xi_floor, speed_sd=speed_sd)


# ---------------------------------------------------------------- model
class _Model:
    def __init__(self, observations, reference_rate, valid_range, alpha, unit, gain_sd=0.0, offset_sd=0.0,
                 xi_spread_floor=0.0, speed_sd=0.0):
        self.obs = tuple(observations)
        self.speed_sd = float(speed_sd)
        self.xi_spread_floor = float(xi_spread_floor)
        self.gain_sd = float(gain_sd)
        self.offset_sd = float(offset_sd)
        self.ref = float(reference_rate)
        self.lo, self.hi = (float(x) for x in valid_range)
        self.alpha, self.unit = float(alpha), float(unit)
        self.regions = tuple(dict.fromkeys(o.region for o in self.obs))
        self.rates = tuple(sorted({o.rate for o in self.obs}))
        self.single = len(self.rates) == 1
        # the upper lip's knee (two slopes and where they meet) needs three rates to be seen; with two
        # its force is a line, as the lower lip's
        self.knee = len(self.rates) >= 3
        names = [] if self.single else ["lambda"]
        self.idx = {} if self.single else {"lambda": 0}
        for r in self.regions:
            base = [f"{r}.xi", f"{r}.log_s_ref", f"{r}.log_v_ref"]
            if self.gain_sd > 0:
                base.append(f"{r}.log_gain")
            if self.single:
                force = []
            elif r == "upper_lip" and self.knee:
                force = [f"{r}.knee", f"{r}.d_low", f"{r}.d_high"]
            else:
                force = [f"{r}.b"]
            for n in base + force:
                self.idx[n] = len(names)
                names.append(n)
        self.names = tuple(names)
        self.ndim = len(names)
        # per region: observation arrays
        self.data = {}
        for r in self.regions:
            os_ = [o for o in self.obs if o.region == r]
            rates = np.array([o.rate for o in os_])
            y = np.array([[np.log(o.s), np.log(o.v)] for o in os_])
            ls, lv = np.array([o.s_se / o.s for o in os_]), np.array([o.v_se / o.v for o in os_])
            rho = np.array([o.corr for o in os_])
            cov = np.stack([np.array([[a * a, p * a * b], [p * a * b, b * b]]) for a, b, p in zip(ls, lv, rho)])
            # Hotelling: n (m - mu)' S^-1 (m - mu) ~ 2 (n - 1) / (n - 2) F(2, n - 2), i.e. a bivariate
            # Student-t with n - 2 degrees of freedom and the covariance of the mean times (n - 1) / (n - 2)
            n_g = np.array([o.n for o in os_], dtype=float)
            nu = np.maximum(n_g - 2.0, 1.0)
            cov = cov * (np.maximum(n_g - 1.0, 1.0) / nu)[:, None, None]
            # a systematic error of this rate's step estimate, the same on log s and log v
            cov = cov + self.offset_sd**2 * np.ones((2, 2))[None]
            # a systematic error of this rate's speeds alone (the period the gesture fits read)
            cov = cov + self.speed_sd**2 * np.array([[0.0, 0.0], [0.0, 1.0]])[None]
            icov = np.linalg.inv(cov)
            xi_obs = np.array([o.xi for o in os_ if o.xi is not None])
            xi_se = np.array([o.xi_se for o in os_ if o.xi is not None])
            # at least the stated floor: three rates cannot show a spread the estimator has
            tau_xi = max(_between_rate_spread(xi_obs, xi_se), self.xi_spread_floor) if xi_obs.size else 0.0
            self.data[r] = dict(rates=rates, y=y, icov=icov, nu=nu, xi=xi_obs, xi_se=xi_se,
                                xi_var=xi_se**2 + tau_xi**2, tau_xi=tau_xi)

    def force_kind(self, r):
        if self.single:
            return "constant"
        return "piecewise" if r == "upper_lip" and self.knee else "linear"

    def get(self, theta, name):
        if name.endswith(".b_low") or name.endswith(".b_high"):
            r = name.rsplit(".", 1)[0]
            b_lo, b_hi, _ = _piecewise_slopes(theta[:, self.idx[f"{r}.knee"]], theta[:, self.idx[f"{r}.d_low"]],
                                              theta[:, self.idx[f"{r}.d_high"]], self.ref, self.lo, self.hi)
            return b_lo if name.endswith(".b_low") else b_hi
        return theta[:, self.idx[name]]

    def region_state(self, theta, r, rates, *, with_min=False):
        """xi, s_ref, v_ref, a_ref, a(rates), lambda (and the least a over the valid range)."""
        xi = theta[:, self.idx[f"{r}.xi"]]
        s_ref = np.exp(theta[:, self.idx[f"{r}.log_s_ref"]])
        v_ref = np.exp(theta[:, self.idx[f"{r}.log_v_ref"]])
        with np.errstate(invalid="ignore", divide="ignore"):
            a_ref = np.pi**2 * v_ref**2 * (1 + (s_ref / self.unit) ** 2) ** self.alpha / (4 * (1 - xi**2) * s_ref)
        kind = self.force_kind(r)
        rates = np.asarray(rates, dtype=float)
        if kind == "constant":
            a = np.repeat(a_ref[:, None], rates.size, axis=1)
            lam = np.ones_like(xi)
            a_min = a_ref
        elif kind == "linear":
            b = theta[:, self.idx[f"{r}.b"]]
            a = a_ref[:, None] * (1.0 + b[:, None] * (rates - self.ref))
            lam = theta[:, 0]
            a_min = a_ref * np.minimum(1.0 + b * (self.lo - self.ref), 1.0 + b * (self.hi - self.ref))
        else:
            knee = theta[:, self.idx[f"{r}.knee"]]
            d_lo, d_hi = theta[:, self.idx[f"{r}.d_low"]], theta[:, self.idx[f"{r}.d_high"]]
            b_lo, b_hi, k_rel = _piecewise_slopes(knee, d_lo, d_hi, self.ref, self.lo, self.hi)
            slope = np.where(rates[None] < knee[:, None], b_lo[:, None], b_hi[:, None])
            a = a_ref[:, None] * (k_rel[:, None] + slope * (rates[None] - knee[:, None]))
            lam = theta[:, 0]
            # a piecewise linear function is smallest at an end or at its knee
            a_min = a_ref * np.minimum(np.minimum(1.0 + d_lo, 1.0 + d_hi), k_rel)
        if with_min:
            return xi, s_ref, v_ref, a_ref, a, lam, a_min
        return xi, s_ref, v_ref, a_ref, a, lam

    def predict(self, theta, r, rates, *, with_min=False):
        theta = np.atleast_2d(theta)
        xi, s_ref, v_ref, a_ref, a, lam, a_min = self.region_state(theta, r, rates, with_min=True)
        with np.errstate(invalid="ignore"):
            a_pos = np.where(a > 0, a, np.nan)
        s, v, wn = predict_kinematics(xi=xi, s_ref=s_ref, v_ref=v_ref, share=lam, force_per_mass=a_pos,
                                      alpha=self.alpha, nonlinear_unit_mm=self.unit)
        if with_min:
            return s, v, wn, a, a_min
        return s, v, wn, a

    def log_prior(self, theta):
        lp = np.zeros(theta.shape[0])
        bad = np.zeros(theta.shape[0], bool)
        if not self.single:
            lam = self.get(theta, "lambda")
            bad |= (lam < 0) | (lam > 1)
        for r in self.regions:
            xi = self.get(theta, f"{r}.xi")
            bad |= (xi < ve.XI_BOUNDS[0]) | (xi > ve.XI_BOUNDS[1])
            ls, lv = self.get(theta, f"{r}.log_s_ref"), self.get(theta, f"{r}.log_v_ref")
            bad |= (ls < _LOG_S_BOUNDS[0]) | (ls > _LOG_S_BOUNDS[1])
            bad |= (lv < _LOG_V_BOUNDS[0]) | (lv > _LOG_V_BOUNDS[1])
            if self.gain_sd > 0:
                lp += -0.5 * (self.get(theta, f"{r}.log_gain") / self.gain_sd) ** 2
            kind = self.force_kind(r)
            if kind == "linear":
                b = self.get(theta, f"{r}.b")
                lp += -0.5 * ((b - PRIOR_SLOPE_MEAN) / PRIOR_SLOPE_SD) ** 2
            elif kind == "piecewise":
                knee = self.get(theta, f"{r}.knee")
                bad |= (knee < self.lo) | (knee > self.hi)
                lp += -0.5 * ((knee - KNEE_PRIOR[0]) / KNEE_PRIOR[1]) ** 2
                # the change of F/m from the reference rate to each end of the valid range,
                # with the slope prior's mean and sd carried over that distance
                for n, dist in (("d_low", self.lo - self.ref), ("d_high", self.hi - self.ref)):
                    d = self.get(theta, f"{r}.{n}")
                    if dist == 0:
                        # the reference rate is this end of the range: d has no effect there, and a
                        # proper prior keeps it a harmless free parameter
                        lp += -0.5 * (d / PRIOR_SLOPE_SD) ** 2
                        continue
                    lp += -0.5 * ((d - PRIOR_SLOPE_MEAN * dist) / (PRIOR_SLOPE_SD * abs(dist))) ** 2
        return np.where(bad, -np.inf, lp)

    def log_prob(self, theta):
        theta = np.atleast_2d(theta)
        lp = self.log_prior(theta)
        ok = np.isfinite(lp)
        if not ok.any():
            return lp
        th = theta[ok]
        ll = np.zeros(th.shape[0])
        for r in self.regions:
            d = self.data[r]
            # the force must be positive over the whole valid range, not only at the data
            s, v, _, a, a_min = self.predict(th, r, d["rates"], with_min=True)
            a_edges = a_min[:, None]
            with np.errstate(invalid="ignore", divide="ignore"):
                res = d["y"][None] - np.stack([np.log(s), np.log(v)], axis=-1)
            if self.gain_sd > 0:
                # the measured displacements are the true ones times the measurement gain
                res = res - self.get(th, f"{r}.log_gain")[:, None, None]
            m = np.einsum("wki,kij,wkj->wk", res, d["icov"], res)
            nu = d["nu"][None]
            ll += np.sum(-0.5 * (nu + 2.0) * np.log1p(m / nu), axis=1)
            if d["xi"].size:
                xi = self.get(th, f"{r}.xi")[:, None]
                ll += np.sum(-0.5 * (d["xi"][None] - xi) ** 2 / d["xi_var"][None], axis=1)
            invalid = ~np.all(np.isfinite(m), axis=1) | np.any(a_edges <= 0, axis=1)
            ll = np.where(invalid, -np.inf, ll)
        out = np.full(theta.shape[0], -np.inf)
        out[ok] = lp[ok] + ll
        return out

    def initial_guess(self):
        theta = np.zeros(self.ndim)
        if not self.single:
            theta[self.idx["lambda"]] = 0.5
        for r in self.regions:
            d = self.data[r]
            k = int(np.argmin(np.abs(d["rates"] - self.ref)))
            xi0 = float(np.clip(np.mean(d["xi"]) if d["xi"].size else 0.35, 0.05, 0.95))
            theta[self.idx[f"{r}.xi"]] = xi0
            theta[self.idx[f"{r}.log_s_ref"]] = np.clip(d["y"][k, 0], *_LOG_S_BOUNDS)
            theta[self.idx[f"{r}.log_v_ref"]] = np.clip(d["y"][k, 1], *_LOG_V_BOUNDS)
            kind = self.force_kind(r)
            if kind == "linear":
                theta[self.idx[f"{r}.b"]] = PRIOR_SLOPE_MEAN
            elif kind == "piecewise":
                theta[self.idx[f"{r}.knee"]] = 0.5 * (self.lo + self.hi)
                theta[self.idx[f"{r}.d_low"]] = PRIOR_SLOPE_MEAN * (self.lo - self.ref)
                theta[self.idx[f"{r}.d_high"]] = PRIOR_SLOPE_MEAN * (self.hi - self.ref)
        return theta


def _map_estimate(model, theta0):
    """Posterior mode by L-BFGS, the gradient by central differences in one vectorised call."""
    from scipy import optimize

    h = 1e-6 * np.maximum(np.abs(theta0), 1e-2)

    def fg(th):
        pts = np.vstack([th, th + np.diag(h), th - np.diag(h)])
        lp = model.log_prob(pts)
        if not np.all(np.isfinite(lp)):
            return 1e30, np.zeros_like(th)
        return -lp[0], -(lp[1:1 + th.size] - lp[1 + th.size:]) / (2 * h)

    starts = [theta0]
    if "lambda" in model.idx:
        for lam in (0.1, 0.9):
            t = theta0.copy()
            t[model.idx["lambda"]] = lam
            starts.append(t)
    best, best_val = theta0, fg(theta0)[0]
    for start in starts:
        if not np.isfinite(model.log_prob(start[None])[0]):
            continue
        res = optimize.minimize(fg, start, jac=True, method="L-BFGS-B", options=dict(maxiter=500))
        if res.fun < best_val and np.isfinite(model.log_prob(res.x[None])[0]):
            best, best_val = res.x, res.fun
    return best


def _independence_move(mean, cov, nu=5.0, inflate=1.3):
    """emcee move: independence Metropolis-Hastings from a multivariate Student-t."""
    import emcee

    scale = cov * inflate**2
    chol = np.linalg.cholesky(scale)
    icov = np.linalg.inv(scale)
    d = mean.size

    def log_q(x):
        r = x - mean
        return -0.5 * (nu + d) * np.log1p(np.einsum("ki,ij,kj->k", r, icov, r) / nu)

    def proposal(x0, random):
        k = x0.shape[0]
        z = random.standard_normal((k, d)) @ chol.T
        w = np.sqrt(random.chisquare(nu, size=k) / nu)
        y = mean + z / w[:, None]
        return y, log_q(x0) - log_q(y)

    return emcee.moves.MHMove(proposal)


def _scales(model):
    sc = np.zeros(model.ndim)
    for name, i in model.idx.items():
        if name == "lambda":
            sc[i] = 0.05
        elif name.endswith(".xi"):
            sc[i] = 0.005
        elif name.endswith("knee"):
            sc[i] = 0.02 * (model.hi - model.lo + 1.0)
        elif name.endswith(".b"):
            sc[i] = 0.0005
        elif name.endswith("d_low") or name.endswith("d_high"):
            sc[i] = 0.02
        elif name.endswith("log_gain"):
            sc[i] = 0.01
        else:
            sc[i] = 0.01
    return sc


# -------------------------------------------------------------- summaries
def _bounded_estimate(x, lower, upper, mass=0.95, bins=40):
    """Mean, sd and the highest-density ``mass`` interval of a parameter on ``[lower, upper]``.

    The density is a histogram of ``bins`` bins; the interval spans the densest
    bins holding ``mass`` of the samples, so it reaches a bound the density
    rises towards (a central interval never contains the bound).
    """
    x = np.asarray(x, dtype=float)
    counts, edges = np.histogram(x, bins=bins, range=(lower, upper))
    order = np.argsort(counts, kind="stable")[::-1]
    cum = np.cumsum(counts[order]) / max(x.size, 1)
    keep = order[: int(np.searchsorted(cum, mass) + 1)]
    lo, hi = float(edges[keep.min()]), float(edges[keep.max() + 1])
    return Estimate(float(x.mean()), float(x.std(ddof=1)) if x.size > 1 else 0.0, lo, hi)


def _quantities(model, samples):
    """Samples of every quantity the posterior reports, in natural units: ``{name: array}``.

    ``lambda``; per region ``xi``, ``s_ref`` (mm), ``v_ref`` (mm/s), ``wn`` (rad/s),
    ``force_per_mass_ref`` (mm/s^2), ``gain`` (with ``gain_sd > 0``), the force
    coefficients of its model (``value``; ``slope``, ``intercept``, ``b``; or ``knee``,
    ``at_knee``, ``slope_low``, ``slope_high``, ``b_low``, ``b_high``, ``d_low``,
    ``d_high``) and, with two or more rates, the rate elasticities ``elasticity_v`` and
    ``elasticity_s`` (``d log v / d log R`` and ``d log s / d log R`` over the valid range).
    """
    q = {}
    rates = np.asarray(model.rates)
    if not model.single:
        q["lambda"] = model.get(samples, "lambda")
    lo_hi = np.array([model.lo, model.hi])
    for r in model.regions:
        xi, s_ref, v_ref, a_ref, _, _ = model.region_state(samples, r, rates)
        q[f"{r}.xi"] = xi
        q[f"{r}.s_ref"] = s_ref
        q[f"{r}.v_ref"] = v_ref
        q[f"{r}.wn"] = np.pi * v_ref / (2 * s_ref * np.sqrt(1 - xi**2))
        q[f"{r}.force_per_mass_ref"] = a_ref
        if model.gain_sd > 0:
            q[f"{r}.gain"] = np.exp(model.get(samples, f"{r}.log_gain"))
        kind = model.force_kind(r)
        if kind == "constant":
            q[f"{r}.value"] = a_ref
        elif kind == "linear":
            b = model.get(samples, f"{r}.b")
            q[f"{r}.slope"] = b * a_ref
            q[f"{r}.intercept"] = a_ref - b * a_ref * model.ref
            q[f"{r}.b"] = b
        else:
            knee = model.get(samples, f"{r}.knee")
            b_lo, b_hi, k_rel = _piecewise_slopes(knee, model.get(samples, f"{r}.d_low"),
                                                  model.get(samples, f"{r}.d_high"), model.ref, model.lo, model.hi)
            q[f"{r}.knee"] = knee
            q[f"{r}.at_knee"] = a_ref * k_rel
            q[f"{r}.slope_low"] = b_lo * a_ref
            q[f"{r}.slope_high"] = b_hi * a_ref
            q[f"{r}.b_low"] = b_lo
            q[f"{r}.b_high"] = b_hi
            q[f"{r}.d_low"] = model.get(samples, f"{r}.d_low")
            q[f"{r}.d_high"] = model.get(samples, f"{r}.d_high")
        if not model.single:
            s2, v2, _, _ = model.predict(samples, r, lo_hi)
            dlr = np.log(model.hi / model.lo)
            q[f"{r}.elasticity_v"] = np.log(v2[:, 1] / v2[:, 0]) / dlr
            q[f"{r}.elasticity_s"] = np.log(s2[:, 1] / s2[:, 0]) / dlr
    return q


def _summaries(model, samples):
    q = _quantities(model, samples)
    est = {}
    at_rates = {}
    rates = np.asarray(model.rates)
    if not model.single:
        est["lambda"] = _bounded_estimate(q["lambda"], 0.0, 1.0)
    ev, es = {}, {}
    classes = []
    for r in model.regions:
        for name, x in q.items():
            if not name.startswith(f"{r}.") or name.endswith((".elasticity_v", ".elasticity_s")):
                continue
            est[name] = Estimate.from_samples(x)
            if name == f"{r}.force_per_mass_ref":
                est[f"{r}.tau_xi"] = Estimate.exact(model.data[r]["tau_xi"])
        s, v, wn, a = model.predict(samples, r, rates)
        at_rates[r] = tuple({"s": Estimate.from_samples(s[:, i]), "v": Estimate.from_samples(v[:, i]),
                             "wn": Estimate.from_samples(wn[:, i]),
                             "force_per_mass": Estimate.from_samples(a[:, i])} for i in range(rates.size))
        if not model.single:
            e_v, e_s = q[f"{r}.elasticity_v"], q[f"{r}.elasticity_s"]
            ev[r], es[r] = Estimate.from_samples(e_v), Estimate.from_samples(e_s)
            classes.append((np.abs(e_v) < ROPE, np.abs(e_s) < ROPE))
    return est, at_rates, ev, es, classes


def _decide(model, ev, es, classes, rope, lam_samples=None):
    if model.single:
        return StrategyDecision(
            label="undetermined", probabilities={}, elasticity_v={}, elasticity_s={}, rope=rope,
            note=(f"all gestures come from one rate ({model.rates[0]:.0f} syllables/min): how s and v change "
                  "with rate, the force-rate slope and the strategy are not identifiable; record speech at "
                  "two or more clearly different rates"))
    flat_v = np.concatenate([c[0] for c in classes])
    flat_s = np.concatenate([c[1] for c in classes])
    p = {
        "keep_velocity": float(np.mean(flat_v & ~flat_s)),
        "keep_amplitude": float(np.mean(flat_s & ~flat_v)),
        "mixed": float(np.mean(~flat_v & ~flat_s)),
        "flat": float(np.mean(flat_v & flat_s)),
    }
    note = (f"each posterior sample (pooled over regions) is classed by whether |d log v / d log R| and "
            f"|d log s / d log R| over {model.lo:.0f}-{model.hi:.0f} syllables/min lie below {rope}; ")
    if p["flat"] > max(p["keep_velocity"], p["keep_amplitude"], p["mixed"]):
        # neither s nor v changes beyond the ROPE: the force hardly varies with rate, and the
        # label only says which of the two the speaker keeps more nearly
        lam = float(np.mean(lam_samples))
        label = "keep_velocity" if lam >= 0.5 else "keep_amplitude"
        note += (f"most samples (P = {p['flat']:.2f}) keep both s and v (the force per mass hardly changes "
                 f"with rate); the label follows the speed share (mean {lam:.2f})")
    else:
        label = max(("keep_velocity", "keep_amplitude", "mixed"), key=lambda k: p[k])
        note += f"the label is the most probable class (P = {p[label]:.2f})"
    if p[label] < 0.9:
        note += "; the evidence is not decisive (P < 0.9): more gestures or a wider span of rates would help"
    return StrategyDecision(label=label, probabilities=p, elasticity_v=ev, elasticity_s=es, rope=rope, note=note)


# ------------------------------------------------------------- inference
def _validate(observations, reference_rate, valid_range, rope):
    obs = tuple(observations)
    if not obs or not all(isinstance(o, Observation) for o in obs):
        raise NotEnoughDataError("no observations to infer from; give Observation items per region and rate",
                                 found=0, needed=1)
    regions = {o.region for o in obs}
    rates = sorted({o.rate for o in obs})
    for r in regions:
        have = sorted(o.rate for o in obs if o.region == r)
        if have != rates:
            raise ParameterError(f"region {r} is observed at rates {have} but the data hold {rates}; "
                                 "give every region at every rate")
    if reference_rate is None:
        reference_rate = rates[len(rates) // 2]
    if valid_range is None:
        valid_range = (rates[0], rates[-1])
    lo, hi = (float(x) for x in valid_range)
    if not 0 < lo <= hi or not lo <= reference_rate <= hi:
        raise ParameterError(f"the reference rate {reference_rate} must lie in the valid range {valid_range}")
    if not 0 < rope < 1:
        raise ParameterError(f"rope must be in (0, 1), got {rope}")
    return obs, float(reference_rate), (lo, hi)


def infer(observations, *, reference_rate=None, valid_range=None, seed=0, n_walkers=None, max_steps=40000,
          block=250, pilot_steps=600, rope=ROPE, alpha=ve.DEFAULT_ALPHA, nonlinear_unit_mm=ve.DEFAULT_NONLINEAR_UNIT_MM,
          gain_sd=0.0, offset_sd=0.0, xi_spread_floor=0.0, speed_sd=0.0, progress=None):
    """Sample the posterior of the lip parameters with emcee.

    Parameters
    ----------
    observations : sequence of Observation
        Every region at every rate.
    reference_rate : float, optional
        Rate at which ``s_ref``, ``v_ref`` and ``wn`` are stated (default: the
        middle measured rate).
    valid_range : (float, float), optional
        ``(R1, R3)`` (default: the span of the measured rates).
    seed : int
        Seed of the sampler and its start: the same seed gives the same samples.
    n_walkers : int, optional
        Default ``max(24, 2 * ndim + 2)``.
    max_steps : int
        Longest chain tried before giving up.
    block : int
        Steps between convergence checks.
    pilot_steps : int
        Steps of the discarded pilot run that sets the Gaussian moves' scale.
    rope : float
        Region of practical equivalence of the rate elasticities (strategy).
    alpha, nonlinear_unit_mm : float
        Eq. 10's exponent and length unit.
    gain_sd : float
        Standard deviation of the log measurement gain of each region's
        displacements (scale and tracker amplitude error, common to every gesture
        and rate of the region); 0 (default) takes the displacements as
        calibrated. With ``gain_sd > 0`` a parameter ``<region>.log_gain`` with a
        normal prior of that sd is sampled (see Noise model).
    offset_sd : float
        Standard deviation of a systematic log error of the step estimate at one
        rate, the same on ``s`` and ``v`` (independent between rates); 0 (default):
        none. Added to each observation's covariance (see Noise model).
    xi_spread_floor : float
        Least value of ``tau_xi``, the spread of the damping ratio identified at
        one rate beyond its standard error (default 0: the moment estimate alone,
        which three rates often put at 0).
    speed_sd : float
        Standard deviation of a systematic log error of the speeds at one rate
        (so of ``v / s`` and ``wn``), independent between rates and regions; 0
        (default): none. Added to each observation's ``log v`` variance (see
        Noise model).
    progress : callable, optional
        Called as ``progress(steps_done, steps_needed_estimate)``.

    Returns
    -------
    Posterior

    Raises
    ------
    ConvergenceError
        The chain did not reach 50 autocorrelation times by ``max_steps``.
    NotEnoughDataError, ParameterError
        Bad or missing data.
    """
    from .blas import one_blas_thread

    obs, ref, vr = _validate(observations, reference_rate, valid_range, rope)
    if not (np.isfinite(gain_sd) and 0 <= gain_sd < 1):
        raise ParameterError(f"gain_sd must be in [0, 1) (a log-gain sd), got {gain_sd!r}")
    if not (np.isfinite(offset_sd) and 0 <= offset_sd < 1):
        raise ParameterError(f"offset_sd must be in [0, 1) (a log sd), got {offset_sd!r}")
    if not (np.isfinite(xi_spread_floor) and 0 <= xi_spread_floor < 1):
        raise ParameterError(f"xi_spread_floor must be in [0, 1), got {xi_spread_floor!r}")
    if not (np.isfinite(speed_sd) and 0 <= speed_sd < 1):
        raise ParameterError(f"speed_sd must be in [0, 1) (a log sd), got {speed_sd!r}")
    with one_blas_thread():
        return _infer(obs, ref, vr, seed=seed, n_walkers=n_walkers, max_steps=max_steps, block=block,
                      pilot_steps=pilot_steps, rope=rope, alpha=alpha, nonlinear_unit_mm=nonlinear_unit_mm,
                      gain_sd=float(gain_sd), offset_sd=float(offset_sd),
                      xi_spread_floor=float(xi_spread_floor), speed_sd=float(speed_sd), progress=progress)


def _infer(obs, ref, vr, *, seed, n_walkers, max_steps, block, pilot_steps, rope, alpha, nonlinear_unit_mm,
           progress, gain_sd=0.0, offset_sd=0.0, xi_spread_floor=0.0, speed_sd=0.0):
    import emcee

    model = _Model(obs, ref, vr, alpha, nonlinear_unit_mm, gain_sd, offset_sd, xi_spread_floor, speed_sd)
    rng = np.random.default_rng(seed)
    nw = int(n_walkers) if n_walkers is not None else max(24, 2 * model.ndim + 2)
    nw += nw % 2
    if nw < 2 * model.ndim:
        raise ParameterError(f"n_walkers must be at least {2 * model.ndim} for {model.ndim} parameters")
    theta0 = _map_estimate(model, model.initial_guess())
    if not np.isfinite(model.log_prob(theta0[None])[0]):
        raise NotEnoughDataError("the data admit no parameters of the lip model (every start has zero "
                                 "posterior density); check the gestures' s and v")
    sc = _scales(model)
    p0 = []
    guess = model.initial_guess()
    centres = [theta0] + ([guess] if np.isfinite(model.log_prob(guess[None])[0]) else [])
    for attempt in range(60):
        # shrink the ball while the start sits where most neighbours are impossible; fall back on
        # the data's own starting guess when the mode is pressed against a bound of the model
        centre = centres[(attempt // 2) % len(centres)]
        cand = centre + sc * 0.5 ** (attempt // 4) * rng.normal(size=(4 * nw, model.ndim))
        good = cand[np.isfinite(model.log_prob(cand))]
        p0.extend(good[: nw - len(p0)])
        if len(p0) >= nw:
            break
    else:
        raise NotEnoughDataError("the posterior has no room around its mode to start the sampler (the data sit "
                                 "at a bound of the lip model: check the gestures' s and v, or give more data)")
    p0 = np.asarray(p0)
    # Pilot run (discarded): differential-evolution moves find the posterior's location and
    # scale; the chain proper mixes those with independence Metropolis-Hastings proposals from
    # a Student-t fitted to the pilot (nearly independent draws where the posterior is close to
    # it, a valid Metropolis-Hastings step wherever it is not).
    pilot = emcee.EnsembleSampler(nw, model.ndim, model.log_prob, vectorize=True,
                                  moves=[(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)])
    pilot.random_state = np.random.RandomState(int(rng.integers(2**31))).get_state()
    state = pilot.run_mcmc(p0, pilot_steps, progress=False)
    chain = pilot.get_chain(discard=pilot_steps // 2, flat=True)
    mean = chain.mean(axis=0)
    cov = np.cov(chain, rowvar=False) + np.diag((1e-3 * sc) ** 2)
    moves = [(_independence_move(mean, cov), 0.7), (emcee.moves.DEMove(), 0.3)]
    sampler = emcee.EnsembleSampler(nw, model.ndim, model.log_prob, vectorize=True, moves=moves)
    sampler.random_state = np.random.RandomState(int(rng.integers(2**31))).get_state()
    if progress is not None:
        progress(pilot_steps, pilot_steps + block)
    old_tau = None
    tau = np.full(model.ndim, np.inf)
    converged = False
    while sampler.iteration < max_steps:
        n = min(block, max_steps - sampler.iteration)
        state = sampler.run_mcmc(state, n, progress=False)
        tau = sampler.get_autocorr_time(tol=0)
        # NaN where a parameter has not moved in any walker (emcee divides by its zero variance)
        need = 50 * float(np.max(tau)) if np.all(np.isfinite(tau)) else math.inf
        if progress is not None:
            progress(pilot_steps + sampler.iteration,
                     pilot_steps + int(min(max(need, sampler.iteration), max_steps)))
        stable = old_tau is not None and np.all(np.abs(old_tau - tau) / tau < 0.05)
        if sampler.iteration >= need and stable:  # need is inf unless every time is finite
            converged = True
            break
        old_tau = tau
    acc = float(np.mean(sampler.acceptance_fraction))
    if not converged:
        if not np.all(np.isfinite(tau)):
            stuck = [name for name, t in zip(model.names, tau) if not np.isfinite(t)]
            raise ConvergenceError(
                f"the MCMC did not converge in {sampler.iteration} steps: {', '.join(stuck)} did not move "
                f"(acceptance {acc:.2f}); the gestures leave the posterior without room there: give "
                "more gestures at more rates", tau=tau)
        raise ConvergenceError(
            f"the MCMC did not converge in {sampler.iteration} steps (autocorrelation time up to "
            f"{np.max(tau):.0f} steps, needs 50 of them; acceptance {acc:.2f}); raise max_steps "
            f"(to about {int(60 * np.max(tau))}) or give more gestures at more rates", tau=tau)
    burn = int(np.ceil(2 * np.max(tau)))
    thin = max(1, int(0.5 * np.min(tau)))
    samples = sampler.get_chain(discard=burn, thin=thin, flat=True)
    logp = sampler.get_log_prob(discard=burn, thin=thin, flat=True)
    est, at_rates, ev, es, classes = _summaries(model, samples)
    decision = _decide(model, ev, es, classes, rope,
                       None if model.single else samples[:, model.idx["lambda"]])
    return Posterior(names=model.names, samples=samples, log_prob=logp, tau=np.asarray(tau, dtype=float),
                     acceptance_fraction=acc, n_steps=int(sampler.iteration), n_walkers=nw, burn=burn,
                     thin=thin, converged=True, reference_rate=ref, valid_range=vr, rates=model.rates,
                     regions=model.regions, estimates=est, at_rates=at_rates, strategy=decision,
                     observations=obs, seed=int(seed), alpha=float(alpha),
                     nonlinear_unit_mm=float(nonlinear_unit_mm), single_rate=model.single, gain_sd=float(gain_sd),
                     offset_sd=float(offset_sd), xi_spread_floor=float(xi_spread_floor), speed_sd=float(speed_sd))
