"""The report of ``lipcal fit``: one self-contained HTML page, figures first, then tables with units.

This is the only module of lipcal that imports matplotlib (Agg backend) and ``corner``,
and it is imported only when a report is asked for. A report is drawn from a
:class:`lipcal.results.FitRecord`: the record of a fit just made
(:func:`write_report` of a :class:`~lipcal.fit.FitResult`) or the one read back from
the files ``lipcal fit`` keeps beside its profile (:func:`redraw_report`,
``lipcal report PROFILE -o DIR``), so the two are drawn from the same data.

Figures (each also written as a PNG beside the HTML, which embeds them), in this order:

* ``s_v_rate.png``: ``s`` and ``v`` against rate, posterior median and 95% band, the
  measured means with 95% error bars and every accepted opening gesture as a point;
* ``step_fits.png``: per rate group (the fastest included) and lip, a trajectory and the
  fitted step response (the pooled identification, or the gesture-by-gesture fits where
  that could not resolve the openings);
* ``force_rate.png``: force per mass ``F/m`` against rate, median and 95% band, and the
  upper lip's knee with its interval;
* ``rate_check.png``: each video's lips over time with the gesture fits, the utterances
  (shaded by rate group, with their rates) and the audio's syllable nuclei (ticks), to
  check the rate detection by eye;
* ``corner_upper_lip.png``, ``corner_lower_lip.png``: the posterior of each lip's key
  parameters in natural units (``s``, ``v``, ``wn`` at the reference rate, ``xi``, and the
  speed share), drawn with ``corner``;

then tables: rate groups, the kinematics at each rate, the parameters (median and 95%
interval, units), the strategy, the gestures and why any were rejected, the utterances,
the identified equations, the sampler's diagnostics and the warnings.

Examples
--------
>>> import tempfile, pathlib
>>> from lipcal.fit import fit_observations
>>> from lipcal.infer import observations_from_profile
>>> from lipcal.profile import default_profile
>>> res = fit_observations(observations_from_profile(default_profile(), [190.0], n=20))
>>> out = write_report(res, pathlib.Path(tempfile.mkdtemp()))
>>> out.html.name, [p.name for p in out.images]
('report.html', ['s_v_rate.png', 'force_rate.png', 'corner_upper_lip.png', 'corner_lower_lip.png'])
"""

from __future__ import annotations

import base64
import html
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_write_bytes
from .errors import ParameterError
from .profile import REGIONS

__all__ = ["ReportFiles", "write_report", "redraw_report", "DPI"]

DPI = 100
"""Resolution of the figures (dots per inch; the figures are 10-11 inches wide)."""

_COLORS = {"upper_lip": "#1f77b4", "lower_lip": "#d62728"}
_FITTED = {"upper_lip": "#0b3d66", "lower_lip": "#7a1414"}
_GROUP_COLORS = ("#8fbc8f", "#f0c05a", "#c39bd3", "#7fb3d5", "#f1948a", "#aab7b8")
_SECONDS_PER_ROW = 12.0
_NICE = {"upper_lip": "upper lip", "lower_lip": "lower lip"}


@dataclass(frozen=True)
class ReportFiles:
    """Paths written by :func:`write_report`."""

    html: Path
    images: tuple


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    _plt().close(fig)
    return buf.getvalue()


def _record(result):
    from .results import FitRecord

    return result if isinstance(result, FitRecord) else FitRecord.from_fit(result)


def _labels(rec):
    return [r["label"] for r in rec.profile.data.get("rates", [])]


def _group_colors(rec):
    labels = list(dict.fromkeys(_labels(rec) + [u.group for v in rec.videos for u in v.utterances if u.group]))
    return {lab: _GROUP_COLORS[i % len(_GROUP_COLORS)] for i, lab in enumerate(labels)}


def _thin(samples, n=400):
    if samples.shape[0] <= n:
        return samples
    idx = np.linspace(0, samples.shape[0] - 1, n).astype(int)
    return samples[idx]


def _sliced(post, n=400):
    from dataclasses import replace

    return replace(post, samples=_thin(post.samples, n))


def _rate_grid(post):
    lo, hi = post.valid_range
    if hi <= lo:
        return np.array([lo])
    return np.linspace(lo, hi, 60)


