"""Objective measures, since viewers are scarce: trajectory agreement and a machine VCMRT.

**Trajectory agreement** (:func:`trajectory_agreement`) compares a synthetic
animation with a tracked real video of the same text and rate, on the lip
curves both have: upper-lip and lower-lip vertical displacement, mouth-width
change and the aperture (upper + lower), in mm. The two are first aligned in
time by dynamic time warping (:func:`dtw`, on the (upper, lower, width)
curves), because a real speaker's syllables never fall exactly where the
synthesizer's timing puts them. Over the aligned frame pairs it reports per
curve the Pearson correlation and the RMS error (mm), and the lip vertex error
of VOCA (Cudeiro et al. 2019) and FaceFormer (Fan et al. 2022): per frame the
largest error over the lip vertices, averaged over frames. Lips here are the
six points of the tracker (two corners, upper outer/inner, lower inner/outer)
moved from rest by the curves: each corner by half the width change, the
upper points by the upper-lip displacement, the lower points by the lower-lip
displacement; so a frame's vertex error is max(|e_upper|, |e_lower|,
|e_width| / 2).

A real video's curves come from a tracks CSV (:func:`read_tracks_curves`: the
columns of ``lipcal.tracking.track.Tracks.to_csv``, in px, scaled to mm) or from a
sample video's ``points.csv`` (columns ``upper_lip_mm, lower_lip_mm,
width_mm``, already in mm). A tracker measures the absolute mouth width, and a
video's rest width is not observable in running speech (closed lips between
vowels keep the vowels' width), so the width of a tracks CSV is known only up
to a constant: it is compared after removing the mean width difference over
the aligned frames (``Curves.width_offset_known`` is False).

**Machine VCMRT** (:func:`machine_vcmrt`): for each item (a pair, or a double or
triple item built from pairs), a nearest-template classifier on the lip curves
of synthesized speech tries to tell target from foil. Each member is said in a
carrier phrase (default ``ba X ba``, :data:`lipcal.evaluate.items.DEFAULT_CARRIER`:
inside it an item keeps its amplitude relative to the carrier's, where alone
the synthesizer would scale its opening to the profile's ``s``), and the
classifier sees the item's frames only (from 0.1 s before its first syllable's
onset to 0.1 s after its last syllable's end, covering the anticipatory
closing of its initial). The curves are upper lip, lower lip, width and
protrusion (mm). The templates are the synthesizer's curves of both members at
the rate; each test token is a member
re-synthesized as another speaker would say it: its rate drawn within
``rate_jitter`` (relative sd), each curve scaled by a gain drawn with sd
``gain_sd`` (speakers differ in amplitude), plus white noise of ``noise_mm``
(a tracker's error). A token is classified by its DTW distance to the two
templates. An item scores 100 x its accuracy (a correct pick rated 100), and a
cell (rate x syllable count) scores sum(weight x score) / sum(weight) with the
VCMRT weights (:func:`lipcal.evaluate.distance.item_weight`), items of weight 0
dropped, as for viewers.

Examples
--------
>>> import numpy as np
>>> a = np.array([0.0, 1.0, 2.0, 1.0, 0.0])
>>> b = np.array([0.0, 0.0, 1.0, 2.0, 1.0, 0.0])
>>> r = dtw(a, b)
>>> round(r.distance, 6), r.path[0].tolist(), r.path[-1].tolist()
(0.0, [0, 0], [4, 5])
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import LipcalError, ParameterError
from .distance import item_weight
from .items import DEFAULT_CARRIER, check_carrier, in_carrier

__all__ = ["DtwResult", "Agreement", "Curves", "ItemResult", "MachineVcmrt", "dtw", "curves_from_animation",
           "read_tracks_curves", "curves_from_tracks", "trajectory_agreement", "machine_vcmrt"]

CHANNELS = ("upper_lip", "lower_lip", "width")
_MAX_CELLS = 16_000_000  # frame pairs DTW will hold in memory (two float arrays: about 256 MB)


# ------------------------------------------------------------------- DTW
@dataclass(frozen=True)
class DtwResult:
    """Dynamic time warping of two sequences.

    Attributes
    ----------
    distance : float
        Sum of the Euclidean frame distances along the optimal path.
    path : ndarray of int, shape (k, 2)
        Matched frame pairs ``(i, j)``, from ``(0, 0)`` to ``(n - 1, m - 1)``.
    """

    distance: float
    path: np.ndarray

    @property
    def normalized(self):
        """``distance`` per matched pair (mm per frame pair for curves in mm)."""
        return self.distance / len(self.path)


def _as_sequence(x, name):
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 1:
        raise ParameterError(f"{name} must be a sequence of frames, shape (n,) or (n, d), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ParameterError(f"{name} holds NaN or infinite values; fill or drop those frames first")
    return x


def _cost_matrix_dtw(cost):
    """Accumulated cost of the classic step pattern, one vectorised row at a time.

    D[i, j] = c[i, j] + min(D[i-1, j-1], D[i-1, j], D[i, j-1]); with
    m_j = min(D[i-1, j-1], D[i-1, j]) and C the row's cumulative cost,
    D[i, j] = C_j + min_{k <= j} (m_k - C_{k-1}).
    """
    n, m = cost.shape
    acc = np.empty((n, m))
    acc[0] = np.cumsum(cost[0])
    for i in range(1, n):
        prev = acc[i - 1]
        mk = np.minimum(prev, np.concatenate(([np.inf], prev[:-1])))
        c = np.cumsum(cost[i])
        shifted = np.concatenate(([0.0], c[:-1]))
        acc[i] = c + np.minimum.accumulate(mk - shifted)
    return acc


def _backtrack(acc):
    i, j = acc.shape[0] - 1, acc.shape[1] - 1
    path = [(i, j)]
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            k = int(np.argmin((acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1])))
            if k == 0:
                i, j = i - 1, j - 1
            elif k == 1:
                i -= 1
            else:
                j -= 1
        path.append((i, j))
    return np.array(path[::-1], dtype=int)


def dtw(a, b):
    """Dynamic time warping of two sequences of frames (Euclidean frame distance).

    Parameters
    ----------
    a, b : array_like, shape (n,) or (n, d) and (m,) or (m, d)
        Sequences with the same number ``d`` of channels.

    Returns
    -------
    DtwResult
    """
    a, b = _as_sequence(a, "a"), _as_sequence(b, "b")
    if a.shape[1] != b.shape[1]:
        raise ParameterError(f"sequences have {a.shape[1]} and {b.shape[1]} channels; they must match")
    if a.shape[0] * b.shape[0] > _MAX_CELLS:
        raise ParameterError(f"sequences of {a.shape[0]} and {b.shape[0]} frames are too long to align "
                             f"(over {_MAX_CELLS:.0e} frame pairs); cut the video to one utterance")
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2))
    acc = _cost_matrix_dtw(cost)
    return DtwResult(float(acc[-1, -1]), _backtrack(acc))


def _dtw_normalized(a, b):
    """DTW distance divided by n + m (a path-length-free normalisation)."""
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2))
    return float(_cost_matrix_dtw(cost)[-1, -1]) / (a.shape[0] + b.shape[0])


# ---------------------------------------------------------------- curves
@dataclass(frozen=True)
class Curves:
    """Lip curves in mm: upper- and lower-lip displacement and width change, at times ``t`` (s)."""

    t: np.ndarray
    upper_lip: np.ndarray
    lower_lip: np.ndarray
    width: np.ndarray
    source: str = ""
    width_offset_known: bool = True

    def stack(self):
        """The curves as an (n, 3) array in the order upper_lip, lower_lip, width."""
        return np.column_stack([self.upper_lip, self.lower_lip, self.width])


def curves_from_animation(animation):
    """The :class:`Curves` of a synthesizer :class:`~lipcal.synth.animation.Animation`."""
    return Curves(np.asarray(animation.t, float), np.asarray(animation.upper_lip, float),
                  np.asarray(animation.lower_lip, float), np.asarray(animation.width, float), "synthetic")


def read_tracks_curves(path, *, mm_per_px=None, mouth_width_mm=50.0):
    """Lip curves (mm) from a tracks CSV or a sample video's ``points.csv``.

    Parameters
    ----------
    path : str or Path
        A CSV with ``t`` and either ``upper_lip_mm, lower_lip_mm, width_mm`` (used
        as they are) or the tracker's ``upper_lip_disp_px, lower_lip_disp_px,
        width_px``.
    mm_per_px : float, optional
        Scale of a tracks CSV. Without it the scale is ``mouth_width_mm`` over the
        rest width in px.
    mouth_width_mm : float
        Rest mouth width (mm) used when ``mm_per_px`` is not given (default 50 mm,
        an adult mean; the profile's ``geometry.mouth_width_mm`` where known).

    Returns
    -------
    Curves, float
        The curves and the mm-per-px scale used (1.0 for a CSV in mm).
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            rows = list(reader)
    except FileNotFoundError:
        raise ParameterError(f"tracks file {path} does not exist") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ParameterError(f"cannot read tracks file {path}: {exc}") from None
    mm_cols = ("upper_lip_mm", "lower_lip_mm", "width_mm")
    px_cols = ("upper_lip_disp_px", "lower_lip_disp_px", "width_px")
    if all(c in header for c in mm_cols):
        cols, in_mm = mm_cols, True
    elif all(c in header for c in px_cols):
        cols, in_mm = px_cols, False
    else:
        raise ParameterError(f"{path} has neither the tracker's columns ({', '.join(px_cols)}) nor a "
                             f"points.csv's ({', '.join(mm_cols)}); is it a lipcal tracks CSV?")
    if "t" not in header:
        raise ParameterError(f"{path} has no column t (frame times in s)")
    if len(rows) < 3:
        raise ParameterError(f"{path} has {len(rows)} frames; need at least 3")
    data = np.empty((len(rows), 4))
    for i, row in enumerate(rows):
        for k, c in enumerate(("t",) + cols):
            try:
                data[i, k] = float(row[c])
            except (TypeError, ValueError):
                raise ParameterError(f"{path} line {i + 2}, column {c}: {row[c]!r} is not a number") from None
    if not np.all(np.isfinite(data)):
        bad = int(np.argwhere(~np.isfinite(data))[0, 0])
        raise ParameterError(f"{path} line {bad + 2}: a value is NaN or infinite (a lost track?); drop those frames")
    t, up, lo, w = data.T
    if in_mm:
        return Curves(t, up, lo, w, str(path)), 1.0
    return _px_curves(t, up, lo, w, mm_per_px=mm_per_px, mouth_width_mm=mouth_width_mm, source=str(path))


def _px_curves(t, up, lo, w, *, mm_per_px, mouth_width_mm, source):
    aperture = up + lo
    rest = aperture <= np.quantile(aperture, 0.1)
    rest_w = float(np.median(w[rest]))
    if mm_per_px is None:
        if not (isinstance(mouth_width_mm, (int, float)) and 10 <= mouth_width_mm <= 100):
            raise ParameterError(f"mouth width {mouth_width_mm!r} mm is not a plausible mouth (10-100 mm)")
        if rest_w <= 0:
            raise ParameterError(f"{source}: the rest mouth width is {rest_w:g} px; give --mm-per-px")
        mm_per_px = mouth_width_mm / rest_w
    elif not (isinstance(mm_per_px, (int, float)) and math.isfinite(mm_per_px) and mm_per_px > 0):
        raise ParameterError(f"mm per px must be a positive number, got {mm_per_px!r}")
    s = float(mm_per_px)
    return Curves(t, up * s, lo * s, (w - rest_w) * s, source, width_offset_known=False), s


def curves_from_tracks(tracks, *, mm_per_px=None, mouth_width_mm=50.0):
    """Lip curves (mm) of a :class:`lipcal.tracking.track.Tracks` result (see :func:`read_tracks_curves` for the scale).

    Returns
    -------
    Curves, float
        The curves and the mm-per-px scale used.
    """
    data = np.column_stack([tracks.t, tracks.upper_lip_px, tracks.lower_lip_px, tracks.width_px]).astype(float)
    if data.shape[0] < 3:
        raise ParameterError(f"the tracks have {data.shape[0]} frames; need at least 3")
    if not np.all(np.isfinite(data)):
        raise ParameterError("the tracks hold NaN or infinite values (a lost track?); drop those frames")
    t, up, lo, w = data.T
    return _px_curves(t, up, lo, w, mm_per_px=mm_per_px, mouth_width_mm=mouth_width_mm, source="tracks")


# --------------------------------------------------------- agreement
@dataclass(frozen=True)
class Agreement:
    """Agreement of a synthetic and a real trajectory after DTW alignment.

    Attributes
    ----------
    correlation : dict of str to float or None
        Pearson r per curve (``upper_lip, lower_lip, width, aperture``); None where
        a curve is constant over the aligned frames.
    rmse_mm : dict of str to float
        RMS error per curve (mm).
    lip_vertex_error_mm : float
        Mean over aligned frames of the largest lip-vertex error (mm).
    n_synthetic, n_real, n_aligned : int
        Frames of each, and matched frame pairs.
    """

    correlation: dict
    rmse_mm: dict
    lip_vertex_error_mm: float
    n_synthetic: int
    n_real: int
    n_aligned: int

    def to_dict(self):
        return {"correlation": self.correlation, "rmse_mm": self.rmse_mm,
                "lip_vertex_error_mm": self.lip_vertex_error_mm, "n_synthetic": self.n_synthetic,
                "n_real": self.n_real, "n_aligned": self.n_aligned}


def _pearson(x, y):
    sx, sy = x.std(), y.std()
    if sx < 1e-12 or sy < 1e-12:
        return None
    return float(np.mean((x - x.mean()) * (y - y.mean())) / (sx * sy))


def trajectory_agreement(synthetic, real):
    """Correlation, RMS error and lip vertex error of two :class:`Curves` after DTW alignment.

    Where either side's width offset is unknown (a tracks CSV), the width is
    compared up to a constant: the mean width difference is removed before the
    alignment and again over the aligned frames.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(60) / 30
    >>> up = np.clip(np.sin(2 * np.pi * 1.5 * t), 0, None)
    >>> a = Curves(t, up, 2 * up, 0 * up)
    >>> late = np.clip(np.sin(2 * np.pi * 1.5 * (t - 0.1)), 0, None)   # same gestures, 0.1 s later
    >>> r = trajectory_agreement(a, Curves(t, late, 2 * late, 0 * up))
    >>> round(r.correlation["lower_lip"], 2), r.lip_vertex_error_mm < 0.1
    (1.0, True)
    """
    for name, c in (("synthetic", synthetic), ("real", real)):
        if not isinstance(c, Curves):
            raise ParameterError(f"{name} must be Curves (see curves_from_animation, read_tracks_curves)")
    a, b = _as_sequence(synthetic.stack(), "synthetic"), _as_sequence(real.stack(), "real")
    if len(a) < 3 or len(b) < 3:
        raise ParameterError("each trajectory needs at least 3 frames")
    free_width = not (synthetic.width_offset_known and real.width_offset_known)
    if free_width:
        b = b.copy()
        b[:, 2] += a[:, 2].mean() - b[:, 2].mean()
    path = dtw(a, b).path
    x, y = a[path[:, 0]], b[path[:, 1]]
    if free_width:
        y[:, 2] += (x[:, 2] - y[:, 2]).mean()
    x = np.column_stack([x, x[:, 0] + x[:, 1]])
    y = np.column_stack([y, y[:, 0] + y[:, 1]])
    names = CHANNELS + ("aperture",)
    err = x - y
    corr = {n: _pearson(x[:, k], y[:, k]) for k, n in enumerate(names)}
    rmse = {n: float(np.sqrt(np.mean(err[:, k] ** 2))) for k, n in enumerate(names)}
    vertex = np.maximum(np.maximum(np.abs(err[:, 0]), np.abs(err[:, 1])), np.abs(err[:, 2]) / 2)
    return Agreement(corr, rmse, float(vertex.mean()), len(a), len(b), len(path))


# ------------------------------------------------------ machine VCMRT
@dataclass(frozen=True)
class ItemResult:
    """The machine VCMRT on one item.

    Attributes
    ----------
    rate : str
    syllables : int
    target, foil : str
    weight : float
        VCMRT weight (visual distance of target and foil).
    accuracy : float
        Share of tokens (of both members) assigned to their own template.
    margin : float
        Mean over tokens of (d_other - d_own) / (d_other + d_own): 0 when the two
        templates are indistinguishable, 1 when every token sits on its own.
    separation_mm : float
        Normalised DTW distance between the two templates (mm per frame).
    """

    rate: str
    syllables: int
    target: str
    foil: str
    weight: float
    accuracy: float
    margin: float
    separation_mm: float


@dataclass(frozen=True)
class MachineVcmrt:
    """Result of :func:`machine_vcmrt`: per item, and per cell like ``scores.json``'s ``vcmrt``."""

    items: tuple
    cells: dict
    settings: dict

    def to_dict(self):
        return {"vcmrt": self.cells, "settings": self.settings,
                "items": [{"rate": r.rate, "syllables": r.syllables, "target": r.target, "foil": r.foil,
                           "weight": r.weight, "accuracy": r.accuracy, "margin": r.margin,
                           "separation_mm": r.separation_mm} for r in self.items]}


def _lip_features(anim, first=0, count=None):
    """(n, 4) curves of the frames of syllables ``first .. first + count - 1`` (all when count is None)."""
    f = np.column_stack([anim.upper_lip, anim.lower_lip, anim.width, anim.protrusion])
    if count is None:
        return f
    start = anim.syllables[first].start - _ITEM_PAD_S
    end = anim.syllables[first + count - 1].end + _ITEM_PAD_S
    keep = (anim.t >= start) & (anim.t <= end)
    return f[keep]


_ITEM_PAD_S = 0.1


def machine_vcmrt(items, *, profile=None, carrier=DEFAULT_CARRIER, n_tokens=8, noise_mm=0.3, gain_sd=0.15,
                  rate_jitter=0.05, fps=30.0, seed=0, tree=None):
    """Can a nearest-template classifier on lip curves tell each item's two members apart?

    Parameters
    ----------
    items : sequence of VcmrtItem
        E.g. :func:`lipcal.evaluate.items.vcmrt_items`.
    profile : Profile, optional
        Speaker profile of the synthesizer (default: the default profile).
    carrier : str or None
        Carrier phrase with ``X`` for the item (None: the item alone, all its frames).
    n_tokens : int
        Test tokens per member and item.
    noise_mm, gain_sd, rate_jitter : float
        Token variation: white noise (mm), per-curve gain sd, relative rate sd.
    seed : int
    tree : ConfusionTree, optional
        Tree of the weights.

    Returns
    -------
    MachineVcmrt
    """
    from ..profile import default_profile
    from ..synth import animate

    profile = profile if profile is not None else default_profile()
    if isinstance(n_tokens, bool) or not isinstance(n_tokens, int) or n_tokens < 1:
        raise ParameterError(f"n_tokens must be a whole number >= 1, got {n_tokens!r}")
    for name, v in (("noise_mm", noise_mm), ("gain_sd", gain_sd), ("rate_jitter", rate_jitter)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v < (1 if name != "noise_mm" else 50)):
            raise ParameterError(f"{name} must be a number in [0, {1 if name != 'noise_mm' else 50}), got {v!r}")
    items = tuple(items)
    if not items:
        raise ParameterError("machine VCMRT needs at least one item")
    lo, hi = profile.valid_range
    rng = np.random.default_rng(seed)
    templates = {}

    carrier = check_carrier(carrier)

    def synth(text, rate):
        said, first = in_carrier(text, carrier)
        try:
            anim = animate(said, profile=profile, rate=rate, fps=fps, lead_in=0.2, lead_out=0.2)
        except LipcalError as exc:
            raise ParameterError(f"cannot synthesize {said!r} at {rate:g} syllables/min: {exc}") from None
        return _lip_features(anim, first, len(text.split()) if carrier else None)

    results = []
    for it in items:
        if not lo <= it.rate_spm <= hi:
            raise ParameterError(f"rate {it.rate}={it.rate_spm:g} is outside the profile's valid range "
                                 f"{lo:g}-{hi:g} syllables/min")
        w = item_weight(it.target, it.foil, tree=tree)
        for text in (it.target, it.foil):
            if (text, it.rate_spm) not in templates:
                templates[(text, it.rate_spm)] = synth(text, it.rate_spm)
        tmpl = (templates[(it.target, it.rate_spm)], templates[(it.foil, it.rate_spm)])
        correct, margins = 0, []
        for own, text in enumerate((it.target, it.foil)):
            for _ in range(n_tokens):
                rate = float(np.clip(it.rate_spm * (1 + rate_jitter * rng.standard_normal()), lo, hi))
                x = synth(text, rate)
                x = x * (1 + gain_sd * rng.standard_normal(x.shape[1]))[None, :]
                x = x + noise_mm * rng.standard_normal(x.shape)
                d = [_dtw_normalized(x, tmpl[k]) for k in (0, 1)]
                d_own, d_other = d[own], d[1 - own]
                correct += d_own < d_other
                margins.append((d_other - d_own) / (d_other + d_own) if d_other + d_own > 0 else 0.0)
        sep = _dtw_normalized(tmpl[0], tmpl[1])
        results.append(ItemResult(it.rate, it.syllables, it.target, it.foil, w, correct / (2 * n_tokens),
                                  float(np.mean(margins)), sep))
    num, den = {}, {}
    for r in results:
        if r.weight == 0:
            continue
        key = (r.rate, str(r.syllables))
        num[key] = num.get(key, 0.0) + r.weight * 100 * r.accuracy
        den[key] = den.get(key, 0.0) + r.weight
    cells = {}
    for key in den:
        cells.setdefault(key[0], {})[key[1]] = num[key] / den[key]
    for rate in cells:
        cells[rate] = dict(sorted(cells[rate].items(), key=lambda kv: int(kv[0])))
    settings = {"carrier": carrier, "n_tokens": n_tokens, "noise_mm": noise_mm, "gain_sd": gain_sd,
                "rate_jitter": rate_jitter, "fps": fps, "seed": seed}
    return MachineVcmrt(tuple(results), cells, settings)
