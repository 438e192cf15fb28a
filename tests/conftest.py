"""Shared fixtures: a seeded random generator and the bundled sample data."""

import numpy as np
import pytest

from tests.helpers import SAMPLE_VIDEOS


@pytest.fixture
def rng():
    """A seeded generator: every statistical test is reproducible."""
    return np.random.default_rng(20090707)


@pytest.fixture(scope="session")
def sample_videos():
    """The folder of bundled sample videos (each sub-folder: video.mp4, truth.json, points.csv)."""
    return SAMPLE_VIDEOS
