"""Shared fixtures: the paper's robot and constants."""

from __future__ import annotations

import numpy as np
import pytest

from robots.planar_arm import PlanarArmParams

K_PD = np.array([[1000.0, 100.0, 0.0, 0.0], [0.0, 0.0, 1000.0, 100.0]])


@pytest.fixture
def params() -> PlanarArmParams:
    return PlanarArmParams()
