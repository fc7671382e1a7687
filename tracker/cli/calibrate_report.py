"""``tracker calibrate fit`` and ``check``: the fit, the calibrated configuration, and their reports (text,
``--json``, ``--plot``)."""

from tracker.cli.calibrate import command_files, positive, problem_of, read_rows, with_parameters
from tracker.cli.common import load, warn

#: what each kind of measurement cannot identify, whatever the schedule (its geometry: the fit's numbers say how
#: much of each a given set of measurements pins down)
BLIND = {
    "laser-tracker poses": "the mount's orientation in ENU, the boresight's direction and the camera's roll: a "
                           "laser tracker measures the platform in the base frame, not where it points",
    "star sightings": "any translation (of the six base joints together, of the six platform joints together in the "
                      "platform frame - along the boresight too): a star at infinity shows only where the camera "
                      "points; and a turn of the base joints against the mount, or of the platform joints against "
                      "the boresight and roll",
    "satellite sightings": "as star sightings: translations, and turns of the joints against the mount or boresight "
                           "(a satellite hundreds of km away shows a millimetre's translation as nanoradians); "
                           "each row also carries the orbit's error",
}


def _summary(problem, normalized, keep=None):
    import numpy as np

    per_row = np.sqrt((normalized**2).mean(axis=1))
    physical = problem.physical(normalized, keep)
    out = {"rms_sigma": float(np.sqrt((normalized**2).mean())), "max_sigma": float(per_row.max()),
           "outliers_3_sigma": int(np.sum(per_row > 3.0))}
    for name, values in physical.items():
        out[f"rms_{name}"] = float(np.sqrt((values**2).mean()))
        out[f"max_{name}"] = float(values.max())
    return out


def _rms_text(kind, summary):
    if kind == "laser-tracker poses":
        return f"{summary['rms_position_mm']:.4g} mm, {summary['rms_rotation_urad']:.4g} urad per pose"
    return f"{summary['rms_offset_arcsec']:.4g} arcsec"