def _band(ax, x, samples, color, label):
    q = np.nanquantile(samples, [0.025, 0.5, 0.975], axis=0)
    if x.size > 1:
        ax.fill_between(x, q[0], q[2], color=color, alpha=0.18, lw=0)
        ax.plot(x, q[1], color=color, lw=1.8, label=label)
    else:
        ax.errorbar(x, q[1], yerr=[q[1] - q[0], q[2] - q[1]], fmt="s", color=color, capsize=5, ms=7, label=label)


def _single_rate_text(post):
    return (f"one rate only ({post.rates[0]:.0f} syllables/min): a rate dependence needs at least two rates; "
            "record speech at two or more clearly different rates")


# ---------------------------------------------------------------- figures
def _fig_s_v(rec):
    plt = _plt()
    post = rec.posterior
    grid = _rate_grid(post)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    sliced = _sliced(post)
    fitted_groups = set(_labels(rec))
    for r in post.regions:
        s, v, _, _ = sliced.predict(r, grid)
        _band(axes[0], grid, s, _COLORS[r], f"{_NICE.get(r, r)}: posterior median, 95% band")
        _band(axes[1], grid, v, _COLORS[r], f"{_NICE.get(r, r)}: posterior median, 95% band")
        pts = [g for g in rec.gestures if g.region == r and g.accepted and g.kind == "opening" and g.s_mm > 0
               and g.rate_syl_min is not None and g.rate_group in fitted_groups]
        if pts:
            x = np.array([g.rate_syl_min for g in pts])
            axes[0].plot(x, [g.s_mm for g in pts], ".", color=_COLORS[r], alpha=0.35, ms=4)
            axes[1].plot(x, [g.v_mm_s for g in pts], ".", color=_COLORS[r], alpha=0.35, ms=4)
        for o in post.observations:
            if o.region != r:
                continue
            kw = dict(fmt="o", color=_COLORS[r], mfc="white", mew=1.5, capsize=3, ms=6, zorder=5)
            axes[0].errorbar(o.rate, o.s, yerr=1.96 * o.s_se, **kw)
            axes[1].errorbar(o.rate, o.v, yerr=1.96 * o.v_se, **kw)
    axes[0].set_ylabel("displacement s (mm)")
    axes[1].set_ylabel("mean speed v (mm/s)")
    for ax in axes:
        ax.set_xlabel("speech rate (syllables/min)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[0].set_title("s against rate (open circles: measured means, 95% bars; dots: gestures)", fontsize=9)
    axes[1].set_title(f"v against rate; strategy: {post.strategy.label}", fontsize=9)
    if post.single_rate:
        fig.suptitle(_single_rate_text(post), fontsize=10, color="#a00")
    fig.tight_layout()
    return fig


def _fig_step_fits(rec):
    if not rec.step_fits:
        return None
    plt = _plt()
    order = {lab: i for i, lab in enumerate(_labels(rec))}
    groups = sorted({f.group for f in rec.step_fits}, key=lambda g: order.get(g, len(order)))
    rates = {r["label"]: r["rate"]["mean"] for r in rec.profile.data.get("rates", [])}
    fig, axes = plt.subplots(len(groups), 2, figsize=(11, 3.0 * len(groups)), squeeze=False)
    by_key = {(f.group, f.region): f for f in rec.step_fits}
    for i, lab in enumerate(groups):
        for j, r in enumerate(REGIONS):
            ax = axes[i, j]
            f = by_key.get((lab, r))
            rate = f" ({rates[lab]:.0f} syllables/min)" if lab in rates else ""
            if f is None:
                ax.text(0.5, 0.5, "not identified", ha="center", transform=ax.transAxes)
                ax.set_title(f"{lab}{rate}, {_NICE.get(r, r)}", fontsize=9)
                continue
            m = f.used & np.isfinite(f.x)
            ax.plot(f.t[m], f.x[m], ".", color="k", ms=3, label="tracked")
            other = ~f.used & np.isfinite(f.x)
            ax.plot(f.t[other], f.x[other], "x", color="0.6", ms=3, label="lips touching (not fitted)")
            start = f.t[int(np.argmax(m))] if m.any() else -np.inf
            drawn = f.fit_t >= start
            ax.plot(f.fit_t[drawn], f.fitted[drawn], color=_COLORS[r], lw=1.3,
                    label="fitted response" + (" (gesture fits)" if f.method == "gestures" else ""))
            if m.any():
                lo, hi = float(np.min(f.x[m])), float(np.max(f.x[m]))
                pad = 0.15 * max(hi - lo, 1e-3)
                ax.set_ylim(min(lo, 0.0) - pad, hi + pad)
            for s in f.switches:
                ax.axvline(s, color="0.8", lw=0.5)
            if f.method == "pooled":
                xi = (f"xi = {f.xi:.3f} (pooled over rates, held)" if f.xi_sd == 0
                      else f"xi = {f.xi:.3f}" + ("" if not math.isfinite(f.xi_sd) else f" +- {f.xi_sd:.3f}"))
                wn = f"wn = {f.wn:.1f}" + ("" if not math.isfinite(f.wn_sd) else f" +- {f.wn_sd:.1f}") + " rad/s"
                how = "pooled step response"
            else:
                wn, xi = f"median wn = {f.wn:.1f} rad/s", f"xi = {f.xi:.3f}"
                how = "gesture by gesture"
            ax.set_title(f"{lab}{rate}, {_NICE.get(r, r)} ({how})\n{wn}, {xi}", fontsize=8.5)
            ax.set_ylabel("displacement (mm)")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def _fig_force(rec):
    plt = _plt()
    post = rec.posterior
    grid = _rate_grid(post)
    fig, ax = plt.subplots(figsize=(8, 4))
    sliced = _sliced(post)
    for r in post.regions:
        _, _, _, a = sliced.predict(r, grid)
        _band(ax, grid, a, _COLORS[r], f"{_NICE.get(r, r)} F/m: median, 95% band")
    knee = post.quantities().get("upper_lip.knee")
    if knee is not None:
        med, lo, hi = np.quantile(knee, [0.5, 0.025, 0.975])
        ax.axvline(med, color=_COLORS["upper_lip"], ls="--", lw=1,
                   label=f"upper-lip knee {med:.0f} [{lo:.0f}, {hi:.0f}] syllables/min")
        ax.axvspan(lo, hi, color=_COLORS["upper_lip"], alpha=0.07)
    ax.set_xlabel("speech rate (syllables/min)")
    ax.set_ylabel("force per mass F/m (mm/s$^2$)")
    title = "force per mass against rate (F alone is not identifiable, only F/m)"
    ax.set_title(_single_rate_text(post) if post.single_rate else title, fontsize=9,
                 color="#a00" if post.single_rate else "k")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _chunks(v):
    """Time windows of at most ``_SECONDS_PER_ROW`` over the video's speech, cut in pauses where possible."""
    if v.utterances:
        t0 = max(float(v.t[0]), min(u.start for u in v.utterances) - 0.5)
        t1 = min(float(v.t[-1]), max(u.end for u in v.utterances) + 0.5)
    else:
        t0, t1 = float(v.t[0]), float(v.t[-1])
    out, start = [], t0
    while t1 - start > _SECONDS_PER_ROW:
        limit = start + _SECONDS_PER_ROW
        # the latest pause (between two utterances) before the limit, else the limit itself
        gaps = [0.5 * (a.end + b.start) for a, b in zip(v.utterances, v.utterances[1:])
                if start + 0.3 * _SECONDS_PER_ROW < 0.5 * (a.end + b.start) < limit]
        cut = max(gaps) if gaps else limit
        out.append((start, cut))
        start = cut
    out.append((start, t1))
    return out


def _fig_rate_check(rec):
    if not rec.videos:
        return None
    plt = _plt()
    from matplotlib.transforms import blended_transform_factory

    rows = [(v, a, b) for v in rec.videos for a, b in _chunks(v)]
    colors = _group_colors(rec)
    fig, axes = plt.subplots(len(rows), 1, figsize=(11, 2.5 * len(rows) + 0.4), squeeze=False)
    for k, (ax, (v, a, b)) in enumerate(zip(axes[:, 0], rows)):
        sel = (v.t >= a) & (v.t <= b)
        for r in REGIONS:
            ax.plot(v.t[sel], v.displacement[r][sel], color=_COLORS[r], lw=1.0, label=f"{_NICE[r]}, tracked")
            if r in v.fitted:
                ax.plot(v.t[sel], v.fitted[r][sel], color=_FITTED[r], lw=0.8, ls="--",
                        label=f"{_NICE[r]}, gesture fits")
        trans = blended_transform_factory(ax.transData, ax.transAxes)
        for i, u in enumerate(v.utterances):
            if u.end < a or u.start > b:
                continue
            ax.axvspan(u.start, u.end, color=colors.get(u.group, "0.85"), alpha=0.35, lw=0)
            ax.text(max(u.start, a), 1.02, f"{u.group or 'utterance'} {u.rate:.0f}/min, {u.syllables} syl.",
                    transform=trans, fontsize=7, va="bottom", ha="left", clip_on=False)
        nuc = v.nuclei[(v.nuclei >= a) & (v.nuclei <= b)]
        if nuc.size:
            ax.vlines(nuc, 0.86, 0.98, transform=trans, color="k", lw=1.0,
                      label="syllable nuclei (audio)" if k == 0 else None)
        ax.set_xlim(a, b)
        ax.set_ylabel("opening (mm)")
        ax.grid(alpha=0.25)
        if len(rec.videos) > 1:
            ax.set_title(Path(v.name).name, fontsize=8, loc="right", pad=14)
    axes[-1, 0].set_xlabel("time (s)")
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="upper center", ncol=5, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))
    return fig


