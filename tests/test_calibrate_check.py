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


@pytest.fixture(scope="module", params=["sightings", "poses"])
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


def test_check_exits_1_when_the_configuration_does_not_reproduce_the_measurements(fitted, capsys):
    kind, measured, calibrated, truth = fitted
    code, out, err = _check(capsys, kind, measured, "--config", str(calibrated))
    assert code == 0, err
    assert out.splitlines()[-1] == "Reproduced: RMS within 1.5 sigma, no row beyond 3 sigma."
    code, out, err = _check(capsys, kind, measured, "--config", str(truth), "--json")  # the truth: the noise alone
    assert code == 0 and json.loads(out)["verdict"]["reproduced"], out
    # the drawing, uncalibrated: every row far beyond 3 sigma
    code, out, err = _check(capsys, kind, measured)
    assert code == 1 and err == ""
    rows = load_config(calibrated).calibration.posterior.rows
    assert out.splitlines()[-1].startswith("Not reproduced (exit 1): RMS ")
    assert f"; {rows} row(s) beyond --row-max-sigma 3: {measured}:" in out.splitlines()[-1]
    code, out, _ = _check(capsys, kind, measured, "--json")
    verdict = json.loads(out)["verdict"]
    assert code == 1 and not verdict["reproduced"] and verdict["rows_beyond"] == rows
    # the thresholds are the operator's: the calibrated configuration against a tight RMS
    code, out, _ = _check(capsys, kind, measured, "--config", str(calibrated), "--max-rms-sigma", "0.1", "--json")
    assert code == 1 and json.loads(out)["verdict"]["reasons"][0].startswith("RMS ")
    code, out, err = _check(capsys, kind, measured, "--config", str(calibrated), "--row-max-sigma", "0")
    assert code == 2 and err.strip() == "tracker: error: --row-max-sigma: must be > 0, got 0"


def test_check_help_gives_the_exit_status(capsys):
    code, out, _ = run(capsys, "calibrate", "check", "--help")
    assert code == 0
    text = " ".join(out.split())
    assert "Exit status: 0 when the configuration reproduces the measurements" in text
    assert "1 when it does not (recalibrate), 2 for an error" in text and "--max-rms-sigma S" in text


def test_the_readmes_rehearsal_is_a_block_that_runs_when_copied():
    """Each line of the README's rehearsal parses with the real parser, and each reads only what a line before
    it wrote (the run itself, ~10 s, is the fixtures' above with fewer rows)."""
    import re
    import shlex

    from tracker.cli.main import build_parser
    from tracker.shipped import shipped_file

    readme = (shipped_file("config", "default.toml").parents[1] / "README.md").read_text(encoding="utf-8")
    block = re.search(r"A rehearsal before hardware, as it runs when copied.*?\n```\n(.*?)```", readme, re.S).group(1)
    lines = [shlex.split(line) for line in block.strip().splitlines()]
    assert [line[:3] for line in lines] == [["tracker", "calibrate", "plan"], ["tracker", "calibrate", "simulate"],
                                            ["tracker", "calibrate", "fit"], ["tracker", "calibrate", "check"],
                                            ["tracker", "plan", "--config"]]
    written = set()
    for line in lines:
        args = build_parser().parse_args(line[1:])  # a missing --csv, --schedule or --out exits 2 here
        for name in ("schedule", "measurements", "sightings", "config"):
            value = getattr(args, name, None)
            assert not isinstance(value, str) or value in written, (line, value)  # plan's --sightings is N
        written |= {getattr(args, name) for name in ("csv", "out") if getattr(args, name, None)}
    assert written >= {"sightings.csv", "measured.csv", "calibrated.toml"}


@pytest.mark.parametrize("verb", ["plan", "simulate"])
def test_the_sigma_deg_default_is_given_in_degrees(capsys, verb):
    code, out, _ = run(capsys, "calibrate", verb, "--help")
    assert code == 0
    assert "rotation component (default 0.00114592: 20 urad)" in " ".join(out.split())  # 20e-6 rad in degrees
