"""The speaker profile: versioned JSON that every step of lipcal reads and writes.

A profile holds one speaker's lip dynamics in the paper's terms: per lip region
the damping ratio ``xi``, the natural frequency ``wn``, the gesture displacement
and speed at a reference rate and the force-per-mass/rate relation with its
valid range; the measured rates; the speaking strategy with its evidence; fit
diagnostics and provenance. Every estimated number is an estimate object
``{"mean", "sd", "ci95": [lo, hi]}``. The JSON Schema ships beside this module
(``lipcal/data/profile.schema.json``); :func:`load_profile` validates against it
and then checks what a schema cannot (finite numbers, a positive force over the
valid range, a strategy that eq. 12 can realise at every valid rate).

Saving is atomic: the file is written beside the target and renamed over it, so
a crash leaves either the old profile or the new one, never half of one.

Examples
--------
>>> from lipcal.profile import default_profile
>>> p = default_profile()
>>> p.strategy.label
'keep_velocity'
>>> round(p.region("lower_lip").xi.mean, 2)
0.35
>>> p.region("upper_lip").force.valid_range
(100.0, 320.0)
"""

from __future__ import annotations

import copy
import datetime as _dt
import hashlib
import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .atomic import atomic_write_bytes
from .errors import LipcalError, ParameterError, ProfileError
from .model.force import force_from_dict

__all__ = [
    "FORMAT",
    "VERSION",
    "REGIONS",
    "Estimate",
    "RegionParams",
    "RateRecord",
    "Strategy",
    "Profile",
    "schema",
    "load_profile",
    "save_profile",
    "default_profile",
    "sha256_file",
    "atomic_write_bytes",
]

FORMAT = "lipcal-profile"
VERSION = 1
REGIONS = ("upper_lip", "lower_lip")
STRATEGIES = ("keep_velocity", "keep_amplitude", "mixed")


