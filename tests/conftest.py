import numpy as np
import pytest

from tracker.kinematics import PlatformGeometry
from tracker.paperdata import table1_budget


@pytest.fixture(scope="session")
def geometry():
    return PlatformGeometry()


@pytest.fixture(scope="session")
def budget():
    return table1_budget()


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
