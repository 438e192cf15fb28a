"""Shared helpers of the test suite: where the bundled data lie, their truth, and synthetic clips.

Importable as ``tests.helpers`` (pytest puts the repository root on the path; see
``pythonpath`` in pyproject.toml).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
"""The repository's root folder."""

SAMPLE_VIDEOS = ROOT / "sample_videos"
"""The bundled sample videos (each sub-folder: video.mp4, truth.json, points.csv)."""

DATA = ROOT / "tests" / "data"
"""Test data (``speech/``: real speech clips with their syllable counts, CREDITS.md)."""


def sample_truth(folder):
    """The six points' true positions (n, 6, 2) px from a sample folder's ``points.csv``."""
    from lipcal.tracking.face import POINT_NAMES

    d = np.genfromtxt(Path(folder) / "points.csv", delimiter=",", names=True)
    return np.stack([np.stack([d[n + "_x"], d[n + "_y"]], 1) for n in POINT_NAMES], 1)


def load_reference(path):
    """A reference points CSV (``tests/data/grid/reference/*/*.csv``): {frame: (6, 2) px}, rows with an
    empty coordinate left out (as ``compare_lips.py`` reads them)."""
    import csv

    from lipcal.tracking.points import POINT_NAMES

    out = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            cols = [f"{n}_{a}" for n in POINT_NAMES for a in "xy"]
            if all(row.get(c) not in (None, "") for c in cols):
                out[int(float(row["frame"]))] = np.array([float(row[c]) for c in cols]).reshape(6, 2)
    return out
