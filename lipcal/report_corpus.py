"""The corpus summary page: every speaker's parameters with intervals, and plots of their spread.

Like :mod:`lipcal.report`, the only other module that imports matplotlib (lazily).
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

from .profile import atomic_write_bytes

__all__ = ["write_corpus_report"]

_CSS = """body{font-family:sans-serif;max-width:1300px;margin:1em auto;color:#222}
table{border-collapse:collapse;margin:0.5em 0;font-size:12px}td,th{border:1px solid #ccc;padding:2px 5px}
th{background:#f3f3f3}img{max-width:100%}h2{border-bottom:1px solid #ddd}.failed{color:#a00}"""


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    _plt().close(fig)
    return buf.getvalue()


def _floats(rows, key):
    out = []
    for r in rows:
        try:
            out.append((r["speaker"], float(r[key]), float(r[key + "_lo"]), float(r[key + "_hi"])))
        except (KeyError, ValueError):
            continue
    return out


def _fig_strategies(ok):
    plt = _plt()
    labels = ["keep_velocity", "keep_amplitude", "mixed", "undetermined"]
    labels += sorted({r["strategy"] for r in ok} - set(labels))
    counts = [sum(r["strategy"] == lab for r in ok) for lab in labels]
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.bar(range(len(labels)), counts, color="#4a7ab0")
    ax.set_xticks(range(len(labels)), labels, rotation=20)
    ax.set_ylabel("speakers")
    ax.set_title("Strategies")
    return fig


def _fig_spread(ok, param, unit):
    plt = _plt()
    regions = sorted({k.split(".")[0] for r in ok for k in r if k.endswith("." + param)})
    if not regions:
        return None
    fig, axes = plt.subplots(1, len(regions), figsize=(5 * len(regions), 3.2), squeeze=False)
    for ax, region in zip(axes[0], regions):
        vals = _floats(ok, f"{region}.{param}")
        pooled = {s: (m, lo, hi) for s, m, lo, hi in _floats(ok, f"{region}.{param}_pooled")}
        for i, (spk, m, lo, hi) in enumerate(vals):
            ax.errorbar(m, i, xerr=[[m - lo], [hi - m]], fmt="o", color="#4a7ab0", capsize=3)
            if spk in pooled:
                pm, plo, phi = pooled[spk]
                ax.errorbar(pm, i - 0.25, xerr=[[pm - plo], [phi - pm]], fmt="s", color="#c05030", capsize=3)
        ax.set_yticks(range(len(vals)), [v[0] for v in vals])
        ax.set_xlabel(f"{param} ({unit})" if unit else param)
        ax.set_title(region + (" (blue: own 95%, red: pooled)" if pooled else " (95% intervals)"))
    return fig


def write_corpus_report(rows, directory, *, population=None):
    """Write ``summary.html`` (figures embedded) and its PNGs into ``directory``.

    Parameters
    ----------
    rows : sequence of dict
        :func:`lipcal.corpus.summary_rows`.
    directory : str or Path
        An existing folder.
    population : lipcal.population.PopulationModel, optional

    Returns
    -------
    Path
        The HTML page.
    """
    directory = Path(directory)
    ok = [r for r in rows if r.get("status") == "ok"]
    parts = []
    figures = [("strategies", "Strategies", lambda: _fig_strategies(ok)),
               ("damping", "Damping ratios", lambda: _fig_spread(ok, "xi", "")),
               ("force_slope", "Force slopes (dF/dR)", lambda: _fig_spread(ok, "force_slope", "mm/s^2 per syl/min")),
               ("wn", "Natural frequencies at the reference rate", lambda: _fig_spread(ok, "wn", "rad/s"))]
    if ok:
        for name, title, make in figures:
            fig = make()
            if fig is None:
                continue
            payload = _png(fig)
            atomic_write_bytes(directory / f"summary_{name}.png", payload)
            b64 = base64.b64encode(payload).decode("ascii")
            parts.append(f"<h2>{html.escape(title)}</h2><img alt='{name}' src='data:image/png;base64,{b64}'>")
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = "".join(
        f"<tr class='{'failed' if r.get('status') != 'ok' else ''}'>"
        + "".join(f"<td>{html.escape(str(r.get(c, '')))}</td>" for c in cols) + "</tr>" for r in rows)
    pop = ""
    if population is not None:
        prow = "".join(f"<tr><td>{d['region']}</td><td>{d['parameter']}</td><td>{d['n']}</td>"
                       f"<td>{d['mu']:.4g}</td><td>{d['tau']:.3g} ({d['scale']} scale)</td></tr>"
                       for d in population.summary())
        pop = ("<h2>Population (empirical Bayes, normal-normal)</h2><table><tr><th>region</th><th>parameter</th>"
               f"<th>speakers</th><th>mu</th><th>tau</th></tr>{prow}</table>")
    n_fail = len(rows) - len(ok)
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>lipcal corpus</title><style>{_CSS}</style>"
            f"</head><body><h1>lipcal fit-corpus: {len(ok)} speakers fitted, {n_fail} failed</h1>"
            f"<h2>Speakers</h2><table><tr>{head}</tr>{body}</table>{pop}{''.join(parts)}</body></html>")
    out = directory / "summary.html"
    atomic_write_bytes(out, page.encode("utf-8"))
    return out
