"""Names vulture cannot see used (``vulture`` reads this file with the sources; see pyproject.toml).

Each is used by something outside the Python call graph: a library that reads an attribute or a
parameter by name, a protocol method, a field of a public dataclass, or a dispatch by name.
"""
# ruff: noqa: B018, F821

# sgp4's Satrec reads these attributes when it initialises an element set (tracker.sky.synthetic, tests)
_.intldesg
_.classification
_.elnum
_.revnum

# argparse's private matcher, replaced so that "-115.46,28.3,2400" is a value, not an option (tracker.cli.main)
_._negative_number_matcher

# the file-object protocol of tracker.files' write-through wrapper (csv and json call them)
_.tell
_.writable

# expat's handlers, set as attributes of the parser (tracker.sky.oem.xmlfile)
_.StartElementHandler
_.EndElementHandler
_.CharacterDataHandler
_.StartDoctypeDeclHandler

# scipy.optimize.differential_evolution inspects the callback's parameter name (tracker.hexapod.design)
intermediate_result

# websockets' handler, hook and context-manager signatures (tracker.live.view)
connection
exc_info

# the controller simulator dispatches commands to _<command> by name (tracker.live.controller)
_._clear
_._start
_._ping
_._status

# fields of public frozen dataclasses, read by users, by name (settings, JSON) or in the docs
_.home_height_m
_.mount_tilt_azimuth_rad
_.mount_yaw_rad
_.residual_m
_.flags_map
_.envelope_worst_mm
_.envelope_rss_mm
_.lower_mm
_.upper_mm
_.pointing_error_mrad
_.covariance_lines
_.meta_end_line
STATUS_INFO  # Foxglove's status levels, one of three
PARAMETERS  # the order of the sensitivity columns, documented
OrbitSource  # a typing.Protocol: documentation of what a target provides

# an enum member chosen by value: Encoding("protobuf") from [plan] encoding or --encoding (tracker.plan.trajectory)
_.PROTOBUF

# [acquisition] settings read by the closed loop (tracker track --corrections, issue 16's `loop` part)
_.lost_after_s
_.max_offset_age_s
pytest_collection_modifyitems  # a pytest hook (tests/conftest.py): pytest calls it by name