_CORNER_KEYS = (("s_ref", "s (mm)"), ("v_ref", "v (mm/s)"), ("wn", "wn (rad/s)"), ("xi", "xi"))


def _fig_corner(rec, region):
    try:
        import corner
    except ImportError:  # pragma: no cover - a dependency of lipcal
        raise ParameterError("the report's posterior figures need the corner package, a dependency of lipcal: "
                             "pip install corner (or reinstall lipcal), then lipcal report PROFILE -o DIR") from None

    post = rec.posterior
    if region not in post.regions:
        return None
    q = post.quantities()
    cols, labels = [], []
    for key, label in _CORNER_KEYS:
        cols.append(q[f"{region}.{key}"])
        labels.append(label)
    if "lambda" in q:
        cols.append(q["lambda"])
        labels.append("speed share")
    x = np.column_stack(cols)
    x = x[np.all(np.isfinite(x), axis=1)]
    x = _thin(x, 4000)
    plt = _plt()
    d = len(labels)
    fig = plt.figure(figsize=(1.9 * d + 0.6, 1.9 * d + 0.9))
    corner.corner(x, fig=fig, bins=25, labels=labels, quantiles=(0.5,), label_kwargs={"fontsize": 9},
                  color=_COLORS.get(region, "k"), plot_datapoints=False, fill_contours=True, smooth=1.0,
                  levels=(0.5, 0.95), max_n_ticks=4)
    axes = np.array(fig.get_axes()).reshape(d, d)
    intervals = {"speed share": (post.estimates["lambda"].lo, post.estimates["lambda"].hi)} if "lambda" in q else {}
    for i, lab in enumerate(labels):
        med, lo, hi = np.quantile(x[:, i], [0.5, 0.025, 0.975])
        lo, hi = intervals.get(lab, (lo, hi))
        axes[i, i].set_title(f"{lab}\n{med:.3g} [{lo:.3g}, {hi:.3g}]", fontsize=8)
    for ax in axes.ravel():
        ax.tick_params(labelsize=7)
    ref = post.reference_rate
    fig.suptitle(f"{_NICE.get(region, region)}: posterior at the reference rate {ref:.0f} syllables/min\n"
                 "(titles: median [95% interval]; contours: 50% and 95%)", fontsize=9)
    fig.subplots_adjust(top=1 - 0.9 / fig.get_figheight())
    return fig


