"""``tracker calibrate check``: the calibrated configuration reproduces the fit's residuals, and the check has an
exit status an operator can script."""

import json

import pytest

from tracker.cli.config import load_config
from tracker.cli.main import main

from helpers import run


def _ok(*args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    assert info.value.code == 0, args


@pytest.fixture(scope="module", params=["sightings"])
def fitted(request, tmp_path_factory):
    """A rehearsal, fitted: ``(kind, measured, calibrated, truth, fit document)``."""
    kind = request.param
    folder = tmp_path_factory.mktemp(kind)
    schedule, measured, calibrated, truth = (folder / n for n in ("plan.csv", "measured.csv", "cal.toml", "truth.toml"))
    what = ("--sightings", "12", "--start", "2026-12-14T04:00:00Z") if kind == "sightings" else ("--poses", "12")
    _ok("calibrate", "plan", *what, "--csv", str(schedule))
    _ok("calibrate", "simulate", "--schedule", str(schedule), "--out", str(measured), "--truth-out", str(truth),
        "--seed", "2")
    with pytest.raises(SystemExit):
        main(["calibrate", "fit", str(measured), "--out", str(calibrated), "--json"])
    return kind, measured, calibrated, truth


def _check(capsys, kind, measured, *more):
    return run(capsys, "calibrate", "check", f"--{kind}", str(measured), *more)


def test_the_calibrated_configuration_reproduces_the_fits_residuals(fitted, capsys):
    kind, measured, calibrated, _ = fitted
    posterior = load_config(calibrated).calibration.posterior
    code, out, err = _check(capsys, kind, measured, "--config", str(calibrated), "--json")
    assert code == 0, err
    checked = json.loads(out)["residuals"]
    # the configuration is written to 12 significant digits: the residuals move by ~1e-9 of themselves
    assert checked["rms_sigma"] == pytest.approx(posterior.residual_rms, rel=1e-6)
    if kind == "sightings":  # the fitted camera roll is the configuration's (before: not written, 0.5 % off)
        assert load_config(calibrated).calibration.camera_roll_angle_rad != 0.0
