"""tracker: a LEO satellite pass turned into Gough-Stewart hexapod leg commands.

Pipeline (each module imports only the stages before it): elements -> orbit -> passes -> pointing
-> orientation -> kinematics -> envelopes -> tolerances / limits -> plan -> recording / export.
See README.md.
"""

__version__ = "0.1.0"
