"""Shared fixtures for the sensors tests (helpers live in sensors.synthetic)."""

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(2024)
