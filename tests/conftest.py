import numpy as np
import pytest

from tracker.hexapod.envelopes import ErrorBudget
from tracker.hexapod.geometry import PlatformGeometry


@pytest.fixture(scope="session")
def geometry():
    return PlatformGeometry()


@pytest.fixture(scope="session")
def budget():
    return ErrorBudget()


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


#: files that mostly wait on real time (three processes of a live run): collected first so that, with
#: ``--dist loadfile``, one worker starts them at once while the other works through the rest of the suite
WAITING_FILES = ("test_loop_e2e.py",)


def pytest_collection_modifyitems(items):
    items.sort(key=lambda item: item.path.name not in WAITING_FILES)  # stable: the rest keeps its order
