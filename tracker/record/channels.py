"""The recording's channels: message layouts, their JSON schemas, and the messages of a plan.

The contract of the MCAP file (see README.md): every channel is JSON with a ``jsonschema`` schema;
log_time = publish_time = the sample's UTC time in ns.

======================  ==========================  ===================================================
topic                   schema                      messages
======================  ==========================  ===================================================
/hexapod/legs           tracker.HexapodLegs         one per trajectory sample (the plan's rate)
/pointing/budget        tracker.PointingBudget      one per tracked sample: every term of the pointing error
/platform/angles        tracker.PlatformAngles      one per trajectory sample
/pass/geometry          tracker.PassGeometry        geometry_rate_hz, rise to set (``tracked`` flags the window)
/tf                     foxglove.FrameTransforms    scene_rate_hz over the trajectory
/hexapod/scene          foxglove.SceneUpdate        scene_rate_hz over the trajectory
/satellite/location     foxglove.LocationFix        geometry_rate_hz, rise to set
/station/location       foxglove.LocationFix        one, at rise
/events                 foxglove.Log                one per event
/acquisition/scan       tracker.AcquisitionScan     one per sample of the acquire phase (a plan with a scan)
======================  ==========================  ===================================================
"""

from dataclasses import dataclass
import json
import math

import numpy as np

from tracker.hexapod.attitude import direction_from_angles, quaternion_xyzw, rotation_matrix
from tracker.hexapod.limits import within_limits
from tracker.linalg import quaternion_from_matrix
from tracker.plan.motion import PHASES
from tracker.record import foxglove
from tracker.record.jsonlayout import Field, Layout
from tracker.sky.station import azimuth_elevation_deg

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


def layout_schema(title, layout, docs):
    """Return a JSON Schema (draft 2020-12) for the objects a :class:`Layout` writes."""
    kinds = {"float": "number", "int": "integer", "bool": "boolean"}
    properties = {}
    for name, value in layout.constants.items():
        properties[name] = {"type": "number" if isinstance(value, (int, float)) else "string", "const": value}
    for f in layout.fields:
        item = {"type": "string", "enum": list(f.choices)} if f.kind == "enum" else {"type": kinds[f.kind]}
        properties[f.name] = dict({"type": "array", "items": item, "minItems": f.size, "maxItems": f.size}
                                  if f.size else item)
    for name, text in docs.items():
        if name in properties and text:
            properties[name]["description"] = text
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "type": "object",
            "properties": properties, "required": list(properties), "additionalProperties": False}


@dataclass
class Channel:
    topic: str
    schema_name: str
    schema: bytes
    times: np.ndarray  # int64 ns
    encode: object  # (lo, hi, plain) -> list of bytes
    description: str


def _rows(layout, columns, lo, hi, plain):
    """Encode messages ``lo..hi``; ``columns(lo, hi)`` returns their column arrays (made per block: memory)."""
    part = columns(lo, hi)
    if not plain:
        return layout.encode_matrix(part)
    out = []
    for i in range(hi - lo):
        message = dict(layout.constants)
        for f in layout.fields:
            v = part[f.name][i]
            if f.kind == "bool":
                message[f.name] = np.asarray(v).astype(bool).tolist()
            elif f.kind == "enum":
                message[f.name] = f.choices[int(v)] if np.asarray(v).dtype.kind in "iu" else str(v)
            elif f.kind == "int":
                message[f.name] = np.asarray(v).astype(int).tolist()
            else:
                message[f.name] = np.round(np.asarray(v, dtype=float), f.decimals).tolist()
        out.append(json.dumps(message, allow_nan=False).encode())
    return out


