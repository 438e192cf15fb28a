"""The uncertainty report of ``lipcal fit``: one self-contained HTML file and its PNG figures.

This is the only module of lipcal that imports matplotlib (Agg backend), and it
is imported only when a report is asked for.

Figures (each also written as a PNG beside the HTML, which embeds them):

* ``trajectories.png``: tracked lip displacements with the gestures marked;
* ``step_fits.png``: the identified responses over the data, per rate and region;
* ``s_v_rate.png``: ``s`` and ``v`` against rate, posterior mean and 95% band,
  with the measured means and their 95% error bars;
* ``force_rate.png``: force per mass ``F/m`` against rate with its band, and the
  upper lip's knee with its interval;
* ``corner.png``: the posterior's one- and two-dimensional marginals (drawn here,
  no corner package);

and tables: the identified equations (step response and discrete SINDy) per
region, the linear/cubic library comparison, the posterior estimates, and the
diagnostics (autocorrelation times, acceptance, gestures used and rejected and
why, warnings).

Examples
--------
>>> import tempfile, pathlib
>>> from lipcal.fit import fit_observations
>>> from lipcal.infer import observations_from_profile
>>> from lipcal.profile import default_profile
>>> res = fit_observations(observations_from_profile(default_profile(), [190.0], n=20))
>>> out = write_report(res, pathlib.Path(tempfile.mkdtemp()))
>>> out.html.name, sorted(p.name for p in out.images)[:2]
('report.html', ['corner.png', 'force_rate.png'])
"""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ParameterError
from .profile import REGIONS, atomic_write_bytes

__all__ = ["ReportFiles", "write_report"]

_COLORS = {"upper_lip": "#1f77b4", "lower_lip": "#d62728"}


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
    fig.savefig(buf, format="png", dpi=80)
    _plt().close(fig)
    return buf.getvalue()


# ---------------------------------------------------------------- figures
def _fig_trajectories(res):
    if not res.tracks:
        return None
    plt = _plt()
    n = len(res.tracks)
    fig, axes = plt.subplots(n, 1, figsize=(11, 2.6 * n), squeeze=False)
    scale = res.profile.data["mm_per_px"]["value"] or 1.0
    for i, (ax, tr) in enumerate(zip(axes[:, 0], res.tracks)):
        for r, x in (("upper_lip", tr.upper_lip_px), ("lower_lip", tr.lower_lip_px)):
            ax.plot(tr.t, x * scale, color=_COLORS[r], lw=1, label=r.replace("_", " "))
            if i < len(res.gesture_fits):
                for g in res.gesture_fits[i][r].gestures:
                    ax.axvline(g.onset, color=_COLORS[r], lw=0.6, alpha=0.5,
                               ls="-" if g.kind == "opening" else ":")
        ax.set_ylabel("displacement (mm)")
        ax.set_title(f"video {i + 1}: tracked lips, gesture onsets (solid opening, dotted closing)", fontsize=9)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def _fig_step_fits(res):
    keys = [k for k in res.identification if k in res.trajectories]
    if not keys:
        return None
    plt = _plt()
    labels = list(dict.fromkeys(k[0] for k in keys))
    fig, axes = plt.subplots(len(labels), 2, figsize=(11, 2.6 * len(labels)), squeeze=False)
    for i, lab in enumerate(labels):
        for j, r in enumerate(REGIONS):
            ax = axes[i, j]
            ident = res.identification.get((lab, r))
            trajs = res.trajectories.get((lab, r), [])
            if ident is None or not trajs:
                ax.text(0.5, 0.5, "not identified", ha="center", transform=ax.transAxes)
                continue
            pred = ident.predict(trajs)
            k = max(range(len(trajs)), key=lambda i: trajs[i].t.size)   # the longest trajectory
            tr, p = trajs[k], pred[k]
            m = tr.used
            ax.plot(tr.t[m], tr.x[m], ".", color="k", ms=3, label="tracked")
            ax.plot(tr.t[~m], tr.x[~m], "x", color="0.6", ms=3, label="lips touching (not fitted)")
            # Before the first fitted frame the response is unconstrained (the lips touch there):
            # draw it from there on, and scale the axis to the data, not to that transient.
            first = int(np.argmax(m)) if m.any() else 0
            ax.plot(tr.t[first:], p[first:], color=_COLORS[r], lw=1.2, label="fitted response")
            if m.any():
                lo, hi = float(np.min(tr.x[m])), float(np.max(tr.x[m]))
                pad = 0.15 * max(hi - lo, 1e-3)
                ax.set_ylim(min(lo, 0.0) - pad, hi + pad)
            for s in ident.switches_[k]:
                ax.axvline(s, color="0.8", lw=0.5)
            ax.set_title(f"{lab}, {r.replace('_', ' ')}: wn = {ident.wn_:.1f} +- {ident.wn_sd_:.1f} rad/s, "
                         + (f"xi = {ident.xi_:.3f} (pooled over rates, held)" if ident.xi_sd_ == 0
                            else f"xi = {ident.xi_:.3f} +- {ident.xi_sd_:.3f}"), fontsize=9)
            ax.set_ylabel("mm")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def _rate_grid(post):
    lo, hi = post.valid_range
    if hi <= lo:
        return np.array([lo])
    return np.linspace(lo, hi, 60)


