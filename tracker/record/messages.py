"""tracker's own messages, one declaration each: the JSON layout of each channel's rows, its per-recording
constants and the docs of its fields (:data:`MESSAGES`). Both encodings come from these: the JSON Schema
(:func:`tracker.record.channels.layout_schema`), the protobuf descriptors and ``tracker.proto``
(:mod:`tracker.record.protobuf`); :func:`tracker.record.channels.plan_channels` writes them.
"""

from tracker.plan.motion import PHASES
from tracker.record.jsonlayout import Field, Layout
from tracker.record.protobuf.descriptors import Message

CONDITION_CAP = 1e12  # JSON has no Infinity: an exactly singular pose is written as this
POINTING_CAP_MRAD = 1e9
BUDGET_CAP_URAD = 1e12  # a term that is infinite (a singular pose) is written as this


LEGS = Layout([
    Field("t_s", decimals=6),
    Field("length_mm", size=6, decimals=4),
    Field("velocity_mm_s", size=6, decimals=4),
    Field("acceleration_mm_s2", size=6, decimals=3),
    Field("envelope_worst_mm", size=6, decimals=4),
    Field("envelope_rss_mm", size=6, decimals=4),
    Field("lower_mm", size=6, decimals=4),
    Field("upper_mm", size=6, decimals=4),
    Field("within_limits", "bool", size=6),
    Field("flags", "int", size=6),
    Field("pose_flags", "int"),
    Field("jacobian_condition", decimals=3),
    Field("pointing_error_mrad", decimals=4),
    Field("base_joint_angle_deg", size=6, decimals=4),
    Field("platform_joint_angle_deg", size=6, decimals=4),
    Field("leg_clearance_mm", size=6, decimals=2),
    Field("min_leg_clearance_mm", decimals=2),
    Field("platform_joint_height_mm", size=6, decimals=2),
    Field("phase", "enum", choices=tuple(p.value for p in PHASES)),
])
LEGS_DOC = {
    "t_s": "seconds since the first sample (rise, parked)",
    "phase": "what the platform does: park (holding the park pose), approach (to the tracked window's entry pose), "
             "acquire (the tracked window's first samples, scanning for the target), track (the tracked window), "
             "return (to park)",
    "length_mm": "commanded leg lengths c_i, leg 1 first (eqs. 10-11)",
    "velocity_mm_s": "leg length rates",
    "acceleration_mm_s2": "leg length accelerations",
    "envelope_worst_mm": "first-order worst-case leg error over the error budget",
    "envelope_rss_mm": "root-sum-square leg error over the error budget",
    "lower_mm": "length - envelope_worst",
    "upper_mm": "length + envelope_worst",
    "within_limits": "no limit of this leg nor of the pose is violated",
    "flags": "Violation bits of the leg: 1 stroke, 2 speed, 4 acceleration, 128 base joint cone, 256 platform joint "
             "cone, 512 collision with another leg, 1024 platform joint below the base clearance",
    "pose_flags": "Violation bits of the pose: 8 tilt, 16 singular, 32 pointing, 64 Sun (warning)",
    "jacobian_condition": f"condition number of the 6x6 Jacobian (capped at {CONDITION_CAP:g})",
    "pointing_error_mrad": "worst boresight error from the actuator tolerance (linear)",
    "pointing_budget_mrad": "the orientation budget of eq. (23)",
    "actuator_tolerance_mm": "the actuator tolerance used for pointing_error_mrad",
    "base_joint_angle_deg": "angle between each leg and its base joint's axis (limits.base_joint_axis)",
    "platform_joint_angle_deg": "angle between each leg and its platform joint's axis (limits.platform_joint_axis)",
    "leg_clearance_mm": "gap from each leg's surface to the nearest other leg's (legs of limits.leg_diameter_mm)",
    "min_leg_clearance_mm": "the smallest gap between any two legs",
    "platform_joint_height_mm": "height of each platform joint above the base plane",
}
ANGLES = Layout([
    Field("t_s", decimals=6),
    Field("alpha_rad", decimals=10),
    Field("beta_rad", decimals=10),
    Field("yaw_rad", decimals=10),
    Field("alpha_deg", decimals=8),
    Field("beta_deg", decimals=8),
    Field("position_m", size=3, decimals=6),
    Field("orientation_xyzw", size=4, decimals=10),
    Field("boresight_base", size=3, decimals=10),
])
ANGLES_DOC = {
    "convention": "orientation convention: paper Q = Rz(a) Rx(b) (eq. 19), tilt Q = Rz(a) Rx(b) Rz(-a)",
    "alpha_rad": "azimuth of the tilt (continuous; no 2 pi wraps)",
    "beta_rad": "tilt of the boresight from the base normal (negative past the zenith, see README)",
    "yaw_rad": "platform turn about its own axis relative to the zero-torsion pose",
    "position_m": "platform centre in the base frame",
    "orientation_xyzw": "quaternion of Q (platform -> base)",
    "boresight_base": "commanded boresight, unit vector in the base frame",
}
GEOMETRY = Layout([
    Field("t_s", decimals=6),
    Field("azimuth_deg", decimals=6),
    Field("elevation_deg", decimals=6),
    Field("elevation_refracted_deg", decimals=6),
    Field("range_km", decimals=6),
    Field("range_rate_km_s", decimals=7),
    Field("v_perp_km_s", decimals=7),
    Field("point_ahead_urad", decimals=4),
    Field("point_ahead_exact_urad", decimals=4),
    Field("transmit_azimuth_deg", decimals=7),
    Field("transmit_elevation_deg", decimals=7),
    Field("receive_azimuth_deg", decimals=7),
    Field("receive_elevation_deg", decimals=7),
    Field("sun_separation_deg", decimals=4),
    Field("sun_elevation_deg", decimals=4),
    Field("sunlit", "bool"),
    Field("tracked", "bool"),
    Field("satellite_latitude_deg", decimals=7),
    Field("satellite_longitude_deg", decimals=7),
    Field("satellite_height_km", decimals=4),
])
GEOMETRY_DOC = {
    "t_s": "seconds since the first commanded sample (negative before it)",
    "azimuth_deg": "geometric azimuth (Skyfield altaz: no light time, no refraction)",
    "elevation_deg": "geometric elevation",
    "elevation_refracted_deg": "the elevation as refraction shows it",
    "range_km": "geometric range", "range_rate_km_s": "range rate",
    "v_perp_km_s": "inertial relative velocity across the line of sight",
    "point_ahead_urad": "eq. (1): 2 v_perp / c", "point_ahead_exact_urad": "transmit vs receive direction, light time",
    "transmit_azimuth_deg": "where to send: the satellite when the light arrives (light time, aberration)",
    "transmit_elevation_deg": "", "receive_azimuth_deg": "where the satellite is seen (light time, aberration)",
    "receive_elevation_deg": "",
    "sun_separation_deg": "commanded boresight to Sun", "sunlit": "satellite in sunlight",
    "tracked": "inside the commanded (trackable) window",
}