def plan_channels(plan, hexapod, station, plan_settings):
    """Return the :class:`Channel` list of a plan, in the recording's channel order."""
    t = plan.trajectory
    track = plan.track
    p = track.pointing
    t0 = int(t.time_ns[0])

    clearance = (t.nearest_leg_m - hexapod.limits.leg_diameter_m) * 1e3

    def legs_columns(lo, hi):
        length, worst = t.length_m[lo:hi], t.worst_m[lo:hi]
        pose = t.pose_flags[lo:hi]
        return {
            "t_s": (t.time_ns[lo:hi] - t0) / 1e9,
            "length_mm": length * 1e3,
            "velocity_mm_s": t.velocity_m_s[lo:hi] * 1e3,
            "acceleration_mm_s2": t.acceleration_m_s2[lo:hi] * 1e3,
            "envelope_worst_mm": worst * 1e3,
            "envelope_rss_mm": t.rss_m[lo:hi] * 1e3,
            "lower_mm": (length - worst) * 1e3,
            "upper_mm": (length + worst) * 1e3,
            "within_limits": within_limits(t.leg_flags[lo:hi], pose),
            "flags": t.leg_flags[lo:hi],
            "pose_flags": pose,
            "jacobian_condition": np.minimum(t.condition[lo:hi], CONDITION_CAP),
            "pointing_error_mrad": np.minimum(t.pointing_error_rad[lo:hi] * 1e3, POINTING_CAP_MRAD),
            "base_joint_angle_deg": np.degrees(t.base_joint_angle_rad[lo:hi]),
            "platform_joint_angle_deg": np.degrees(t.platform_joint_angle_rad[lo:hi]),
            "leg_clearance_mm": clearance[lo:hi],
            "min_leg_clearance_mm": clearance[lo:hi].min(axis=1),
            "platform_joint_height_mm": t.platform_joint_height_m[lo:hi] * 1e3,
            "phase": t.phase[lo:hi],
        }

    legs = Layout(LEGS.fields, {"pointing_budget_mrad": round(plan.orientation_budget_rad * 1e3, 10),
                                "actuator_tolerance_mm": round(hexapod.actuator_tolerance_m * 1e3, 6)})

    budget = plan.budget
    budget_layout = Layout(BUDGET.fields, {
        "budget_urad": round(budget.budget_rad * 1e6, 6), "orbit_source": budget.orbit_source,
        "earth_orientation": budget.earth_orientation_status,
        "statistics": "hexapod terms: worst case; orbit, earth_orientation, refraction: 1 sigma; totals: sum, RSS"})
    budget_terms = budget.terms()
    total_worst, total_rss, inside = budget.total_worst_rad, budget.total_rss_rad, budget.within_budget
    budget_ns = t.time_ns[t.track]  # the budget is the tracked window's

    def budget_columns(lo, hi):
        def urad(values):
            return np.minimum(values[lo:hi] * 1e6, BUDGET_CAP_URAD)

        columns = {f"{name}_urad": urad(values) for name, values in budget_terms.items()}
        sigma = budget.orbit_sigma_rtn_m[lo:hi]
        columns.update({
            "t_s": (budget_ns[lo:hi] - t0) / 1e9, "total_worst_urad": urad(total_worst),
            "total_rss_urad": urad(total_rss), "within_budget": inside[lo:hi], "orbit_radial_m": sigma[:, 0],
            "orbit_along_track_m": sigma[:, 1], "orbit_cross_track_m": sigma[:, 2],
            "element_set_age_days": budget.element_set_age_days[lo:hi], "ut1_sigma_ms": budget.ut1_sigma_s[lo:hi] * 1e3,
        })
        return columns

    def angles_columns(lo, hi):
        alpha, beta = t.alpha_rad[lo:hi], t.beta_rad[lo:hi]
        return {
            "t_s": (t.time_ns[lo:hi] - t0) / 1e9, "alpha_rad": alpha, "beta_rad": beta, "yaw_rad": t.yaw_rad[lo:hi],
            "alpha_deg": np.degrees(alpha), "beta_deg": np.degrees(beta),
            "position_m": np.broadcast_to(t.position_m, (hi - lo, 3)),
            "orientation_xyzw": quaternion_xyzw(alpha, beta, plan.convention),
            "boresight_base": direction_from_angles(alpha, beta),
        }

    angles = Layout(ANGLES.fields, {"convention": plan.convention.value})

    transmit_az, transmit_el = azimuth_elevation_deg(p.transmit_enu)
    receive_az, receive_el = azimuth_elevation_deg(p.receive_enu)

    def geometry_columns(lo, hi):
        return {
            "transmit_azimuth_deg": transmit_az[lo:hi], "transmit_elevation_deg": transmit_el[lo:hi],
            "receive_azimuth_deg": receive_az[lo:hi], "receive_elevation_deg": receive_el[lo:hi],
            "t_s": (track.time_ns[lo:hi] - t0) / 1e9, "azimuth_deg": p.azimuth_deg[lo:hi],
            "elevation_deg": p.elevation_deg[lo:hi], "elevation_refracted_deg": p.elevation_refracted_deg[lo:hi],
            "range_km": p.range_m[lo:hi] / 1e3, "range_rate_km_s": p.range_rate_m_s[lo:hi] / 1e3,
            "v_perp_km_s": p.v_perp_m_s[lo:hi] / 1e3, "point_ahead_urad": p.point_ahead_rad[lo:hi] * 1e6,
            "point_ahead_exact_urad": p.point_ahead_exact_rad[lo:hi] * 1e6,
            "sun_separation_deg": np.degrees(p.sun_separation_rad[lo:hi]),
            "sun_elevation_deg": p.sun_elevation_deg[lo:hi],
            "sunlit": p.sunlit[lo:hi], "tracked": track.tracked[lo:hi],
            "satellite_latitude_deg": track.satellite_latitude_deg[lo:hi],
            "satellite_longitude_deg": track.satellite_longitude_deg[lo:hi],
            "satellite_height_km": track.satellite_height_m[lo:hi] / 1e3,
        }

    step = max(1, int(round(plan.rate_hz / plan_settings.scene_rate_hz)))
    scene_index = np.arange(0, len(t), step)
    geometry_cfg = hexapod.geometry
    base_q = quaternion_from_matrix(station.base_from_enu().T)
    scene_q = quaternion_xyzw(t.alpha_rad[scene_index], t.beta_rad[scene_index], plan.convention)
    scene_rotation = rotation_matrix(t.alpha_rad[scene_index], t.beta_rad[scene_index], plan.convention)
    hexapod = foxglove.HexapodScene(geometry_cfg.base_joints_m(), geometry_cfg.platform_joints_m(),
                                    hexapod.limits.stroke_min_m, hexapod.limits.stroke_max_m)

    def tf(lo, hi, plain):
        if plain:
            return [foxglove.frame_transforms(int(t.time_ns[i]), base_q, t.position_m, scene_q[k])
                    for k, i in zip(range(lo, hi), scene_index[lo:hi])]
        return foxglove.frame_transforms_batch(t.time_ns[scene_index[lo:hi]], base_q, t.position_m, scene_q[lo:hi])

    def scene(lo, hi, plain):
        if plain:
            return [hexapod.message(int(t.time_ns[i]), t.position_m, scene_rotation[k], t.length_m[i])
                    for k, i in zip(range(lo, hi), scene_index[lo:hi])]
        return hexapod.messages(t.time_ns[scene_index[lo:hi]], t.position_m, scene_rotation[lo:hi],
                                t.length_m[scene_index[lo:hi]])

    def satellite_location(lo, hi, plain):
        if plain:
            return [foxglove.location_fix(int(track.time_ns[i]), "satellite", track.satellite_latitude_deg[i],
                                          track.satellite_longitude_deg[i], track.satellite_height_m[i])
                    for i in range(lo, hi)]
        return foxglove.location_fix_batch(track.time_ns[lo:hi], "satellite", track.satellite_latitude_deg[lo:hi],
                                           track.satellite_longitude_deg[lo:hi], track.satellite_height_m[lo:hi])

    station_times = track.time_ns[:1]

    def station_location(lo, hi, plain):
        return [foxglove.location_fix(int(station_times[0]), "station", station.latitude_deg, station.longitude_deg,
                                      station.height_m) for _ in range(lo, hi)]

    event_times = np.array([e.time_ns for e in plan.events], dtype=np.int64)

    def events(lo, hi, plain):
        return [foxglove.log(e.time_ns, e.level, e.message) for e in plan.events[lo:hi]]

    def schema_bytes(title, layout, docs):
        return json.dumps(layout_schema(title, layout, docs), indent=1).encode()

    return [
        Channel("/pass/geometry", "tracker.PassGeometry", schema_bytes("tracker.PassGeometry", GEOMETRY, GEOMETRY_DOC),
                 track.time_ns, lambda lo, hi, plain: _rows(GEOMETRY, geometry_columns, lo, hi, plain),
                 f"{plan_settings.geometry_rate_hz:g} Hz"),
        Channel("/platform/angles", "tracker.PlatformAngles",
                 schema_bytes("tracker.PlatformAngles", angles, ANGLES_DOC),
                 t.time_ns, lambda lo, hi, plain: _rows(angles, angles_columns, lo, hi, plain), f"{plan.rate_hz:g} Hz"),
        Channel("/hexapod/legs", "tracker.HexapodLegs", schema_bytes("tracker.HexapodLegs", legs, LEGS_DOC),
                 t.time_ns, lambda lo, hi, plain: _rows(legs, legs_columns, lo, hi, plain), f"{plan.rate_hz:g} Hz"),
        Channel("/pointing/budget", "tracker.PointingBudget",
                 schema_bytes("tracker.PointingBudget", budget_layout, BUDGET_DOC), budget_ns,
                 lambda lo, hi, plain: _rows(budget_layout, budget_columns, lo, hi, plain), f"{plan.rate_hz:g} Hz"),
        Channel("/tf", "foxglove.FrameTransforms", foxglove.foxglove_schema("foxglove.FrameTransforms"),
                 t.time_ns[scene_index], tf, f"{plan.rate_hz / step:g} Hz"),
        Channel("/hexapod/scene", "foxglove.SceneUpdate", foxglove.foxglove_schema("foxglove.SceneUpdate"),
                 t.time_ns[scene_index], scene, f"{plan.rate_hz / step:g} Hz"),
        Channel("/satellite/location", "foxglove.LocationFix", foxglove.foxglove_schema("foxglove.LocationFix"),
                 track.time_ns, satellite_location, f"{plan_settings.geometry_rate_hz:g} Hz"),
        Channel("/station/location", "foxglove.LocationFix", foxglove.foxglove_schema("foxglove.LocationFix"),
                 station_times, station_location, "once"),
        Channel("/events", "foxglove.Log", foxglove.foxglove_schema("foxglove.Log"), event_times, events, "per event"),
    ] + _scan_channels(plan, schema_bytes, t0)


