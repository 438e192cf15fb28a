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
