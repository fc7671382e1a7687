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


#: files that mostly wait on real time (three processes of a live run): collected first so that one worker starts
#: them at once and the others work through the rest of the suite beside it
WAITING_FILES = ("test_loop_e2e.py",)

#: the longest files of the rest, longest first (their wall time in a full suite, two workers, load 6-9: 90 s down
#: to 12 s, ``--durations=0`` summed by file, then the files this round made cheaper moved down): started early, so
#: that no long file is left to run alone at the end (the longest first is within 4/3 of the best schedule). A file
#: not named keeps its place after these.
LONG_FILES = ("test_track.py", "test_design.py", "test_oem_cli.py", "test_plan.py", "test_protobuf.py",
              "test_recording.py", "test_campaign_engines.py", "test_signals.py", "test_calibrate_sightings.py",
              "test_pass_events.py", "test_calibrate_poses.py", "test_earth.py", "test_live_stream.py",
              "test_export.py", "test_first_run.py", "test_campaign.py", "test_reading.py", "test_calibrated_plan.py",
              "test_stars.py", "test_oem.py", "test_cli_tolerances.py", "test_live_bounds.py", "test_recheck.py",
              "test_fuzz.py", "test_cli.py", "test_camera_cli.py", "test_live_view_bounds.py", "test_orbit.py",
              "test_passes.py")
_RANK = {name: rank for rank, name in enumerate(WAITING_FILES + LONG_FILES)}


def pytest_collection_modifyitems(items):
    """Waiting files, then the long ones, then the rest in their order. ``--dist loadfile`` hands files out in
    this order only with ``--no-loadscope-reorder`` (pyproject's addopts): xdist's default reorders the files by
    their number of tests, which had put the two tests of the 89 s loop run last, on one worker, alone."""
    items.sort(key=lambda item: _RANK.get(item.path.name, len(_RANK)))  # stable: the rest keeps its order
