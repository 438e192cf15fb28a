"""Curves for other tools: per-frame CSV, ARKit blendshapes (Live Link Face CSV), Rhubarb mouth cues.

Each format has a function that returns the file's text and a writer that
writes it atomically (temp file beside the target, then rename; a failure
leaves the target as it was). All are deterministic (fixed number formats,
fixed column and key order: the same animation gives byte-identical files).

* **Per-frame curves** (:func:`curves_csv`, :func:`write_curves_csv`): columns
  ``frame, t, upper_lip_mm, lower_lip_mm, width_mm, protrusion_mm, viseme,
  viseme_name`` (the visible displacements of
  :class:`~lipcal.synth.animation.Animation`, the viseme id and name of
  :data:`lipcal.synth.visemes.VISEMES`); t with 6 decimals, mm with 4.
* **ARKit blendshapes** in Live Link Face's CSV, its timecode as recordings
  write it (:func:`~lipcal.synth.arkit.arkit_csv`, :func:`write_arkit_csv`;
  the mapping and the timecode: :mod:`lipcal.synth.arkit`).
* **Rhubarb Lip Sync mouth cues**, Rhubarb's JSON or TSV, with its
  ``--extendedShapes`` restriction and its truncated duration
  (:func:`~lipcal.synth.rhubarb.rhubarb_cues`, :func:`write_rhubarb_json`,
  :func:`write_rhubarb_tsv`; the shapes and formats: :mod:`lipcal.synth.rhubarb`).

Examples
--------
>>> import tempfile, pathlib, json
>>> from lipcal.synth import animate
>>> anim = animate("八百", rate=190)
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> write_rhubarb_json(anim, d / "cues.json")
>>> [c["value"] for c in json.loads((d / "cues.json").read_text())["mouthCues"]]
['X', 'A', 'D', 'A', 'D', 'X']
>>> write_curves_csv(anim, d / "c.csv")
>>> (d / "c.csv").read_text().splitlines()[0]
'frame,t,upper_lip_mm,lower_lip_mm,width_mm,protrusion_mm,viseme,viseme_name'
"""

from __future__ import annotations

from ..atomic import atomic_write_bytes
from . import visemes as vz
from .arkit import ARKIT_NAMES, LIVE_LINK_ROTATIONS, _check_animation, arkit_csv, arkit_weights
from .rhubarb import EXTENDED_SHAPES, mouth_cues, rhubarb_cues, rhubarb_json, rhubarb_tsv

__all__ = [
    "ARKIT_NAMES",
    "LIVE_LINK_ROTATIONS",
    "arkit_weights",
    "mouth_cues",
    "curves_csv",
    "arkit_csv",
    "rhubarb_json",
    "rhubarb_tsv",
    "rhubarb_cues",
    "write_curves_csv",
    "write_arkit_csv",
    "write_rhubarb_json",
    "write_rhubarb_tsv",
]


def _fmt(x, digits):
    return f"{round(float(x), digits) + 0.0:.{digits}f}"  # + 0.0: no "-0.000"


def curves_csv(animation):
    """The per-frame lip curves as CSV text (see the module docstring for the columns)."""
    _check_animation(animation)
    a = animation
    lines = ["frame,t,upper_lip_mm,lower_lip_mm,width_mm,protrusion_mm,viseme,viseme_name"]
    for i in range(a.n_frames):
        vid = int(a.viseme[i])
        lines.append(",".join([str(i), _fmt(a.t[i], 6), _fmt(a.upper_lip[i], 4), _fmt(a.lower_lip[i], 4),
                               _fmt(a.width[i], 4), _fmt(a.protrusion[i], 4), str(vid),
                               vz.viseme_name(vid)]))
    return "\n".join(lines) + "\n"


def _write(path, text):
    atomic_write_bytes(path, text.encode("utf-8"))


def write_curves_csv(animation, path):
    """Write the per-frame lip curves as CSV (atomically)."""
    _write(path, curves_csv(animation))


def write_arkit_csv(animation, path, *, start_timecode=None):
    """Write ARKit-52 blendshape weights in Live Link Face's CSV layout (atomically).

    ``start_timecode``: the first frame's ``HH:MM:SS:FF[.mmm]`` (default 00:00:00:00.000);
    see :mod:`lipcal.synth.arkit`.
    """
    _write(path, arkit_csv(animation, start_timecode=start_timecode))


def write_rhubarb_json(animation, path, *, sound_file="", extended_shapes=EXTENDED_SHAPES):
    """Write Rhubarb Lip Sync JSON mouth cues (atomically).

    Parameters
    ----------
    animation : Animation
    path : str or Path
    sound_file : str
        Recorded in ``metadata.soundFile`` (Rhubarb writes the audio's path).
    extended_shapes : str
        Extended shapes allowed, as Rhubarb's ``--extendedShapes`` (default ``GHX``).
    """
    _write(path, rhubarb_json(animation, sound_file=sound_file, extended_shapes=extended_shapes))


def write_rhubarb_tsv(animation, path, *, extended_shapes=EXTENDED_SHAPES):
    """Write Rhubarb Lip Sync TSV mouth cues (atomically)."""
    _write(path, rhubarb_tsv(animation, extended_shapes=extended_shapes))
