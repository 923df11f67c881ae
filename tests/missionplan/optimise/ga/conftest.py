"""Fixtures of the GA tests."""

from __future__ import annotations

import numpy as np
import pytest

from _ga_synthetic import grid_problem


@pytest.fixture(scope="session")
def small_problem():
    return grid_problem()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
