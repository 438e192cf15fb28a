"""A corpus speaker's results folder: when it is finished, and its parameters read back.

:func:`lipcal.corpus.fit_speaker` writes ``OUTDIR/<speaker>`` in one atomic
rename, with ``profile.json`` and :data:`RESULT_FILE` (the run's record:
seconds, worker, warnings) inside. The corpus summary
(:func:`lipcal.corpus.summary_rows`) and the population priors
(:func:`lipcal.population.speaker_table`) both read such folders through this
module, which imports neither of them.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> is_finished(d)
False
>>> _ = (d / "profile.json").write_text("{}")
>>> _ = (d / RESULT_FILE).write_text('{"seconds": 1.5}')
>>> is_finished(d), read_result(d)["seconds"]
(True, 1.5)
>>> vals, label, share = speaker_values({"regions": {"lower_lip": {
...     "xi": {"mean": 0.3, "ci95": [0.25, 0.35]}, "force": {"model": "linear"}}}})
>>> vals[("lower_lip", "xi")], vals[("lower_lip", "force_model")], label, share
((0.3, 0.25, 0.35), 'linear', '', None)
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["RESULT_FILE", "SUMMARY_PARAMETERS", "is_finished", "read_result", "speaker_values"]

RESULT_FILE = "result.json"
"""The record of a finished speaker's run, written last into its folder."""

SUMMARY_PARAMETERS = ("xi", "wn", "s_ref", "v_ref", "force_slope")
"""Per-region parameters of the corpus summary (``force_slope``: dF/dR of a linear force, the low slope of a
piecewise-linear one)."""


def is_finished(folder):
    """Whether ``folder`` holds a finished speaker's results (``profile.json`` and :data:`RESULT_FILE`).

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    bool
    """
    folder = Path(folder)
    return (folder / RESULT_FILE).is_file() and (folder / "profile.json").is_file()


def read_result(folder):
    """The run record (:data:`RESULT_FILE`) of a finished speaker's folder, as a dict.

    Parameters
    ----------
    folder : str or Path
        A folder for which :func:`is_finished` is true.

    Returns
    -------
    dict
        ``speaker, videos, seed, seconds, worker, warnings``.
    """
    return json.loads((Path(folder) / RESULT_FILE).read_text("utf-8"))


def _estimate(d):
    return None if d is None else (d["mean"], d["ci95"][0], d["ci95"][1])


def _force_slope(block):
    if block.get("model") == "linear":
        return _estimate(block.get("slope"))
    if block.get("model") == "piecewise_linear":
        return _estimate(block.get("slope_low"))
    return None


def speaker_values(profile_dict):
    """A profile's summary values: per region the parameters' estimates, its force model and its strategy.

    Parameters
    ----------
    profile_dict : dict
        A profile as stored in ``profile.json``.

    Returns
    -------
    values : dict
        ``{(region, parameter): (mean, lo, hi) or None}`` for each of :data:`SUMMARY_PARAMETERS`, and
        ``{(region, "force_model"): str}``.
    label : str
        The strategy's label (``""`` if none).
    speed_share : tuple of float or None
        ``(mean, lo, hi)`` of the strategy's speed share.
    """
    vals = {}
    for r, block in profile_dict["regions"].items():
        for p in ("xi", "wn", "s_ref", "v_ref"):
            vals[(r, p)] = _estimate(block.get(p))
        vals[(r, "force_slope")] = _force_slope(block.get("force", {}))
        vals[(r, "force_model")] = block.get("force", {}).get("model", "")
    st = profile_dict.get("strategy", {})
    return vals, st.get("label", ""), _estimate(st.get("speed_share"))