BUDGET = Layout([
    Field("t_s", decimals=6),
    Field("hexapod_actuator_urad", decimals=3),
    Field("hexapod_geometry_urad", decimals=3),
    Field("orbit_urad", decimals=3),
    Field("earth_orientation_urad", decimals=4),
    Field("refraction_urad", decimals=4),
    Field("point_ahead_model_urad", decimals=6),
    Field("total_worst_urad", decimals=3),
    Field("total_rss_urad", decimals=3),
    Field("within_budget", "bool"),
    Field("orbit_radial_m", decimals=2),
    Field("orbit_along_track_m", decimals=2),
    Field("orbit_cross_track_m", decimals=2),
    Field("element_set_age_days", decimals=7),
    Field("ut1_sigma_ms", decimals=5),
])
BUDGET_DOC = {
    "t_s": "seconds since the first commanded sample",
    "hexapod_actuator_urad": "worst boresight error with each leg anywhere within +-the actuator tolerance "
                             f"(= pointing_error_mrad x 1000; capped at {BUDGET_CAP_URAD:g} at a singular pose)",
    "hexapod_geometry_urad": "worst boresight error of the [error_budget] geometric errors (R_B, R_p, theta_i, eta_i) "
                             "alone, actuators exact",
    "orbit_urad": "1 sigma of the direction to the satellite from the orbit-prediction error (major semi-axis across "
                  "the line of sight)",
    "earth_orientation_urad": "1 sigma from UT1 and polar-motion errors (the finals file's error columns, or its "
                              "extrapolation)",
    "refraction_urad": "1 sigma of the refraction model (Bennett, 0.07 arcmin) and of the weather it is given",
    "point_ahead_model_urad": "|eq. (1) - exact light-time point-ahead|: the error of the paper's point-ahead model",
    "total_worst_urad": "the sum of the six terms",
    "total_rss_urad": "the root sum of squares of the six terms",
    "within_budget": "total_worst_urad <= budget_urad",
    "budget_urad": "the orientation budget of eq. (23)",
    "orbit_radial_m": "1 sigma radial position error of the satellite", "orbit_along_track_m": "1 sigma along-track",
    "orbit_cross_track_m": "1 sigma cross-track",
    "element_set_age_days": "age of the element set at the sample (sample minus epoch; an OEM: minus its "
                            "CREATION_DATE)",
    "ut1_sigma_ms": "1 sigma of UT1 at the sample",
    "orbit_source": "where the orbit term's model came from",
    "earth_orientation": "how UT1 and the pole are known over the pass: measured, predicted, extrapolated",
    "statistics": "how the terms combine",
}