def _scan_channels(plan, schema_bytes, t0):
    """``[/acquisition/scan]`` when the plan has an acquire phase (:mod:`tracker.plan.scanplan`), else ``[]``."""
    from tracker.plan.acquisition import offset_directions

    acquire = plan.acquisition
    if acquire is None or not acquire.planned:
        return []
    t = plan.trajectory
    rows = slice(acquire.start, acquire.start + acquire.samples)
    times = t.time_ns[rows]
    scan_s = (times - times[0]) / 1e9
    coverage, p_detect = acquire.coverage.at(scan_s)
    offsets = acquire.offsets_rad
    centre_az, centre_el = azimuth_elevation_deg(acquire.centre_enu)
    pointed = offset_directions(acquire.centre_enu, acquire.along, acquire.cross, offsets)
    pointed_az, pointed_el = azimuth_elevation_deg(pointed)
    region = acquire.scan.ellipse
    layout = Layout(SCAN.fields, {"pattern": acquire.scan.pattern.value, "k_sigma": region.k_sigma,
                                  "fov_mrad": round(acquire.scan.fov_rad * 1e3, 9),
                                  "semi_major_mrad": round(region.semi_major_rad * 1e3, 6),
                                  "semi_minor_mrad": round(region.semi_minor_rad * 1e3, 6),
                                  "orientation_deg": round(math.degrees(region.orientation_rad), 6),
                                  "duration_s": round(acquire.scan.duration_s, 6)})

    def columns(lo, hi):
        return {"t_s": (times[lo:hi] - t0) / 1e9, "scan_t_s": scan_s[lo:hi],
                "offset_along_urad": offsets[lo:hi, 0] * 1e6, "offset_cross_urad": offsets[lo:hi, 1] * 1e6,
                "centre_azimuth_deg": centre_az[lo:hi], "centre_elevation_deg": centre_el[lo:hi],
                "boresight_azimuth_deg": pointed_az[lo:hi], "boresight_elevation_deg": pointed_el[lo:hi],
                "along_track_enu": acquire.along[lo:hi], "cross_track_enu": acquire.cross[lo:hi],
                "coverage": coverage[lo:hi], "p_detect": p_detect[lo:hi]}

    return [Channel("/acquisition/scan", "tracker.AcquisitionScan",
                    schema_bytes("tracker.AcquisitionScan", layout, SCAN_DOC), times,
                    lambda lo, hi, plain: _rows(layout, columns, lo, hi, plain), f"{plan.rate_hz:g} Hz")]
