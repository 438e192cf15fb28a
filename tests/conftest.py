"""Shared fixtures: a seeded random generator and the bundled sample data."""

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_VIDEOS = ROOT / "sample_videos"


@pytest.fixture
def rng():
    """A seeded generator: every statistical test is reproducible."""
    return np.random.default_rng(20090707)


def sample_truth(folder):
    """The six points' true positions (n, 6, 2) px from a sample folder's ``points.csv``."""
    from lipcal.face import POINT_NAMES

    d = np.genfromtxt(Path(folder) / "points.csv", delimiter=",", names=True)
    return np.stack([np.stack([d[n + "_x"], d[n + "_y"]], 1) for n in POINT_NAMES], 1)


@pytest.fixture(scope="session")
def sample_videos():
    """The folder of bundled sample videos (each sub-folder: video.mp4, truth.json, points.csv)."""
    return SAMPLE_VIDEOS