SCAN = Layout([
    Field("t_s", decimals=6),
    Field("scan_t_s", decimals=6),
    Field("offset_along_urad", decimals=3),
    Field("offset_cross_urad", decimals=3),
    Field("centre_azimuth_deg", decimals=7),
    Field("centre_elevation_deg", decimals=7),
    Field("boresight_azimuth_deg", decimals=7),
    Field("boresight_elevation_deg", decimals=7),
    Field("along_track_enu", size=3, decimals=9),
    Field("cross_track_enu", size=3, decimals=9),
    Field("coverage", decimals=6),
    Field("p_detect", decimals=6),
])
SCAN_DOC = {
    "t_s": "seconds since the first sample (rise, parked)",
    "scan_t_s": "seconds since the scan started",
    "offset_along_urad": "the scan's offset from the predicted direction along-track (atan2(s.a, s.d))",
    "offset_cross_urad": "its offset cross-track (atan2(s.c, s.d)), c = d x a",
    "centre_azimuth_deg": "the scan's centre: the predicted commanded direction (ENU azimuth, from north to east)",
    "centre_elevation_deg": "its elevation",
    "boresight_azimuth_deg": "the direction commanded while scanning: the centre turned by the offset",
    "boresight_elevation_deg": "its elevation",
    "along_track_enu": "a: the unit vector of the predicted track's motion across the line of sight (ENU)",
    "cross_track_enu": "c = d x a (ENU)",
    "coverage": "fraction of the k-sigma region seen by the camera's frames so far",
    "p_detect": "probability that a frame so far has seen the target (the Gaussian of the region)",
    "pattern": "spiral or raster", "k_sigma": "the region is the k-sigma ellipse",
    "fov_mrad": "the camera's full field of view", "semi_major_mrad": "the region's semi-major axis",
    "semi_minor_mrad": "its semi-minor axis",
    "orientation_deg": "the major axis from along-track towards cross-track", "duration_s": "the scan's duration",
}


# tracker's own messages, one declaration each: the JSON layout, the per-recording constants, the docs.
# The protobuf descriptors, tracker.proto and both encoders come from these (tracker.record.protobuf).
MESSAGES = {m.name: m for m in (
    Message("tracker.PassGeometry", tuple(GEOMETRY.fields), {}, GEOMETRY_DOC,
            "/pass/geometry: the line of sight at geometry_rate_hz, rise to set"),
    Message("tracker.PlatformAngles", tuple(ANGLES.fields), {"convention": "str"}, ANGLES_DOC,
            "/platform/angles: the platform's pose, one per trajectory sample"),
    Message("tracker.HexapodLegs", tuple(LEGS.fields),
            {"pointing_budget_mrad": "float", "actuator_tolerance_mm": "float"}, LEGS_DOC,
            "/hexapod/legs: the leg commands and their envelopes, one per trajectory sample"),
    Message("tracker.PointingBudget", tuple(BUDGET.fields),
            {"budget_urad": "float", "orbit_source": "str", "earth_orientation": "str", "statistics": "str"},
            BUDGET_DOC, "/pointing/budget: every term of the pointing error, one per tracked sample"),
    Message("tracker.AcquisitionScan", tuple(SCAN.fields),
            {"pattern": "str", "k_sigma": "float", "fov_mrad": "float", "semi_major_mrad": "float",
             "semi_minor_mrad": "float", "orientation_deg": "float", "duration_s": "float"}, SCAN_DOC,
            "/acquisition/scan: the acquire phase's scan, one per sample of it (a plan with a scan)"),
)}
ENCODINGS = ("json", "protobuf")  # message encodings of a recording (MCAP: json, protobuf)


def declared(name, constants=None):
    """The :class:`~tracker.record.protobuf.descriptors.Message` declaration of tracker's message ``name``
    (its fields, constants and docs: both encodings come from it). Raises ValueError, naming the message, when
    :data:`MESSAGES` does not declare it or ``constants`` (``{name: value}``) are not the declared ones."""
    message = MESSAGES.get(name)
    if message is None:
        raise ValueError(f"{name}: not declared in tracker.record.messages.MESSAGES (a channel of tracker's own "
                         "messages is one Message there: its fields, constants and docs give both encodings)")
    if constants is not None and set(constants) != set(message.constants):
        raise ValueError(f"{name}: constants {sorted(constants)} are not the declared {sorted(message.constants)}")
    return message
