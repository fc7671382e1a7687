"""tracker: a LEO satellite pass turned into Gough-Stewart hexapod leg commands.

Pipeline (each module imports only the stages before it): elements -> orbit -> passes -> pointing
-> orientation -> kinematics -> envelopes -> tolerances / limits -> plan -> recording / export.
See README.md.
"""

__version__ = "0.1.0"


def read_trajectory(path):
    """Return the commanded trajectory of a ``tracker plan`` MCAP file as numpy arrays.

    See :class:`tracker.export.RecordedTrajectory`: ``time_ns`` (N,), ``length_mm`` (N, 6), ...
    """
    from .export import read_trajectory as _read

    return _read(path)