# ----------------------------------------------------------------- tables
def _table(headers, rows, cls=""):
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
    attr = f" class='{cls}'" if cls else ""
    return f"<table{attr}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _g(x, digits=3):
    """``digits`` significant digits, never in e-notation below a million (12345, not 1.23e+04)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if 10 ** digits <= abs(x) < 1e6:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def _mi(med, lo, hi, digits=3):
    """``median [lo, hi]``."""
    return f"{_g(med, digits)} [{_g(lo, digits)}, {_g(hi, digits)}]"


_MAIN_PARAMETERS = ("lambda", "xi", "wn", "s_ref", "v_ref", "force_per_mass_ref", "gain", "value", "slope",
                    "intercept", "knee", "at_knee", "slope_low", "slope_high")


def _sections(rec):
    from .gestures import REJECTION_REASONS

    post, prof = rec.posterior, rec.profile
    diag = prof.data.get("diagnostics", {})
    tables = rec.tables()
    out = []
    # rate groups
    rows = []
    n_utts = {}
    for v in rec.videos:
        for u in v.utterances:
            n_utts[u.group] = n_utts.get(u.group, 0) + 1
    for r in prof.data.get("rates", []):
        lo, hi = r["rate"]["ci95"]
        rows.append([r["label"], _mi(r["rate"]["mean"], lo, hi), r.get("syllables", "-"), n_utts.get(r["label"], "-")]
                    + [r.get(reg, {}).get("gestures", "-") for reg in REGIONS])
    out.append(("Rate groups", _table(["group", "rate (syllables/min), mean [95% interval]", "syllables",
                                       "utterances", "upper-lip openings used", "lower-lip openings used"], rows)
                + "<p>The groups are the utterances sorted by rate, a new group where the rate jumps by more than "
                  "12% (or as given in an utterances file).</p>"))
    # kinematics at each rate
    rows = [[t["rate_group"], _NICE.get(t["region"], t["region"]), _mi(t["rate_syl_min"], t["rate_lo"], t["rate_hi"]),
             _mi(t["s_mm"], t["s_mm_lo"], t["s_mm_hi"]), _mi(t["v_mm_s"], t["v_mm_s_lo"], t["v_mm_s_hi"]),
             _mi(t["wn_rad_s"], t["wn_rad_s_lo"], t["wn_rad_s_hi"]),
             _mi(t["force_per_mass_mm_s2"], t["force_per_mass_mm_s2_lo"], t["force_per_mass_mm_s2_hi"], 4)]
            for t in tables["rates"]["rows"]]
    out.append(("Kinematics at each rate (posterior median [95% interval])", _table(
        ["group", "lip", "rate (syllables/min)", "s (mm)", "v (mm/s)", "wn (rad/s)", "F/m (mm/s^2)"], rows)))
    # parameters
    rows = [[p["parameter"], p["meaning"], p["unit"] or "-", _mi(p["median"], p["lo"], p["hi"], 4)]
            for p in tables["parameters"]["rows"] if p["quantity"] in _MAIN_PARAMETERS]
    note = ("<p>Every number is the posterior median with the central 95% interval (the speed share: the "
            "highest-density 95% interval, which may reach its bound). The profile JSON keeps means and sds; "
            "quantities such as the force slopes are heavy-tailed, and their median and interval say more.</p>")
    out.append(("Parameters (posterior median [95% interval])",
                _table(["parameter", "meaning", "unit", "median [95% interval]"], rows) + note))
    # strategy
    st = post.strategy
    rows = [[k, f"{v:.3f}"] for k, v in st.probabilities.items()]
    rows += [[f"{p['meaning']}, {_NICE.get(p['region'], p['region'])}", _mi(p["median"], p["lo"], p["hi"])]
             for p in tables["parameters"]["rows"] if p["quantity"] in ("elasticity_v", "elasticity_s")]
    body = (_table(["quantity", "probability or median [95% interval]"], rows) if rows else "")
    out.append((f"Strategy: {st.label}", body + f"<p>{html.escape(st.note)}</p>"))
    # gestures
    rows = []
    for r in REGIONS:
        mine = [g for g in rec.gestures if g.region == r]
        if mine:
            rows.append([_NICE[r], "accepted", sum(g.accepted for g in mine),
                         "fitted; an opening inside an utterance of a fitted rate group is a point of the s and v "
                         "figure"])
        for why, n in sorted(rec.rejected.get(r, {}).items()):
            rows.append([_NICE.get(r, r), f"rejected: {why}", n, REJECTION_REASONS.get(why, "(no explanation)")])
    if rows:
        out.append(("Gestures, and why any were rejected", _table(["lip", "gestures", "count", "what it means"], rows)
                    + "<p>Each rate group's observation comes from the pooled step-response fit's openings, or "
                      "(where that cannot resolve them: fast rates, lips touching) from these gesture fits. "
                      "Every gesture is in the gestures CSV beside the profile.</p>"))
    # utterances
    rows = []
    for v in rec.videos:
        for i, u in enumerate(v.utterances):
            n_nuc = int(np.sum((v.nuclei >= u.start - 0.05) & (v.nuclei <= u.end + 0.05)))
            rows.append([v.name, i, f"{u.start:.2f}", f"{u.end:.2f}", u.syllables, n_nuc, f"{u.rate:.1f}",
                         u.group or "-", u.source])
    if rows:
        out.append(("Utterances", _table(["video", "#", "start (s)", "end (s)", "syllables", "nuclei in the audio",
                                          "rate (syllables/min)", "group", "syllables from"], rows)))
    # equations
    eq_rows = [[f.group, _NICE.get(f.region, f.region),
                "step response (least squares)" if f.method == "pooled" else "gesture by gesture", f.equation]
               for f in rec.step_fits]
    for r, eq in rec.sindy.items():
        eq_rows.append(["all rates", _NICE.get(r, r), "discrete SINDy (pysindy)", eq])
    if eq_rows:
        out.append(("Identified equations (x in mm, t in s)", _table(["rates", "lip", "method", "equation"], eq_rows)))
    if rec.libraries:
        rows = [[_NICE.get(r, r), c.get("chosen"), _g(c.get("bic_linear"), 5), _g(c.get("bic_cubic"), 5),
                 _g(c.get("heldout_linear_mm"), 4), _g(c.get("heldout_cubic_mm"), 4), _g(c.get("cubic_coefficient"))]
                for r, c in rec.libraries.items()]
        out.append(("Linear or cubic stiffness", _table(
            ["lip", "chosen", "BIC linear", "BIC cubic", "held-out rmse linear (mm)", "held-out rmse cubic (mm)",
             "x^3 coefficient (1/(mm^2 s^2))"], rows)))
    # diagnostics
    rows = [[n, f"{t:.1f}"] for n, t in zip(post.names, post.tau)]
    rows += [["acceptance fraction", f"{post.acceptance_fraction:.3f}"], ["steps", post.n_steps],
             ["walkers", post.n_walkers], ["burn-in (steps)", post.burn], ["thinning (steps)", post.thin],
             ["samples kept", post.samples.shape[0]], ["seed", post.seed]]
    diag_html = ("<p>The chain ran until it was 50 autocorrelation times long and the estimate of them was stable "
                 "to 5%.</p>" + _table(["autocorrelation time (steps) / quantity", "value"], rows))
    warn = diag.get("warnings", [])
    if warn:
        diag_html += "<h3>Warnings</h3><ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in warn) + "</ul>"
    out.append(("Sampler diagnostics", diag_html))
    return out


_CSS = """body{font-family:sans-serif;max-width:1120px;margin:1em auto;color:#222;padding:0 8px}
table{border-collapse:collapse;margin:0.5em 0;font-size:13px}td,th{border:1px solid #ccc;padding:2px 6px;
vertical-align:top}th{background:#f3f3f3}img{max-width:100%;height:auto}h1{font-size:1.4em;margin:0.3em 0}
h2{border-bottom:1px solid #ddd;font-size:1.15em}figure{margin:0 0 1.2em 0}figcaption{font-size:13px;color:#444}
.note{background:#fff3f3;border-left:4px solid #c00;padding:6px 10px}.meta{font-size:12px;color:#555}"""

_FIGURES = (
    ("s_v_rate", "Displacement s and mean speed v against speech rate", _fig_s_v,
     "Lines and bands: posterior median and 95% band of the fitted model; open circles: the measured mean of each "
     "rate group with its 95% error bar; dots: each accepted opening gesture at its utterance's rate."),
    ("step_fits", "Fitted step responses, every rate group", _fig_step_fits,
     "One trajectory per rate group and lip (the longest) with the fitted response; grey lines: target changes. "
     "Where the pooled fit could not resolve a group's openings, the gesture-by-gesture fits are drawn."),
    ("force_rate", "Force per mass against rate", lambda rec: _fig_force(rec),
     "F/m (mm/s^2) of each lip, posterior median and 95% band over the rates measured."),
    ("rate_check", "Lips, utterances and syllable nuclei over time", _fig_rate_check,
     "Tracked lip opening (solid) and the gesture fits (dashed); shaded: the utterances, coloured by rate group, "
     "with their rate and syllables; black ticks: the syllable nuclei found in the audio. Check by eye that the "
     "utterances and nuclei fall where the lips move."),
    ("corner_upper_lip", "Posterior of the upper lip (natural units)", lambda rec: _fig_corner(rec, "upper_lip"),
     "One- and two-dimensional marginals of the upper lip's s, v and wn at the reference rate, xi and the speed "
     "share; titles: median [95% interval]."),
    ("corner_lower_lip", "Posterior of the lower lip (natural units)", lambda rec: _fig_corner(rec, "lower_lip"),
     "The same for the lower lip."),
)


def write_report(result, directory):
    """Write ``report.html`` (figures embedded) and its PNGs into ``directory``.

    Parameters
    ----------
    result : lipcal.fit.FitResult or lipcal.results.FitRecord
    directory : str or Path
        Created if missing (its parent must exist).

    Returns
    -------
    ReportFiles
    """
    directory = Path(directory)
    if not directory.exists():
        if not directory.parent.is_dir():
            raise ParameterError(f"cannot write the report into {directory}: {directory.parent} does not exist")
        directory.mkdir()
    if not directory.is_dir():
        raise ParameterError(f"{directory} is not a folder; give a folder for the report")
    rec = _record(result)
    post = rec.posterior
    images, parts = [], []
    for name, title, make, caption in _FIGURES:
        fig = make(rec)
        if fig is None:
            continue
        payload = _png(fig)
        path = directory / f"{name}.png"
        atomic_write_bytes(path, payload)
        images.append(path)
        b64 = base64.b64encode(payload).decode("ascii")
        parts.append(f"<figure id='{name}'><img alt='{html.escape(title)}' src='data:image/png;base64,{b64}'>"
                     f"<figcaption><b>{html.escape(title)}.</b> {html.escape(caption)}</figcaption></figure>")
        if name == "s_v_rate" and post.single_rate:
            parts.append(f"<p class='note'><b>{html.escape(_single_rate_text(post).capitalize())}.</b> The profile "
                         "holds every number at that rate, a constant force and the strategy undetermined.</p>")
    tables = "".join(f"<h2>{html.escape(t)}</h2>{body}" for t, body in _sections(rec))
    prov = rec.profile.data["provenance"]
    src = ", ".join(f"{s['path']} (sha256 {s['sha256'][:12]})" for s in prov.get("sources", [])) or "none"
    page = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>lipcal fit report</title>"
            f"<style>{_CSS}</style></head><body><h1>lipcal fit: {html.escape(post.strategy.label)}, "
            f"{len(post.rates)} rate{'s' if len(post.rates) != 1 else ''} "
            f"({', '.join(f'{r:.0f}' for r in post.rates)} syllables/min)</h1>"
            f"{''.join(parts)}{tables}"
            f"<h2>Provenance</h2><p class='meta'>lipcal {html.escape(prov['lipcal_version'])}, seed "
            f"{prov.get('seed')}, created {html.escape(prov['created'])}; sources: {html.escape(src)}. "
            "Redraw this report from the files kept beside the profile with lipcal report PROFILE -o DIR.</p>"
            "</body></html>")
    out = directory / "report.html"
    atomic_write_bytes(out, page.encode("utf-8"))
    return ReportFiles(html=out, images=tuple(images))


def redraw_report(profile, directory):
    """Draw the report again from the files ``lipcal fit`` kept beside ``profile``, without refitting.

    Raises
    ------
    ParameterError
        A kept file is missing or damaged (named in the message).
    """
    from .results import FitRecord

    return write_report(FitRecord.read(profile), directory)
