"""Shared problem factory: games with exact answers (the two-region closed form)."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

import swarmocp as so


def two_region_value(x0: np.ndarray, y0: np.ndarray, *, horizon: float = 2.5, alpha: float = 1.0,
                     u_max: float = 1.0) -> np.ndarray:
    """Closed-form equilibrium value ``d* tanh(alpha d*)`` of two-region.

    (docs/model.md, "Two-region closed form")

    ``x0``, ``y0`` are the swarms' densities in region 1.
    """
    d = 1.0 - np.exp(-horizon * u_max) * (1.0 - np.abs(np.asarray(x0) - np.asarray(y0)))
    return d * np.tanh(alpha * d)


@pytest.fixture
def two_region() -> so.SwarmGame:
    return so.get_case("two-region")


@pytest.fixture
def four_region() -> so.SwarmGame:
    return so.get_case("four-region")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