# --------------------------------------------------------------- estimates
@dataclass(frozen=True)
class Estimate:
    """An estimated number: mean, standard deviation and 95% interval.

    Examples
    --------
    >>> import numpy as np
    >>> e = Estimate.from_samples(np.random.default_rng(0).normal(3.0, 0.5, 20000))
    >>> abs(e.mean - 3.0) < 0.02, abs(e.sd - 0.5) < 0.02, e.lo < 3.0 < e.hi
    (True, True, True)
    >>> Estimate.exact(2.0).to_dict()
    {'mean': 2.0, 'sd': 0.0, 'ci95': [2.0, 2.0]}
    """

    mean: float
    sd: float
    lo: float
    hi: float

    def __post_init__(self):
        for name in ("mean", "sd", "lo", "hi"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"estimate {name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.sd < 0:
            raise ParameterError(f"estimate sd must be >= 0, got {self.sd}")
        if self.lo > self.hi:
            raise ParameterError(f"estimate ci95 must have lo <= hi, got [{self.lo}, {self.hi}]")

    @classmethod
    def from_samples(cls, samples):
        """Summarise posterior (or bootstrap) samples: mean, sd, 2.5% and 97.5% quantiles."""
        x = np.asarray(samples, dtype=float).ravel()
        if x.size == 0 or not np.all(np.isfinite(x)):
            raise ParameterError("cannot summarise an empty or non-finite sample")
        lo, hi = np.quantile(x, [0.025, 0.975])
        return cls(float(x.mean()), float(x.std(ddof=1)) if x.size > 1 else 0.0, float(lo), float(hi))

    @classmethod
    def exact(cls, value):
        """A number known exactly (a literature default or a synthetic truth)."""
        return cls(float(value), 0.0, float(value), float(value))

    @classmethod
    def normal(cls, mean, sd):
        """A normal belief: ``mean +- 1.96 sd``."""
        return cls(float(mean), float(sd), float(mean) - 1.959964 * sd, float(mean) + 1.959964 * sd)

    @classmethod
    def from_dict(cls, d):
        return cls(d["mean"], d["sd"], d["ci95"][0], d["ci95"][1])

    def to_dict(self):
        return {"mean": self.mean, "sd": self.sd, "ci95": [self.lo, self.hi]}

    def contains(self, value):
        """Whether ``value`` lies in the 95% interval."""
        return self.lo <= value <= self.hi


# ------------------------------------------------------------ typed views
@dataclass(frozen=True)
class RegionParams:
    """Dynamics of one lip region, read from a profile.

    Attributes
    ----------
    name : str
        ``upper_lip`` or ``lower_lip`` (or another region the profile adds).
    xi, wn, s_ref, v_ref : Estimate
        Damping ratio, natural frequency (rad/s), displacement (mm) and mean speed
        (mm/s) of the region's gestures at the profile's reference rate.
    force : LinearForce or PiecewiseLinearForce
        Force per mass against rate, at the coefficients' means.
    force_block : dict
        The profile's ``force`` block as stored (with intervals).
    """

    name: str
    xi: Estimate
    wn: Estimate
    s_ref: Estimate
    v_ref: Estimate
    force: Any
    force_block: dict = field(repr=False, compare=False)


@dataclass(frozen=True)
class RateRecord:
    """One measured rate (an utterance, or all utterances read at one rate)."""

    start: float
    end: float
    syllables: int
    rate: Estimate
    label: str | None
    regions: dict = field(repr=False)

    def region(self, name):
        """``{"s": Estimate, "v": Estimate, "wn": Estimate}`` for a region."""
        return self.regions[name]


@dataclass(frozen=True)
class Strategy:
    """How the speaker trades lip speed for amplitude as the rate rises.

    ``speed_share`` is lambda in [0, 1]: ``log v(R) = lambda log v_ref +
    (1 - lambda) log v_ka(R)`` where ``v_ka`` keeps the reference amplitude
    (eq. 11); 1 is keep_velocity, 0 keep_amplitude.
    """

    label: str
    speed_share: Estimate | None
    evidence: dict = field(repr=False)

    @property
    def share(self):
        """The speed share lambda at its mean, from the estimate or implied by the label."""
        if self.speed_share is not None:
            return min(1.0, max(0.0, self.speed_share.mean))
        return {"keep_velocity": 1.0, "keep_amplitude": 0.0}.get(self.label, 0.5)


# ---------------------------------------------------------------- schema
@lru_cache(maxsize=1)
def schema():
    """The profile's JSON Schema (draft 2020-12), as a dict."""
    text = resources.files("lipcal").joinpath("data/profile.schema.json").read_text("utf-8")
    return json.loads(text)


@lru_cache(maxsize=1)
def _validator():
    import jsonschema

    return jsonschema.Draft202012Validator(schema())


def _path(parts):
    return ".".join(str(p) for p in parts) or "(top level)"


def _schema_error(data):
    errors = list(_validator().iter_errors(data))
    if not errors:
        return None
    import jsonschema

    err = jsonschema.exceptions.best_match(errors)
    # Descend into oneOf/anyOf to name the deepest field; a oneOf over force models is
    # discriminated by its "model" field, so report the errors of the branch that was meant.
    while err.context:
        inst = err.instance
        meant = None
        if err.validator == "oneOf" and isinstance(inst, dict) and "model" in inst:
            models = [branch.get("properties", {}).get("model", {}).get("const") for branch in err.validator_value]
            for i, model in enumerate(models):
                if model == inst["model"]:
                    meant = [e for e in err.context if e.schema_path and e.schema_path[0] == i]
            if meant is None and all(isinstance(m, str) for m in models):
                return ProfileError(f"unknown force model {inst['model']!r}; use one of {', '.join(models)}",
                                    field=_path([*err.absolute_path, "model"]))
        err = jsonschema.exceptions.best_match(meant or err.context)
    where = _path(err.absolute_path)
    message = err.message
    if err.validator == "required":
        missing = message.split("'")[1] if "'" in message else message
        where = _path([*err.absolute_path, missing])
        message = "is missing (required)"
    elif err.validator == "additionalProperties":
        message = message.replace("Additional properties are not allowed", "unknown field")
    elif err.validator in ("exclusiveMinimum", "exclusiveMaximum", "minimum", "maximum"):
        message = f"out of range: {message}"
    return ProfileError(message, field=where)


def _walk_numbers(obj, parts=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _walk_numbers(v, (*parts, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _walk_numbers(v, (*parts, i))
    elif isinstance(obj, float):
        yield parts, obj


def _semantic_checks(data):
    from .model import strategy as _strategy  # local: strategy imports this module

    for parts, value in _walk_numbers(data):
        if not math.isfinite(value):
            raise ProfileError(f"must be a finite number, got {value!r}", field=_path(parts))
    regions = {}
    for name, block in data["regions"].items():
        base = f"regions.{name}"
        for key in ("xi", "wn", "s_ref", "v_ref"):
            lo, hi = block[key]["ci95"]
            if lo > hi:
                raise ProfileError(f"ci95 lower bound {lo} exceeds upper bound {hi}", field=f"{base}.{key}.ci95")
        xi = block["xi"]["mean"]
        if not 0 < xi < 1:
            raise ProfileError(f"damping ratio must be in (0, 1) (underdamped), got {xi}", field=f"{base}.xi.mean")
        fb = block["force"]
        lo, hi = fb["valid_range"]
        if lo > hi:
            raise ProfileError(f"R1 = {lo} exceeds R3 = {hi}", field=f"{base}.force.valid_range")
        try:
            force = force_from_dict(fb)
        except LipcalError as exc:
            raise ProfileError(str(exc), field=f"{base}.force") from None
        regions[name] = RegionParams(
            name=name,
            xi=Estimate.from_dict(block["xi"]),
            wn=Estimate.from_dict(block["wn"]),
            s_ref=Estimate.from_dict(block["s_ref"]),
            v_ref=Estimate.from_dict(block["v_ref"]),
            force=force,
            force_block=copy.deepcopy(fb),
        )
    ref = data["model"]["reference_rate"]
    strat = data["strategy"]
    if strat["label"] == "undetermined" and len({round(r["rate"]["mean"], 6) for r in data["rates"]}) > 1:
        raise ProfileError(
            "'undetermined' is only for data holding a single rate; this profile has several",
            field="strategy.label",
        )
    share = strat.get("speed_share")
    if share is not None and not -1e-9 <= share["mean"] <= 1 + 1e-9:
        raise ProfileError(f"speed share must be in [0, 1], got {share['mean']}", field="strategy.speed_share.mean")
    for i, rec in enumerate(data["rates"]):
        if rec["end"] <= rec["start"]:
            raise ProfileError(f"end {rec['end']} is not after start {rec['start']}", field=f"rates.{i}.end")
    try:
        share_est = Estimate.from_dict(share) if share else None
    except ParameterError as exc:       # e.g. a ci95 whose lower end is above its upper
        raise ProfileError(str(exc), field="strategy.speed_share") from None
    s = Strategy(strat["label"], share_est, strat["evidence"])
    for name, region in regions.items():
        lo, hi = region.force.valid_range
        if not lo <= ref <= hi and strat["label"] != "undetermined":
            raise ProfileError(
                f"reference rate {ref} lies outside {name}'s valid range [{lo}, {hi}]",
                field="model.reference_rate",
            )
        try:
            # absurd magnitudes (a force of 1e156) overflow inside: an error about the profile, not a
            # floating-point warning (found by test_mutated_default_only_raises_profile_error)
            with np.errstate(over="raise", invalid="raise", divide="raise"):
                _strategy.kinematics(region, s, np.linspace(lo, hi, 9), reference_rate=ref,
                                     alpha=data["model"]["alpha"],
                                     nonlinear_unit_mm=data["units"]["nonlinear_length_mm"],
                                     extrapolate=True)
        except FloatingPointError as exc:
            raise ProfileError(
                f"the strategy cannot be realised over the valid range: its numbers overflow ({exc}); "
                "a force, speed or displacement is far out of any speaker's range",
                field=f"regions.{name}",
            ) from None
        except LipcalError as exc:
            raise ProfileError(
                f"the strategy cannot be realised over the valid range: {exc}",
                field=f"regions.{name}",
            ) from None
    return regions, s


# ---------------------------------------------------------------- profile
@dataclass(frozen=True)
class Profile:
    """A validated speaker profile.

    Build one with :meth:`from_dict`, :func:`load_profile` or
    :func:`default_profile`; the constructor is not meant to be called directly.

    Examples
    --------
    >>> p = default_profile()
    >>> q = Profile.from_dict(p.to_dict())
    >>> q == p
    True
    """

    data: dict = field(repr=False, compare=True)
    _regions: dict = field(repr=False, compare=False)
    strategy: Strategy = field(compare=False)

    @classmethod
    def from_dict(cls, data):
        """Validate a profile dict (as read from JSON) and return a :class:`Profile`.

        Raises
        ------
        ProfileError
            Naming the first invalid field.
        """
        if not isinstance(data, dict):
            raise ProfileError(f"a profile is a JSON object, got {type(data).__name__}")
        if data.get("format") != FORMAT:
            raise ProfileError(
                f"not a lipcal profile (format is {data.get('format')!r}, expected {FORMAT!r})",
                field="format",
            )
        version = data.get("version")
        if not isinstance(version, int) or isinstance(version, bool):
            raise ProfileError(f"unknown profile version {version!r}; this lipcal reads version {VERSION}",
                               field="version")
        if version > VERSION:
            raise ProfileError(
                f"profile version {version} is newer than this lipcal {__version__} reads "
                f"(version {VERSION}); upgrade lipcal", field="version")
        if version != VERSION:
            raise ProfileError(f"unknown profile version {version}; this lipcal reads version {VERSION}",
                               field="version")
        data = copy.deepcopy(data)
        err = _schema_error(data)
        if err is not None:
            raise err
        regions, strat = _semantic_checks(data)
        return cls(data=data, _regions=regions, strategy=strat)

    # ------------------------------------------------------------ access
    def to_dict(self):
        """A deep copy of the profile as a JSON-ready dict."""
        return copy.deepcopy(self.data)

    def to_json(self):
        """The profile as JSON text (UTF-8, indented, keys in a stable order)."""
        return json.dumps(self.data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"

    def region(self, name):
        """The :class:`RegionParams` of ``upper_lip``, ``lower_lip`` (or an added region)."""
        try:
            return self._regions[name]
        except KeyError:
            raise ParameterError(
                f"profile has no region {name!r}; it has {', '.join(self._regions)}"
            ) from None

    @property
    def region_names(self):
        return tuple(self._regions)

    @property
    def reference_rate(self):
        """Rate (syllables/min) at which ``s_ref``, ``v_ref``, ``wn`` are stated."""
        return float(self.data["model"]["reference_rate"])

    @property
    def alpha(self):
        return float(self.data["model"]["alpha"])

    @property
    def nonlinear_unit_mm(self):
        return float(self.data["units"]["nonlinear_length_mm"])

    @property
    def valid_range(self):
        """Rates valid for every region: the intersection of their ranges."""
        lo = max(r.force.valid_range[0] for r in self._regions.values())
        hi = min(r.force.valid_range[1] for r in self._regions.values())
        return (lo, hi)

    @property
    def rates(self):
        """The measured rates, as :class:`RateRecord` items."""
        out = []
        for rec in self.data["rates"]:
            regions = {
                name: {k: Estimate.from_dict(rec[name][k]) for k in ("s", "v", "wn")}
                for name in REGIONS
            }
            out.append(RateRecord(rec["start"], rec["end"], rec["syllables"],
                                  Estimate.from_dict(rec["rate"]), rec.get("label"), regions))
        return tuple(out)

    @property
    def geometry(self):
        """Rest mouth shape in mm (may be empty)."""
        return dict(self.data.get("geometry", {}))

    def kinematics(self, region, rate, *, extrapolate=False):
        """``(s, v, wn)`` of a region's gestures at ``rate`` under the profile's strategy.

        See :func:`lipcal.model.strategy.kinematics`.

        Examples
        --------
        >>> p = default_profile()
        >>> k117 = p.kinematics("lower_lip", 117)
        >>> k286 = p.kinematics("lower_lip", 286)
        >>> round(k117.v, 6) == round(k286.v, 6)     # keep_velocity
        True
        >>> k117.s > k286.s
        True
        """
        from .model import strategy as _strategy

        return _strategy.kinematics(self.region(region), self.strategy, rate,
                                    reference_rate=self.reference_rate, alpha=self.alpha,
                                    nonlinear_unit_mm=self.nonlinear_unit_mm,
                                    extrapolate=extrapolate)


# ------------------------------------------------------------------- I/O
def _reject_constant(name):
    raise ValueError(f"{name} is not a number JSON allows")


def _parse_float(text):
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} overflows to infinity")
    return value


def load_profile(path):
    """Read and validate a profile file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Profile

    Raises
    ------
    ProfileError
        If the file is missing, unreadable, not JSON, truncated, of an unknown or
        future version, or invalid; the message names the field.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ProfileError(f"profile {path} does not exist; give the path of a profile JSON "
                           "(or omit --profile to use the default)") from None
    except OSError as exc:
        raise ProfileError(f"cannot read profile {path}: {exc.strerror}") from None
    return loads_profile(raw, source=str(path))


def loads_profile(raw, *, source="profile"):
    """Validate a profile given as JSON text or bytes (see :func:`load_profile`)."""
    if isinstance(raw, bytes):
        try:
            raw = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ProfileError(f"{source} is not UTF-8 text; is it a profile JSON?") from None
    if not raw.strip():
        raise ProfileError(f"{source} is empty; write a profile with 'lipcal fit' or copy the default")
    try:
        data = json.loads(raw, parse_constant=_reject_constant, parse_float=_parse_float)
    except RecursionError:
        raise ProfileError(f"{source} is nested too deeply to be a profile") from None
    except ValueError as exc:
        at_end = getattr(exc, "pos", 0) >= len(raw.rstrip()) - 1
        cut = str(exc).startswith("Unterminated string") or ("Expecting" in str(exc) and at_end)
        hint = " (the file looks truncated)" if cut else ""
        raise ProfileError(f"{source} is not valid JSON{hint}: {exc}") from None
    return Profile.from_dict(data)


def save_profile(profile, path):
    """Validate and save a profile (a :class:`Profile` or a dict) atomically.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> save_profile(default_profile(), d / "p.json")
    >>> load_profile(d / "p.json") == default_profile()
    True
    """
    if not isinstance(profile, Profile):
        profile = Profile.from_dict(profile)
    atomic_write_bytes(path, profile.to_json().encode("utf-8"))


@lru_cache(maxsize=1)
def _default_text():
    return resources.files("lipcal").joinpath("data/default_profile.json").read_text("utf-8")


def default_profile():
    """The bundled literature-based profile, used before anyone has calibrated.

    Its sources are listed in the file (``sources``); see docs/model.md#open-questions.
    """
    return loads_profile(_default_text(), source="default profile")


def sha256_file(path, *, chunk=1 << 20):
    """Hex SHA-256 of a file, read in chunks (for provenance)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def provenance(*, seed=None, sources=()):
    """A provenance block: lipcal version, UTC time, seed, and hashed source files."""
    return {
        "lipcal_version": __version__,
        "created": _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
        "seed": seed,
        "sources": [{"path": str(p), "sha256": sha256_file(p)} for p in sources],
    }