def _band(ax, x, samples, color, label):
    q = np.nanquantile(samples, [0.025, 0.5, 0.975], axis=0)
    if x.size > 1:
        ax.fill_between(x, q[0], q[2], color=color, alpha=0.2, lw=0)
        ax.plot(x, q[1], color=color, lw=1.5, label=label)
    else:
        ax.errorbar(x, q[1], yerr=[q[1] - q[0], q[2] - q[1]], fmt="s", color=color, capsize=4, label=label)


def _thin(samples, n=400):
    if samples.shape[0] <= n:
        return samples
    idx = np.linspace(0, samples.shape[0] - 1, n).astype(int)
    return samples[idx]


def _fig_s_v(res):
    plt = _plt()
    post = res.posterior
    grid = _rate_grid(post)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    from .infer import Posterior  # noqa: F401  (type of res.posterior)

    sub = _thin(post.samples)
    sliced = _sliced(post, sub)
    for r in post.regions:
        s, v, _, _ = sliced.predict(r, grid)
        _band(axes[0], grid, s, _COLORS[r], f"{r.replace('_', ' ')} (posterior, 95%)")
        _band(axes[1], grid, v, _COLORS[r], f"{r.replace('_', ' ')} (posterior, 95%)")
        for o in post.observations:
            if o.region != r:
                continue
            axes[0].errorbar(o.rate, o.s, yerr=1.96 * o.s_se, fmt="o", color=_COLORS[r], mfc="white", capsize=3)
            axes[1].errorbar(o.rate, o.v, yerr=1.96 * o.v_se, fmt="o", color=_COLORS[r], mfc="white", capsize=3)
    axes[0].set_ylabel("displacement s (mm)")
    axes[1].set_ylabel("mean speed v (mm/s)")
    for ax in axes:
        ax.set_xlabel("speech rate (syllables/min)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("s against rate (circles: measured means, 95% error bars)", fontsize=9)
    axes[1].set_title(f"v against rate; strategy: {post.strategy.label}", fontsize=9)
    fig.tight_layout()
    return fig


def _sliced(post, samples):
    from dataclasses import replace

    return replace(post, samples=samples)


def _fig_force(res):
    plt = _plt()
    post = res.posterior
    grid = _rate_grid(post)
    fig, ax = plt.subplots(figsize=(7, 3.8))
    sliced = _sliced(post, _thin(post.samples))
    for r in post.regions:
        _, _, _, a = sliced.predict(r, grid)
        _band(ax, grid, a, _COLORS[r], f"{r.replace('_', ' ')} F/m")
    knee = post.estimates.get("upper_lip.knee")
    if knee is not None:
        ax.axvline(knee.mean, color=_COLORS["upper_lip"], ls="--", lw=1, label=f"upper-lip knee {knee.mean:.0f}")
        ax.axvspan(knee.lo, knee.hi, color=_COLORS["upper_lip"], alpha=0.07)
    ax.set_xlabel("speech rate (syllables/min)")
    ax.set_ylabel("force per mass F/m (mm/s$^2$)")
    ax.set_title("force per mass against rate (F alone is not identifiable)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _fig_corner(res, bins=20):
    plt = _plt()
    post = res.posterior
    x = _thin(post.samples, 1500)
    names = list(post.names)
    d = len(names)
    fig, axes = plt.subplots(d, d, figsize=(1.35 * d + 1, 1.35 * d + 1), squeeze=False)
    for i in range(d):
        for j in range(d):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(x[:, i], bins=bins, color="0.3", histtype="step")
                lo, hi = np.quantile(x[:, i], [0.025, 0.975])
                ax.axvline(lo, color="0.5", ls=":", lw=0.8)
                ax.axvline(hi, color="0.5", ls=":", lw=0.8)
                ax.set_yticks([])
            else:
                ax.hist2d(x[:, j], x[:, i], bins=bins, cmap="Greys")
            if i < d - 1:
                ax.set_xticks([])
            else:
                ax.set_xlabel(names[j], fontsize=6, rotation=30)
            if j > 0 or i == 0:
                ax.set_yticks([]) if i != j else None
            else:
                ax.set_ylabel(names[i], fontsize=6, rotation=30)
            ax.tick_params(labelsize=5)
    fig.suptitle("posterior (sampled parameters; dotted: 95% intervals)", fontsize=9)
    fig.subplots_adjust(wspace=0.05, hspace=0.05)
    return fig


# ----------------------------------------------------------------- tables
def _table(headers, rows):
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(e):
    return f"{e.mean:.4g} [{e.lo:.4g}, {e.hi:.4g}] (sd {e.sd:.3g})"


def _sections(res):
    post = res.posterior
    prof = res.profile
    out = []
    rows = [[g.label, _fmt(g.rate), g.syllables, len(g.utterances)] +
            [len(g.gestures.get(r, ())) for r in REGIONS] for g in res.groups]
    out.append(("Rates", _table(["group", "rate (syllables/min)", "syllables", "utterances",
                                 "upper-lip gestures", "lower-lip gestures"], rows)))
    rows = [[k, _fmt(e)] for k, e in post.estimates.items() if not k.endswith("tau_xi")]
    out.append(("Posterior estimates (mean [95% interval])", _table(["parameter", "estimate"], rows)))
    st = post.strategy
    rows = [[k, f"{v:.3f}"] for k, v in st.probabilities.items()]
    rows += [[f"d log v / d log R, {r}", _fmt(e)] for r, e in st.elasticity_v.items()]
    rows += [[f"d log s / d log R, {r}", _fmt(e)] for r, e in st.elasticity_s.items()]
    out.append((f"Strategy: {st.label}", _table(["quantity", "value"], rows) + f"<p>{html.escape(st.note)}</p>"))
    eq_rows = []
    for (lab, r), ident in res.identification.items():
        eq_rows.append([lab, r, "step response (least squares)", ident.equation_])
    for r, eq in res.sindy.items():
        eq_rows.append(["all rates", r, "discrete SINDy (pysindy)", eq])
    if eq_rows:
        out.append(("Identified equations", _table(["rates", "region", "method", "equation"], eq_rows)))
    if res.libraries:
        rows = [[r, c.chosen, f"{c.bic_linear:.1f}", f"{c.bic_cubic:.1f}", f"{c.heldout_linear:.4f}",
                 f"{c.heldout_cubic:.4f}", f"{c.cubic_coefficient:.3g}"] for r, c in res.libraries.items()]
        out.append(("Linear or cubic stiffness", _table(
            ["region", "chosen", "BIC linear", "BIC cubic", "held-out rmse linear (mm)", "held-out rmse cubic (mm)",
             "x^3 coefficient"], rows)))
    rows = [[n, f"{t:.1f}"] for n, t in zip(post.names, post.tau)]
    rows += [["acceptance fraction", f"{post.acceptance_fraction:.3f}"], ["steps", post.n_steps],
             ["walkers", post.n_walkers], ["burn-in", post.burn], ["thinning", post.thin],
             ["samples kept", post.samples.shape[0]], ["seed", post.seed]]
    rej = []
    for r, reasons in res.rejected.items():
        for why, n in reasons.items():
            rej.append([r, why, n])
    diag = _table(["autocorrelation time (steps) / quantity", "value"], rows)
    if rej:
        diag += "<h3>Gestures rejected</h3>" + _table(["region", "reason", "count"], rej)
    warn = prof.data["diagnostics"].get("warnings", [])
    if warn:
        diag += "<h3>Warnings</h3><ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in warn) + "</ul>"
    out.append(("Diagnostics", diag))
    return out


_CSS = """body{font-family:sans-serif;max-width:1100px;margin:1em auto;color:#222}
table{border-collapse:collapse;margin:0.5em 0;font-size:13px}td,th{border:1px solid #ccc;padding:2px 6px}
th{background:#f3f3f3}img{max-width:100%}h2{border-bottom:1px solid #ddd}"""


def write_report(result, directory):
    """Write ``report.html`` (images embedded) and the PNGs into ``directory``.

    Parameters
    ----------
    result : lipcal.fit.FitResult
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
    figures = [("trajectories", "Tracked trajectories and gestures", _fig_trajectories),
               ("step_fits", "Identified step responses over the data", _fig_step_fits),
               ("s_v_rate", "Displacement and speed against rate", _fig_s_v),
               ("force_rate", "Force per mass against rate", _fig_force),
               ("corner", "Posterior", _fig_corner)]
    images, parts = [], []
    for name, title, make in figures:
        fig = make(result)
        if fig is None:
            continue
        payload = _png(fig)
        path = directory / f"{name}.png"
        atomic_write_bytes(path, payload)
        images.append(path)
        b64 = base64.b64encode(payload).decode("ascii")
        parts.append(f"<h2>{html.escape(title)}</h2><img alt='{name}' src='data:image/png;base64,{b64}'>")
    tables = "".join(f"<h2>{html.escape(t)}</h2>{body}" for t, body in _sections(result))
    prov = result.profile.data["provenance"]
    src = ", ".join(f"{s['path']} (sha256 {s['sha256'][:12]})" for s in prov.get("sources", [])) or "none"
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>lipcal fit report</title>"
            f"<style>{_CSS}</style></head><body><h1>lipcal fit: uncertainty report</h1>"
            f"<p>lipcal {html.escape(prov['lipcal_version'])}, seed {prov.get('seed')}, created "
            f"{html.escape(prov['created'])}; sources: {html.escape(src)}</p>"
            f"{tables}{''.join(parts)}</body></html>")
    out = directory / "report.html"
    atomic_write_bytes(out, page.encode("utf-8"))
    return ReportFiles(html=out, images=tuple(images))
