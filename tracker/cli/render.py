"""Text tables and JSON documents for the command line. Pure: returns strings and dicts, prints nothing."""

import json
import math

import numpy as np

from tracker.timeutil import iso_utc


def dumps(document):
    """Return ``document`` as indented JSON; NaN/Infinity are refused (JSON has none)."""
    return json.dumps(document, indent=2, allow_nan=False)


def finite_or_none(value, digits=None):
    """Return ``value`` as a float (rounded to ``digits``), or None when it is not finite."""
    value = float(value)
    if not math.isfinite(value):
        return None
    return round(value, digits) if digits is not None else value


def table(header, rows, align=None):
    """Return a plain text table; ``align`` is a string of 'l'/'r' per column (default: all right)."""
    cells = [list(map(str, header))] + [[str(c) for c in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    align = align or "r" * len(header)
    lines = []
    for n, row in enumerate(cells):
        parts = [c.ljust(w) if a == "l" else c.rjust(w) for c, w, a in zip(row, widths, align)]
        lines.append("  ".join(parts).rstrip())
        if n == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


# --- tracker tolerances -------------------------------------------------------------------------

def tolerance_document(report, table2):
    """Return the ``--json`` document of ``tracker tolerances``."""
    from tracker.hexapod.tolerances import security_factor

    paper_overall_min = float(np.min(report.paper_min.value_m))
    table2_min = float(np.min(table2.dc_m))
    legs = []
    for i in range(6):
        legs.append({
            "leg": i + 1,
            "paper_min_cm": report.paper_min.value_m[i] * 100.0,
            "paper_min_alpha_rad": report.paper_min.alpha_rad[i],
            "paper_min_beta_rad": report.paper_min.beta_rad[i],
            "paper_table2_cm": table2.dc_m[i] * 100.0,
            "paper_table2_alpha_rad": table2.alpha_rad[i],
            "paper_table2_beta_rad": table2.beta_rad[i],
            "paper_difference_cm": (report.paper_min.value_m[i] - table2.dc_m[i]) * 100.0,
            "worst_max_mm": report.worst_max.value_m[i] * 1e3,
            "worst_max_alpha_rad": report.worst_max.alpha_rad[i],
            "worst_max_beta_rad": report.worst_max.beta_rad[i],
            "rss_max_mm": report.rss_max.value_m[i] * 1e3,
            "rss_max_alpha_rad": report.rss_max.alpha_rad[i],
            "rss_max_beta_rad": report.rss_max.beta_rad[i],
        })
    pointing = []
    for p in report.pointing:
        pointing.append({
            "actuator_tolerance_mm": p.actuator_tolerance_m * 1e3,
            "fraction_within_budget": p.fraction_within_budget,
            "fraction_within_budget_with_geometry": p.fraction_within_budget_with_geometry,
            "worst_pointing_mrad": finite_or_none(p.worst_pointing_rad * 1e3),
            "worst_alpha_rad": p.worst_alpha_rad,
            "worst_beta_rad": p.worst_beta_rad,
            "worst_pointing_with_geometry_mrad": finite_or_none(p.worst_pointing_with_geometry_rad * 1e3),
            "worst_with_geometry_alpha_rad": p.worst_with_geometry_alpha_rad,
            "worst_with_geometry_beta_rad": p.worst_with_geometry_beta_rad,
            "security_factor_paper_reading": security_factor(p.actuator_tolerance_m, paper_overall_min),
            "security_factor_table2": security_factor(p.actuator_tolerance_m, table2_min),
        })
    c = report.conditioning
    document = {
        "orientation": report.convention.value,
        "paper_analysis_orientation": "paper",
        "position_m": list(report.position_m),
        "beta_max_rad": report.domain.beta_max_rad,
        "grid": {"alpha_steps": report.domain.alpha_steps, "beta_steps": report.domain.beta_steps},
        "orientation_budget_mrad": report.orientation_budget_rad * 1e3,
        "legs": legs,
        "pointing": pointing,
        "conditioning": {
            "threshold": c.threshold,
            "max_condition": finite_or_none(c.max_condition),
            "max_alpha_rad": c.max_alpha_rad,
            "max_beta_rad": c.max_beta_rad,
            "fraction_above_threshold": c.fraction_above_threshold,
        },
    }
    if report.limits is not None:
        document["limits"] = _limits_document(report.limits)
    if report.search is not None:
        paper, worst = report.search
        document["search"] = [
            {
                "leg": i + 1,
                "paper_min_cm": paper.value_m[i] * 100.0,
                "paper_min_at": _where(paper, i),
                "worst_max_mm": worst.value_m[i] * 1e3,
                "worst_max_at": _where(worst, i),
            }
            for i in range(6)
        ]
    return document


_LIMIT_UNITS = {"base_joint": ("deg", 180.0 / math.pi), "platform_joint": ("deg", 180.0 / math.pi),
                "leg_clearance": ("mm", 1e3), "base_clearance": ("mm", 1e3), "length_min": ("mm", 1e3),
                "length_max": ("mm", 1e3)}


def _limits_document(limits):
    return {
        "leg_length_range_mm": [limits.length_min_m * 1e3, limits.length_max_m * 1e3],
        "fraction_violating": dict(limits.fractions),
        "violated": list(limits.violated),
        "worst": {name: {"value": value * _LIMIT_UNITS[name][1], "unit": _LIMIT_UNITS[name][0], "alpha_rad": a,
                         "beta_rad": b} for name, (value, a, b) in limits.worst.items()},
    }


def _where(extrema, i):
    return {"alpha_rad": extrema.alpha_rad[i], "beta_rad": extrema.beta_rad[i],
            "x_m": extrema.position_m[i][0], "y_m": extrema.position_m[i][1], "z_m": extrema.position_m[i][2]}


def tolerance_text(report, table2):
    """Return the readable report of ``tracker tolerances``."""
    doc = tolerance_document(report, table2)
    x, y, z = report.position_m
    out = [
        f"Platform at ({x:g}, {y:g}, {z:g}) m; domain alpha in [0, 2pi), beta in [0, "
        f"{report.domain.beta_max_rad:.4f}] rad; grid {report.domain.alpha_steps} x {report.domain.beta_steps}"
        " + Nelder-Mead refinement.",
        f"Convention budget d_alpha = d_beta = {report.orientation_budget_rad * 1e3:.10f} mrad (eq. 23).",
        "",
        "The paper's analysis (Table 2; paper convention Q = Rz(a) Rx(b); the literal reading of eqs. 15-18,",
        "\"taking the modules of each term\"): global minimum of dc_i over the domain.",
        table(
            ["leg", "dc_i min [cm]", "alpha [rad]", "beta [rad]", "Table 2 [cm]", "alpha", "beta", "diff [cm]"],
            [[leg["leg"], f"{leg['paper_min_cm']:.4f}", f"{leg['paper_min_alpha_rad']:.4f}",
              f"{leg['paper_min_beta_rad']:.4f}", f"{leg['paper_table2_cm']:.4f}",
              f"{leg['paper_table2_alpha_rad']:.4f}", f"{leg['paper_table2_beta_rad']:.4f}",
              f"{leg['paper_difference_cm']:+.4f}"] for leg in doc["legs"]],
        ),
        "This literal reading does not reproduce Table 2; the differences are shown as they are.",
        "",
        f"The engineer's analysis (convention: {report.convention.value}): the leg-length error an actuator"
        " must absorb,",
        "maximum over the domain of the first-order worst case and of the RSS of the Table 1 budget.",
        table(
            ["leg", "worst max [mm]", "alpha [rad]", "beta [rad]", "rss max [mm]", "alpha [rad]", "beta [rad]"],
            [[leg["leg"], f"{leg['worst_max_mm']:.4f}", f"{leg['worst_max_alpha_rad']:.4f}",
              f"{leg['worst_max_beta_rad']:.4f}", f"{leg['rss_max_mm']:.4f}", f"{leg['rss_max_alpha_rad']:.4f}",
              f"{leg['rss_max_beta_rad']:.4f}"] for leg in doc["legs"]],
        ),
        "",
        "Forward question: boresight error for actuator tolerances (worst case of each leg anywhere within",
        "+- the tolerance), over a uniform alpha/beta grid, against the eq. (23) budget.",
        table(
            ["actuator [mm]", "within budget", "+ geometry", "worst [mrad]", "at alpha", "beta",
             "+ geometry worst [mrad]", "security (paper reading)", "security (Table 2)"],
            [[f"+-{p['actuator_tolerance_mm']:.3f}", f"{100 * p['fraction_within_budget']:.2f} %",
              f"{100 * p['fraction_within_budget_with_geometry']:.2f} %",
              _fmt(p["worst_pointing_mrad"]), f"{p['worst_alpha_rad']:.4f}", f"{p['worst_beta_rad']:.4f}",
              _fmt(p["worst_pointing_with_geometry_mrad"]),
              f"{100 * p['security_factor_paper_reading']:.2f} %", f"{100 * p['security_factor_table2']:.2f} %"]
             for p in doc["pointing"]],
        ),
        "Security factor = (min_i dc_i - tolerance) / min_i dc_i as in Section 3.1 (Table 2 gives 19.35 % and"
        " 46.24 %).",
        "",
    ]
    c = doc["conditioning"]
    out.append(
        f"Jacobian condition number: max {_fmt(c['max_condition'], '.1f')} at alpha {c['max_alpha_rad']:.4f}, "
        f"beta {c['max_beta_rad']:.4f} rad; {100 * c['fraction_above_threshold']:.2f} % of the domain above "
        f"{c['threshold']:g} (near-singular)."
    )
    if "limits" in doc:
        lim, w = doc["limits"], doc["limits"]["worst"]
        out += ["", "Limits over the domain (the configured [limits] and actuators; "
                "joints per tracker.hexapod.joints):",
                f"legs {lim['leg_length_range_mm'][0]:.1f} to {lim['leg_length_range_mm'][1]:.1f} mm; "
                f"base joints up to {w['base_joint']['value']:.2f} deg, "
                f"platform joints up to {w['platform_joint']['value']:.2f} deg; "
                f"smallest leg-leg gap {w['leg_clearance']['value']:.1f} mm; lowest platform joint "
                f"{w['base_clearance']['value']:.1f} mm above the base."]
        if lim["violated"]:
            out.append("Limits violated (fraction of the domain): " + ", ".join(
                f"{name} {100 * lim['fraction_violating'][name]:.2f} %" for name in lim["violated"]) + ".")
        else:
            out.append("No limit violated over the domain (stroke, joint cones, leg clearance, base clearance, "
                       "conditioning, pointing budget).")
    if "search" in doc:
        out += ["", "General case (Section 4): extrema over (alpha, beta, x, y, z)."]
        out.append(table(
            ["leg", "paper min [cm]", "alpha", "beta", "x [m]", "y [m]", "z [m]", "worst max [mm]", "alpha",
             "beta", "x [m]", "y [m]", "z [m]"],
            [[s["leg"], f"{s['paper_min_cm']:.4f}", *_at(s["paper_min_at"]), f"{s['worst_max_mm']:.4f}",
              *_at(s["worst_max_at"])] for s in doc["search"]],
        ))
    return "\n".join(out)


def _at(where):
    return [f"{where['alpha_rad']:.4f}", f"{where['beta_rad']:.4f}", f"{where['x_m']:.4f}", f"{where['y_m']:.4f}",
            f"{where['z_m']:.4f}"]


def _fmt(value, spec=".4f"):
    return "inf" if value is None else format(value, spec)


def pose_document(check, hexapod):
    """Return the ``tracker tolerances --pose`` document of one pose's
    :class:`~tracker.hexapod.validate.PoseValidation`."""
    from tracker.hexapod.limits import flag_names
    from tracker.hexapod.validate import MARGINS

    j = check.joints
    flags = int(check.flags()[0])
    margins = check.margins_display()
    return {
        "alpha_deg": math.degrees(float(check.alpha_rad[0])), "beta_deg": math.degrees(float(check.beta_rad[0])),
        "position_m": [float(v) for v in check.position_m[0]], "orientation": hexapod.convention.value,
        "flags": flags, "flag_names": flag_names(flags),
        "violated": [name for name, m in margins.items() if not m[0] >= 0.0],
        "condition": finite_or_none(check.condition[0]),
        "pointing_error_mrad": finite_or_none(check.pointing_error_rad[0] * 1e3),
        "pointing_error_with_geometry_mrad": finite_or_none(check.pointing_error_with_geometry_rad[0] * 1e3),
        "orientation_budget_mrad": hexapod.budget.orientation_rad * 1e3,
        "legs": [{"leg": i + 1, "length_mm": float(check.length_m[0, i] * 1e3), "flags": int(check.leg_flags[0, i]),
                  "flag_names": flag_names(int(check.leg_flags[0, i])),
                  "base_joint_angle_deg": math.degrees(float(j.base_angle_rad[0, i])),
                  "platform_joint_angle_deg": math.degrees(float(j.platform_angle_rad[0, i])),
                  "leg_clearance_mm": float(j.leg_clearance_m(hexapod.limits.leg_diameter_m)[0, i] * 1e3),
                  "platform_joint_height_mm": float(j.platform_joint_height_m[0, i] * 1e3)} for i in range(6)],
        "margins": {name: {"value": finite_or_none(m[0]), "unit": MARGINS[name][0]} for name, m in margins.items()},
    }


def pose_text(doc):
    """Return the readable validation of one pose."""
    x, y, z = doc["position_m"]
    head = (f"Pose alpha {doc['alpha_deg']:g} deg, beta {doc['beta_deg']:g} deg, platform at ({x:g}, {y:g}, {z:g}) m "
            f"({doc['orientation']} convention): "
            + ("VIOLATES " + ", ".join(doc["violated"]) if doc["violated"] else "within every limit")
            + f" (flags {doc['flags']}{': ' + ' '.join(doc['flag_names']) if doc['flag_names'] else ''}).")
    legs = table(["leg", "length [mm]", "base joint [deg]", "platform joint [deg]", "gap [mm]", "joint height [mm]",
                  "flags"],
                 [[leg["leg"], f"{leg['length_mm']:.2f}", f"{leg['base_joint_angle_deg']:.2f}",
                   f"{leg['platform_joint_angle_deg']:.2f}", f"{leg['leg_clearance_mm']:.1f}",
                   f"{leg['platform_joint_height_mm']:.1f}", " ".join(leg["flag_names"]) or "-"]
                  for leg in doc["legs"]],
                 "rrrrrrl")
    margins = table(["limit", "margin", "unit"], [[name, _fmt(m["value"], ".4g"), m["unit"]]
                                                  for name, m in doc["margins"].items()], "lrl")
    tail = (f"Jacobian condition {_fmt(doc['condition'], '.2f')}; "
            f"boresight error {_fmt(doc['pointing_error_mrad'])} mrad (actuators), "
            f"{_fmt(doc['pointing_error_with_geometry_mrad'])} mrad with the geometric errors, against "
            f"{doc['orientation_budget_mrad']:.4f} mrad (eq. 23).")
    return "\n".join([head, legs, tail, "Margins to the limits (negative: violated by that much):", margins])


# --- tracker passes -----------------------------------------------------------------------------

def _coordinates(station):
    """``31.0444 N, 115.4637 W, 2800 m``."""
    return (f"{abs(station.latitude_deg):.4f} {'N' if station.latitude_deg >= 0 else 'S'}, "
            f"{abs(station.longitude_deg):.4f} {'E' if station.longitude_deg >= 0 else 'W'}, {station.height_m:.0f} m")


def passes_document(passes, station, start, end, earth_orientation, notes):
    """Return the ``--json`` document of ``tracker passes``."""
    return {
        "station": {"name": station.name, "latitude_deg": station.latitude_deg, "longitude_deg": station.longitude_deg,
                    "height_m": station.height_m},
        "window": {"start_utc": iso_utc(start), "end_utc": iso_utc(end)},
        "elevation_mask_deg": station.elevation_mask_deg,
        "earth_orientation": earth_orientation,
        "notes": notes,
        "passes": [dict({"pass": n}, **p.record()) for n, p in enumerate(passes, start=1)],
    }


def passes_text(passes, station, start, end, beta_max_rad):
    """Return the readable table of ``tracker passes``."""
    head = (f"Passes over {station.name} ({_coordinates(station)}) from {iso_utc(start)} to {iso_utc(end)}, "
            f"above {station.elevation_mask_deg:g} deg.")
    if not passes:
        return head + "\nNo pass in this window."
    rows = []
    for n, p in enumerate(passes, start=1):
        track = "-"
        if p.trackable:
            track = (f"{p.trackable_start_utc:%H:%M:%S}-{p.trackable_end_utc:%H:%M:%S} "
                     f"({(p.trackable_end_utc - p.trackable_start_utc).total_seconds():.0f} s)")
        rows.append([n, p.satellite, f"{p.rise_utc:%Y-%m-%d %H:%M:%S}", f"{p.culmination_utc:%H:%M:%S}",
                     f"{p.set_utc:%H:%M:%S}", f"{p.max_elevation_deg:.1f}", f"{p.duration_s:.0f}", track,
                     f"{p.min_sun_separation_deg:.1f}", f"{100 * p.sunlit_fraction:.0f}",
                     f"{p.station_sun_elevation_deg:.1f}", f"{p.tle_age_days:+.2f}"])
    legend = (f"Trackable: boresight within the tilt limit beta <= {math.degrees(beta_max_rad):g} deg. "
              "Times UTC. Sun: min boresight-Sun angle over the pass, and the Sun's elevation at culmination. Age: "
              "of the element set at culmination (of an OEM: since its CREATION_DATE).")
    return "\n".join([head, table(["#", "satellite", "rise", "culm.", "set", "max el", "dur [s]", "trackable",
                                   "sun sep", "sunlit %", "sun el", "age [d]"], rows, "rlllllrlrrrr"), legend])


# --- tracker plan -------------------------------------------------------------------------------

def _motion_line(summary):
    """The platform's programme from rise to set: park, approach, track, return (:mod:`tracker.plan.motion`)."""
    r, a, back, park = summary["recorded"], summary["approach"], summary["return"], summary["park_pose"]
    clock = lambda text: text[11:]  # noqa: E731  (the time of an ISO 8601 UTC stamp)
    legs = ", ".join(f"{v:.2f}" for v in park["length_mm"])
    late = (f", tracking {a['tracking_delayed_s']:.2f} s late (the approach could not reach the window's start)"
            if a["tracking_delayed_s"] > 0 else "")
    return (f"Recorded rise to set, {r['samples']} samples: park (beta 0, legs [{legs}] mm) until "
            f"{clock(a['start_utc'])}, approach {a['duration_s']:.2f} s{late}, track, return from "
            f"{clock(back['start_utc'])} ({back['duration_s']:.2f} s), parked from {clock(back['parked_utc'])}.")


def plan_text(summary, beta_max_rad, station, path, size, counts):
    """Return the short human summary of ``tracker plan``."""
    p = summary["pass"]
    t = summary["tracked"]
    e = summary["entry_pose"]
    legs = ", ".join(f"{v:.2f}" for v in e["length_mm"])

    def at(item, unit, digits=2):
        leg = f" (leg {item['leg']}" if "leg" in item else " ("
        sep = ", " if "leg" in item else ""
        value = "inf" if item["value"] is None else f"{item['value']:.{digits}f}"
        return f"{value}{' ' + unit if unit else ''}{leg}{sep}at {item['time_utc']})"

    lines = [
        f"{summary['satellite']} over {station.name}: rise {p['rise_utc']}, culmination {p['culmination_utc']} at "
        f"{p['max_elevation_deg']:.2f} deg, set {p['set_utc']} ({_coordinates(station)}).",
        f"Tracked (beta <= {math.degrees(beta_max_rad):g} deg): {t['start_utc']} to {t['end_utc']}, "
        f"{t['duration_s']:.2f} s, {t['samples']} samples at {t['rate_hz']:g} Hz; convention {summary['orientation']}.",
        _motion_line(summary),
        f"Entry pose (the first tracked sample): alpha {e['alpha_rad']:.6f} rad, beta {e['beta_rad']:.6f} rad, "
        f"legs [{legs}] mm.",
        f"Largest leg speed {at(summary['max_leg_speed_mm_s'], 'mm/s')}; acceleration "
        f"{at(summary['max_leg_acceleration_mm_s2'], 'mm/s^2')}.",
        f"Largest envelope: worst case {at(summary['max_envelope_worst_mm'], 'mm', 4)}, RSS "
        f"{at(summary['max_envelope_rss_mm'], 'mm', 4)}.",
        f"Smallest stroke margin {at(summary['min_stroke_margin_mm'], 'mm')}; Sun while tracking: closest "
        f"{summary['tracked_min_sun_separation_deg']:.1f} deg, margin {summary['sun_margin_deg']:+.1f} deg over the "
        f"{station.sun_exclusion_deg:g} deg exclusion.",
        f"Jacobian condition up to {at(summary['max_jacobian_condition'], '', 1)}; boresight error from +-"
        f"{summary['actuator_tolerance_mm']:g} mm actuators up to {at(summary['max_pointing_error_mrad'], 'mrad', 3)} "
        f"against {summary['orientation_budget_mrad']:.4f} mrad (eq. 23).",
        f"Joints: base up to {at(summary['max_base_joint_angle_deg'], 'deg', 2)}, platform up to "
        f"{at(summary['max_platform_joint_angle_deg'], 'deg', 2)}; smallest leg-leg gap "
        f"{at(summary['min_leg_clearance_mm'], 'mm', 1)}; lowest platform joint "
        f"{at(summary['min_platform_joint_height_mm'], 'mm', 1)} above the base.",
    ]
    lines += budget_lines(summary)
    violations = summary["violations"]
    hard = [v for v in violations if v["kind"] != "SUN"]
    if hard:
        lines.append(f"LIMIT VIOLATIONS ({len(hard)}):")
        for v in hard[:12]:
            lines.append(f"  {v['description']}")
        if len(hard) > 12:
            lines.append(f"  ... and {len(hard) - 12} more (see --json or /events)")
    else:
        lines.append("No limit violated.")
    total = sum(counts.values())
    written = f"{size / 1e6:.2f} MB, " if size is not None else ""

    lines.append(f"Wrote {path} ({written}{total} messages: "
                 + ", ".join(f"{topic} {n}" for topic, n in counts.items()) + ").")
    return "\n".join(lines)


def _urad(value, digits=0):
    return "inf" if value is None else f"{value:.{digits}f}"


def budget_lines(summary):
    """Return the pointing budget's lines of the plan summary: each term's largest value, the totals, the verdict."""
    b = summary.get("pointing_budget")
    if not b:
        return []
    names = {"hexapod_actuator_urad": "actuators", "hexapod_geometry_urad": "platform geometry",
             "orbit_urad": "orbit (1 sigma)", "earth_orientation_urad": "Earth orientation (1 sigma)",
             "refraction_urad": "refraction (1 sigma)", "point_ahead_model_urad": "eq. (1) point-ahead model"}
    terms = ", ".join(f"{names[k]} {_urad(v['max']) if v['max'] is None or v['max'] >= 10 else format(v['max'], '.2g')}"
                      for k, v in b["terms"].items())
    out = [f"Pointing budget, largest per term (urad): {terms}; total worst case up to "
           f"{_urad(b['max_total_worst_urad']['value'])}, RSS {_urad(b['max_total_rss_urad']['value'])}, against "
           f"{b['budget_urad']:.0f} urad (eq. 23)."]
    if b["outside_budget"]:
        shown = ", ".join(f"{s['start_utc'][11:]}-{s['end_utc'][11:]}" for s in b["outside_budget"][:4])
        more = f" and {len(b['outside_budget']) - 4} more" if len(b["outside_budget"]) > 4 else ""
        out.append(f"The total leaves the budget at {b['samples_outside_budget']} of {summary['tracked']['samples']} "
                   f"samples: {shown}{more}.")
    out.append(f"Verdict: {b['verdict']}.")
    eop = summary.get("earth_orientation")
    if eop and eop.get("level") == "note":
        out.append(eop["note"] + ".")
    return out


# --- tracker design -----------------------------------------------------------------------------

_VARIABLE_LABELS = {"base_radius": "R_B [m]", "platform_radius": "R_p [m]", "base_joint_offset": "phi_B [deg]",
                    "platform_joint_offset": "phi_p [deg]", "home_height": "home height [m]",
                    "mount_tilt": "mount tilt [deg]", "mount_tilt_azimuth": "mount tilt azimuth [deg]",
                    "mount_yaw": "mount yaw [deg]"}
_MARGIN_WORDS = {
    "stroke": "leg length to the stroke's ends", "base_joint": "base joints to their cone",
    "platform_joint": "platform joints to their cone", "leg_clearance": "gap between the nearest legs",
    "base_clearance": "lowest platform joint above the clearance", "condition": "Jacobian condition to its limit",
    "pointing": "boresight error (actuators) to the budget", "joint_spacing": "joint spacing to the hardware's",
    "speed": "leg speed to its limit", "acceleration": "leg acceleration to its limit",
    "pointing_with_geometry": "boresight error (+ geometric errors) to the budget (the goal)",
}


def _assessment_document(a):
    from tracker.hexapod.design import MARGIN_UNITS

    if a is None:
        return None

    def scaled(value, scale):
        return None if value is None else finite_or_none(value * scale)

    return {
        "poses": a.poses,
        "fraction_within_budget": a.fraction_within_budget,
        "fraction_within_budget_with_geometry": a.fraction_within_budget_with_geometry,
        "worst_pointing_mrad": scaled(a.worst_pointing_rad, 1e3),
        "p95_pointing_mrad": scaled(a.p95_pointing_rad, 1e3),
        "worst_pointing_with_geometry_mrad": scaled(a.worst_pointing_with_geometry_rad, 1e3),
        "p95_pointing_with_geometry_mrad": scaled(a.p95_pointing_with_geometry_rad, 1e3),
        "max_condition": finite_or_none(a.max_condition),
        "leg_length_range_mm": [a.length_min_m * 1e3, a.length_max_m * 1e3],
        "max_base_joint_angle_deg": math.degrees(a.max_base_joint_rad),
        "max_platform_joint_angle_deg": math.degrees(a.max_platform_joint_rad),
        "min_leg_clearance_mm": a.min_leg_clearance_m * 1e3,
        "min_platform_joint_height_mm": a.min_platform_joint_height_m * 1e3,
        "max_speed_mm_s": scaled(a.max_speed_m_s, 1e3),
        "max_acceleration_mm_s2": scaled(a.max_acceleration_m_s2, 1e3),
        "coverage": a.coverage,
        "margins": {name: {"value": finite_or_none(value * MARGIN_UNITS[name][1]), "unit": MARGIN_UNITS[name][0],
                           "relative": finite_or_none(a.relative_margins[name])}
                    for name, value in a.margins.items() if not math.isnan(value)},
        "violated": list(a.violated),
    }


def _monte_carlo_document(m):
    f = finite_or_none
    return {"with_geometry": m.with_geometry, "poses": m.poses, "draws": m.draws,
            "max_error_mrad": f(m.max_error_rad * 1e3), "max_bound_mrad": f(m.max_bound_rad * 1e3),
            "max_ratio": f(m.max_ratio), "vertex_ratio_min": f(m.vertex_ratio_min),
            "vertex_ratio_max": f(m.vertex_ratio_max), "second_order_urad": f(m.second_order_rad * 1e6),
            "second_order_scaling": f(m.second_order_scaling), "newton_iterations": m.newton_iterations,
            "skipped_poses": m.skipped_poses}


def design_document(result, window, out_path, figure):
    """Return the ``--json`` document of ``tracker design``."""
    from tracker.hexapod.design import MARGIN_UNITS, VARIABLES

    problem = result.problem
    hexapod, settings = problem.hexapod, problem.settings
    limits = hexapod.limits
    bounds = {}
    for name in problem.free:
        low, high = settings.bounds(name)
        scale = VARIABLES[name][2]
        bounds[name] = [low * scale, high * scale]
    blocked = []
    for limit, margin, relative in result.blocked:
        unit, scale = MARGIN_UNITS[limit]
        value = margin * scale
        shown = "inf" if not math.isfinite(value) else f"{-value:.4g}"
        blocked.append({"limit": limit, "margin": finite_or_none(value), "unit": unit,
                        "relative": finite_or_none(relative),
                        "text": f"{_MARGIN_WORDS[limit]}: short by {shown}{' ' + unit if unit else ''}"
                                + (f" ({-100 * relative:.1f} % of its scale)" if math.isfinite(relative) else "")})
    workspace = problem.workspace
    return {
        "workspace": {
            "kind": workspace.kind, "beta_max_deg": math.degrees(workspace.beta_max_rad),
            "passes": len(workspace.passes), "pass_samples": int(sum(len(p.directions) for p in workspace.passes)),
            "start_utc": iso_utc(window[0]) if window else None, "end_utc": iso_utc(window[1]) if window else None,
        },
        "orientation": hexapod.convention.value,
        "actuator_tolerance_mm": hexapod.actuator_tolerance_m * 1e3,
        "orientation_budget_mrad": hexapod.budget.orientation_rad * 1e3,
        "limits": {"stroke_mm": [limits.stroke_min_m * 1e3, limits.stroke_max_m * 1e3],
                   "base_joint_max_deg": math.degrees(limits.base_joint_max_rad),
                   "platform_joint_max_deg": math.degrees(limits.platform_joint_max_rad),
                   "base_joint_axis": limits.base_joint_axis.value,
                   "platform_joint_axis": limits.platform_joint_axis.value,
                   "leg_diameter_mm": limits.leg_diameter_m * 1e3, "base_clearance_mm": limits.base_clearance_m * 1e3,
                   "condition_max": limits.condition_max, "speed_max_mm_s": limits.speed_max_m_s * 1e3,
                   "acceleration_max_mm_s2": limits.acceleration_max_m_s2 * 1e3,
                   "min_joint_spacing_mm": settings.min_joint_spacing_m * 1e3},
        "variables": {"free": list(problem.free), "searched": list(problem.searched), "bounds": bounds},
        "configured": {"design": result.configured.describe(),
                       **{part: _assessment_document(a) for part, a in result.configured_assessment.items()}},
        "designed": {"design": result.designed.describe(),
                     **{part: _assessment_document(a) for part, a in result.designed_assessment.items()}},
        "search": {"seed": result.search.seed, "variables": list(result.search.variables),
                   "population": result.search.population, "generations": result.search.generations,
                   "evaluations": result.search.evaluations, "search_grid": list(settings.search_grid),
                   "search_poses": result.search.search_poses, "refine_poses": result.search.refine_poses,
                   "score": result.search.score, "message": result.search.message},
        "proof": {"verify_grid": list(settings.verify_grid),
                  "monte_carlo": [_monte_carlo_document(m) for m in result.monte_carlo]},
        "feasible": result.feasible,
        "violated": list(result.violated),
        "blocked": blocked,
        "binding": list(result.binding),
        "goal_met": result.goal_met,
        "output": str(out_path),
        "plot": figure,
    }


def _cell(value, spec, scale=1.0):
    if value is None:
        return "-"
    value = value * scale
    return "inf" if not math.isfinite(value) else format(value, spec)


def design_text(doc):
    """Return the readable report of ``tracker design``: the configured and the designed geometry side by side."""
    ws, lim = doc["workspace"], doc["limits"]
    before, after = doc["configured"], doc["designed"]
    out = [
        f"tracker design: workspace {ws['kind']} (beta <= {ws['beta_max_deg']:g} deg"
        + (f"; {ws['passes']} pass(es) from {ws['start_utc']} to {ws['end_utc']}, {ws['pass_samples']} directions"
           if ws["passes"] else "") + f"); convention {doc['orientation']}; "
        f"actuators +-{doc['actuator_tolerance_mm']:g} mm; "
        f"budget {doc['orientation_budget_mrad']:.4f} mrad (eq. 23).",
    ]
    s = doc["search"]
    searched = ", ".join(f"{_VARIABLE_LABELS[v].split(' [')[0]} in [{doc['variables']['bounds'][v][0]:g}, "
                         f"{doc['variables']['bounds'][v][1]:g}]" for v in doc["variables"]["searched"])
    out.append(f"Searched {searched or 'nothing (every variable fixed)'}: differential evolution, seed {s['seed']}, "
               f"{s['population']} candidates x {s['generations']} generations + "
               f"Nelder-Mead ({s['evaluations']} designs; "
               f"{s['search_poses']} cone poses each on the search grid, {s['refine_poses']} on the refinement's).")
    rows = [[_VARIABLE_LABELS[name], f"{before['design'][name]:.4f}", f"{after['design'][name]:.4f}"]
            for name in _VARIABLE_LABELS if name in ("base_radius", "platform_radius", "base_joint_offset",
                                                     "platform_joint_offset", "home_height")
            or name in doc["variables"]["free"]]
    out += ["", table(["design", "configured", "designed"], rows, "lrr")]
    for part in ("cone", "passes"):
        if part not in after:
            continue
        b, a = before.get(part), after.get(part)
        out.append("")
        if part == "cone":
            out.append(f"The cone: {a['poses']} poses ({doc['proof']['verify_grid'][0]} x "
                       f"{doc['proof']['verify_grid'][1]} grid over alpha in [0, 360) deg, beta in [0, "
                       f"{ws['beta_max_deg']:g}] deg).")
        else:
            out.append(f"The passes' commanded directions inside each design's cone: {b['poses'] if b else 0} samples "
                       f"(configured), {a['poses'] if a else 0} (designed).")
        if a is None or b is None:
            out.append("  no direction of the passes inside the " + ("configured" if b is None else "designed")
                       + " design's cone")
            if a is None:
                continue
        rows = [
            ["within budget, actuators", b and f"{100 * b['fraction_within_budget']:.2f} %",
             f"{100 * a['fraction_within_budget']:.2f} %", ""],
            ["within budget, + geometric errors", b and f"{100 * b['fraction_within_budget_with_geometry']:.2f} %",
             f"{100 * a['fraction_within_budget_with_geometry']:.2f} %", "the goal: 100 %"],
            ["worst boresight error [mrad]", b and _cell(b["worst_pointing_mrad"], ".3f"),
             _cell(a["worst_pointing_mrad"], ".3f"), f"budget {doc['orientation_budget_mrad']:.4f}"],
            ["  95th percentile [mrad]", b and _cell(b["p95_pointing_mrad"], ".3f"),
             _cell(a["p95_pointing_mrad"], ".3f"), ""],
            ["worst, + geometric errors [mrad]", b and _cell(b["worst_pointing_with_geometry_mrad"], ".3f"),
             _cell(a["worst_pointing_with_geometry_mrad"], ".3f"), ""],
            ["  95th percentile [mrad]", b and _cell(b["p95_pointing_with_geometry_mrad"], ".3f"),
             _cell(a["p95_pointing_with_geometry_mrad"], ".3f"), ""],
            ["max Jacobian condition", b and _cell(b["max_condition"], ".1f"), _cell(a["max_condition"], ".1f"),
             f"limit {lim['condition_max']:g}"],
            ["leg lengths needed [mm]", b and "{:.1f}-{:.1f}".format(*b["leg_length_range_mm"]),
             "{:.1f}-{:.1f}".format(*a["leg_length_range_mm"]), "stroke {:g}-{:g}".format(*lim["stroke_mm"])],
            ["largest base joint angle [deg]", b and f"{b['max_base_joint_angle_deg']:.2f}",
             f"{a['max_base_joint_angle_deg']:.2f}",
             f"cone {lim['base_joint_max_deg']:g} ({lim['base_joint_axis']} axis)"],
            ["largest platform joint angle [deg]", b and f"{b['max_platform_joint_angle_deg']:.2f}",
             f"{a['max_platform_joint_angle_deg']:.2f}",
             f"cone {lim['platform_joint_max_deg']:g} ({lim['platform_joint_axis']} axis)"],
            ["smallest leg-leg gap [mm]", b and f"{b['min_leg_clearance_mm']:.1f}", f"{a['min_leg_clearance_mm']:.1f}",
             f"legs {lim['leg_diameter_mm']:g} mm across"],
            ["lowest platform joint [mm]", b and f"{b['min_platform_joint_height_mm']:.1f}",
             f"{a['min_platform_joint_height_mm']:.1f}", f"clearance {lim['base_clearance_mm']:g}"],
        ]
        if part == "passes":
            rows += [["fastest leg [mm/s]", b and _cell(b["max_speed_mm_s"], ".2f"), _cell(a["max_speed_mm_s"], ".2f"),
                      f"limit {lim['speed_max_mm_s']:g}"],
                     ["largest leg acceleration [mm/s^2]", b and _cell(b["max_acceleration_mm_s2"], ".2f"),
                      _cell(a["max_acceleration_mm_s2"], ".2f"), f"limit {lim['acceleration_max_mm_s2']:g}"],
                     ["passes' time inside the cone", b and f"{100 * b['coverage']:.1f} %",
                      f"{100 * a['coverage']:.1f} %", ""]]
        out.append(table(["", "configured", "designed", ""], [[r[0], r[1] or "-", r[2], r[3]] for r in rows], "lrrl"))
        configured = (", ".join(b["violated"]) or "none") if b else "-"
        out.append(f"Hard limits violated: configured {configured}; designed {', '.join(a['violated']) or 'none'}.")
    if "passes" not in after:
        out.append("Leg speeds and accelerations are not checked over the cone, which has no time: --workspace both "
                   "also walks the passes.")
    out += ["", "Margins of the design (negative: violated by that much; relative: over the limit's scale):"]
    margin_rows = []
    for part in ("cone", "passes"):
        a = after.get(part)
        if not a:
            continue
        for name, m in a["margins"].items():
            margin_rows.append([part, _MARGIN_WORDS[name], _cell(m["value"], ".4g"), m["unit"],
                                _cell(m["relative"], ".1f", 100.0) + " %"])
    out.append(table(["part", "margin", "value", "unit", "relative"], margin_rows, "llrlr"))
    out.append(f"Binding: {', '.join(doc['binding'])} (within 5 % of their scale, or the closest).")
    out.append("")
    out.append("Proof, independent of the search: the library's pose validation on the "
               f"{doc['proof']['verify_grid'][0]} x "
               f"{doc['proof']['verify_grid'][1]} grid above (the search's: {s['search_poses']} cone poses a design, "
               f"{s['refine_poses']} in its refinement) and every sample of the passes, the actuator box's worst case "
               "exact over its vertices; and the exact kinematics (IK, then Newton FK of the erred legs):")
    for m in doc["proof"]["monte_carlo"]:
        what = "actuators and geometric errors" if m["with_geometry"] else "actuators"
        if m["skipped_poses"]:
            out.append(f"  Monte Carlo, {what}: {m['skipped_poses']} random pose(s) near a singularity "
                       "(condition above its limit) left out: the first-order bound means nothing there.")
        if not m["poses"]:
            continue
        out.append(f"  Monte Carlo, {what}: {m['poses']} random poses x {m['draws']} draws: largest error "
                   f"{m['max_error_mrad']:.4f} mrad against the first-order worst case {m['max_bound_mrad']:.4f} mrad "
                   f"(largest ratio {m['max_ratio']:.6f}); at the worst vertices exact/linear "
                   f"{m['vertex_ratio_min']:.6f}-{m['vertex_ratio_max']:.6f}, "
                   f"the difference x{m['second_order_scaling']:.2f} when the errors halve (second order).")
    out.append("")
    if doc["feasible"]:
        out.append("No hard limit violated by the design over the workspace. "
                   + ("Goal met: 100 % of the workspace within budget with the geometric errors too."
                      if doc["goal_met"] else
                      "Goal not met: the geometric errors take parts of the workspace over the budget (see above); "
                      "a calibration that shrinks them ([error_budget]) is the way on."))
    else:
        out.append("NO DESIGN MEETS EVERY LIMIT within the bounds; the best compromise found is written, and says so:")
        for b in doc["blocked"]:
            out.append(f"  blocked by {b['limit']}: {b['text']}")
    out.append(f"Wrote {doc['output']}" + (f" and {doc['plot']}" if doc["plot"] else "") + ".")
    return "\n".join(out)