def run_fit(args, out):
    from dataclasses import replace
    import datetime as dt
    import hashlib

    import numpy as np

    from tracker.calibrate.assess import percentile_95, predicted_cone_error
    from tracker.calibrate.fit import fit
    from tracker.cli.render import dumps
    from tracker.exceptions import SettingError
    from tracker.files import check_output, write_output
    from tracker.hexapod.calibration import UNIT_NAMES, UNIT_SCALE, Posterior
    from tracker.timeutil import iso_utc

    config = load(args)
    positive(args.outlier_sigma, "--outlier-sigma")
    inputs = command_files(args, config, args.measurements)
    check_output(args.out, inputs=inputs)
    if args.plot:
        check_output(args.plot, inputs=command_files(args, config, args.measurements, args.out))
    rows = read_rows(args.measurements, station=config.station)
    model, problem, note = problem_of(config, rows, args)
    try:
        result = fit(problem, model, robust=args.robust, outlier_sigma=args.outlier_sigma)
    except SettingError as exc:
        raise _diverged(args.measurements, exc) from None
    used = np.flatnonzero(result.used)
    before = _summary(problem, result.residual_before)
    after = _summary(problem, result.residual_after[used], used)
    with open(args.measurements, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    text = _rms_text(rows.kind, after)
    posterior = Posterior(measurements=rows.kind, source=str(args.measurements), sha256=digest,
                          date_utc=iso_utc(dt.datetime.now(dt.timezone.utc)), rows=len(used),
                          residual_rms=after["rms_sigma"], residual_rms_text=text, parameters=UNIT_NAMES,
                          covariance=tuple(map(tuple, (result.covariance * UNIT_SCALE**2).tolist())))
    calibration = replace(config.hexapod.calibration, posterior=posterior)
    try:
        calibrated = with_parameters(config, model, result.theta, calibration, source="tracker calibrate fit")
    except SettingError as exc:
        raise _diverged(args.measurements, exc) from None
    k = calibration.budget_sigma
    prior_error = predicted_cone_error(model.state(model.nominal_vector), model.prior, config.hexapod, k)
    posterior_error = predicted_cone_error(model.state(result.theta), result.covariance, calibrated.hexapod, k)
    header = [f"# Calibrated by tracker calibrate fit from {args.measurements} ({rows.kind}, sha256 {digest})",
              f"# on {posterior.date_utc}: residual RMS {text} ({after['rms_sigma']:.3f} sigma), {len(used)} of "
              f"{len(rows)} rows",
              f"# predicted boresight error over the cone ({k:g} sigma): worst {posterior_error.max() * 1e6:.1f} "
              f"urad, 95 % {percentile_95(posterior_error) * 1e6:.1f} urad (the drawing's: "
              f"{prior_error.max() * 1e6:.0f} urad)"]
    spread = np.sqrt(np.diag(result.covariance))
    prior_spread = np.sqrt(np.diag(model.prior))
    row_rms = lambda r: float(np.sqrt((r**2).mean()))  # noqa: E731
    document = {
        "measurements": rows.kind, "file": str(args.measurements), "sha256": digest, "rows": len(rows),
        "used": len(used), "note": note,
        "rejected": [{"where": rows.where(i), "residual_sigma": row_rms(result.residual_after[i])}
                     for i in result.rejected],
        "residuals": {"before": before, "after": after,
                      "per_row": [{"where": rows.where(i), "before_sigma": row_rms(result.residual_before[i]),
                                   "after_sigma": row_rms(result.residual_after[i]), "used": bool(result.used[i])}
                                  for i in range(len(rows))]},
        "identifiability": {"singular_values": [float(v) for v in result.singular_values], "seen": result.seen,
                            "condition": result.condition, "blind": BLIND[rows.kind],
                            "cannot_see": [name for name, removed in result.motions if removed < 0.05],
                            "weakly_seen": [name for name, removed in result.motions if 0.05 <= removed < 0.5],
                            "motions": [{"motion": name, "prior_variance_removed": removed}
                                        for name, removed in result.motions]},
        "pointing": {"sigma_factor": k,
                     "drawing": {"worst_urad": float(prior_error.max() * 1e6),
                                 "p95_urad": percentile_95(prior_error) * 1e6},
                     "calibrated": {"worst_urad": float(posterior_error.max() * 1e6),
                                    "p95_urad": percentile_95(posterior_error) * 1e6}},
        "parameters": [{"name": name, "drawing": float(model.nominal_vector[i] * UNIT_SCALE),
                        "fitted": float(result.theta[i] * UNIT_SCALE), "sigma": float(spread[i] * UNIT_SCALE),
                        "prior_sigma": float(prior_spread[i] * UNIT_SCALE)} for i, name in enumerate(UNIT_NAMES)],
        "fit_seconds": result.seconds, "evaluations": result.evaluations, "out": args.out, "plot": args.plot,
    }
    if args.plot:
        from tracker.cli.plots import calibration_figure

        calibration_figure(args.plot, problem, result, rows.kind,
                           inputs=command_files(args, config, args.measurements, args.out))
    write_output(args.out, "\n".join(header) + "\n" + calibrated.to_toml(), inputs=inputs)
    if args.json:
        print(dumps(document), file=out)
    else:
        print("\n".join(fit_lines(document)), file=out)
    if result.rejected.size:
        warn([f"{len(result.rejected)} outlier row(s) left out: "
              + ", ".join(r["where"] for r in document["rejected"][:10])
              + (" ..." if len(result.rejected) > 10 else "")])
    return 0


def _diverged(path, error):
    """The error of a fit that left the settings' ranges: a platform no configuration holds, most likely because
    the measurements are of another station (its sky turned) or another platform."""
    from tracker.exceptions import MeasurementError

    return MeasurementError(f"{path}: the fit diverged: measurements of another station or platform? (the fitted "
                            f"{error})")


def residual_line(label, s):
    physical = ", ".join(f"{name[4:]} {value:.4g}" for name, value in s.items()
                         if name.startswith("rms_") and name != "rms_sigma")
    return (f"{label}: RMS {s['rms_sigma']:.3f} sigma ({physical}), max {s['max_sigma']:.2f} sigma, "
            f"{s['outliers_3_sigma']} row(s) beyond 3 sigma")


def fit_lines(d):
    """The text report of ``tracker calibrate fit`` from its JSON document."""
    i = d["identifiability"]
    p = d["pointing"]
    seen = [v for v in i["singular_values"] if v >= 1.0]
    lines = [f"Fitted {d['used']} of {d['rows']} {d['measurements']} from {d['file']} in {d['fit_seconds']:.2f} s "
             f"({d['evaluations']} evaluations)" + (f"; {d['note']}" if d["note"] else "") + ".",
             residual_line("Residuals before (the drawing)", d["residuals"]["before"]),
             residual_line("Residuals after", d["residuals"]["after"])]
    lines += [f"  rejected {r['where']}: {r['residual_sigma']:.1f} sigma" for r in d["rejected"]]
    lines.append(f"Identifiable: {i['seen']} of {len(i['singular_values'])} combinations known better than the "
                 f"drawing (singular values of the scaled Jacobian >= 1: {seen[0] if seen else 0:.3g} down to "
                 f"{seen[-1] if seen else 0:.3g}; their condition {i['condition']:.3g}).")
    lines.append(f"What {d['measurements']} cannot see: {i['blind']}.")
    if i["cannot_see"]:
        lines.append("Here, these stay at the drawing (under 5 % of its uncertainty removed):")
        lines += [f"  - {name}" for name in i["cannot_see"]]
    if i["weakly_seen"]:
        lines.append("and these are seen only weakly (under half removed):")
        lines += [f"  - {name}" for name in i["weakly_seen"]]
    lines.append(f"Predicted boresight error over the cone ({p['sigma_factor']:g} sigma): worst "
                 f"{p['calibrated']['worst_urad']:.1f} urad, 95 % {p['calibrated']['p95_urad']:.1f} urad (the "
                 f"drawing's tolerances: worst {p['drawing']['worst_urad']:.0f} urad, 95 % "
                 f"{p['drawing']['p95_urad']:.0f} urad).")
    lines.append(f"Wrote {d['out']}: the calibrated configuration (tracker plan --config {d['out']})."
                 + (f" Plot: {d['plot']}." if d["plot"] else ""))
    return lines


def run_check(args, out):
    """``tracker calibrate check``: exit 0 when the configuration reproduces the measurements (RMS within
    ``--max-rms-sigma``, no row beyond ``--row-max-sigma``), 1 when it does not."""
    import numpy as np

    from tracker.cli.render import dumps

    config = load(args)
    positive(args.max_rms_sigma, "--max-rms-sigma")
    positive(args.row_max_sigma, "--row-max-sigma")
    path = args.sightings or args.poses
    rows = read_rows(path, station=config.station)
    model, problem, note = problem_of(config, rows, args)
    residual, _ = problem.residuals(model.nominal_vector)
    summary = _summary(problem, residual)
    physical = problem.physical(residual)
    per_row = [{"where": rows.where(k), "residual_sigma": float(np.sqrt((residual[k] ** 2).mean())),
                **{name: float(values[k]) for name, values in physical.items()}} for k in range(len(rows))]
    beyond = [row["where"] for row in per_row if row["residual_sigma"] > args.row_max_sigma]
    reasons = ([f"RMS {summary['rms_sigma']:.3f} sigma above --max-rms-sigma {args.max_rms_sigma:g}"]
               if summary["rms_sigma"] > args.max_rms_sigma else [])
    if beyond:
        reasons.append(f"{len(beyond)} row(s) beyond --row-max-sigma {args.row_max_sigma:g}: {', '.join(beyond[:5])}"
                       + (" ..." if len(beyond) > 5 else ""))
    calibration = config.calibration.posterior
    document = {"config": config.described_source(), "calibrated": bool(calibration and calibration.calibrated),
                "measurements": rows.kind, "file": str(path), "rows": len(rows), "note": note,
                "residuals": summary, "per_row": per_row,
                "verdict": {"reproduced": not reasons, "max_rms_sigma": args.max_rms_sigma,
                            "row_max_sigma": args.row_max_sigma, "rows_beyond": len(beyond), "reasons": reasons}}
    status = 1 if reasons else 0
    if args.json:
        print(dumps(document), file=out)
        return status
    print(residual_line(f"{config.described_source()} against {len(rows)} {rows.kind} of {path}", summary), file=out)
    if calibration and calibration.calibrated:
        print(f"(calibrated by {calibration.describe()})", file=out)
    for row in per_row:
        extra = ", ".join(f"{k} {v:.4g}" for k, v in row.items() if k not in ("where", "residual_sigma"))
        print(f"  {row['where']}: {row['residual_sigma']:.2f} sigma ({extra})", file=out)
    if reasons:
        print(f"Not reproduced (exit 1): {'; '.join(reasons)}: recalibrate (tracker calibrate fit).", file=out)
    else:
        print(f"Reproduced: RMS within {args.max_rms_sigma:g} sigma, no row beyond {args.row_max_sigma:g} sigma.",
              file=out)
    return status
