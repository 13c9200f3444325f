"""Shared fixtures: small seeded worlds and the optional real data in ../shared/data."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from reefscout.data import shared_data_dir

# Property tests draw from a fixed seed by default, so `make test` (and CI) is reproducible;
# `make test-all` sets HYPOTHESIS_PROFILE=explore to search fresh examples, and more of them.
settings.register_profile("default", derandomize=True, print_blob=True)
settings.register_profile("explore", max_examples=500, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real-data folder; tests that need it are skipped, with the reason, when absent."""
    d = shared_data_dir()
    if d is None:
        pytest.skip("real data not found: neither $REEFSCOUT_DATA nor ../shared/data exists")
    return d


@pytest.fixture(scope="session")
def small_world():
    from reefscout.world import generate_world

    return generate_world("small", 11)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def survey(small_world):
    """A rendered survey of ``small_world`` (96 x 72 frames, coastal water) for the field
    readers' round trips."""
    from reefscout.camera import CameraIntrinsics
    from reefscout.world import Renderer, survey_trajectory

    r = Renderer(small_world, "coastal", CameraIntrinsics.from_fov(96, 72, 60))
    tr = survey_trajectory(small_world, 10)
    g = np.random.default_rng(3)
    return [r.render(tr.pose(i), g, float(tr.t_s[i])) for i in range(len(tr))]
