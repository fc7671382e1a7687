"""Shared test helpers: synthetic element sets and the geometry of a known pass."""

import datetime as dt

import pytest

from tracker.elements import parse_tle, synthesize_tle

UTC = dt.timezone.utc
SAMPLE_EPOCH = dt.datetime(2026, 12, 14, tzinfo=UTC)
# the shipped sample's first trackable pass (data/cubesat-350km.tle over config/default.toml)
SAMPLE_PASS_RISE = dt.datetime(2026, 12, 14, 1, 39, 8, tzinfo=UTC)


def element_set(altitude_km=350.0, inclination_deg=51.6, epoch=SAMPLE_EPOCH, raan_deg=324.0, arg_lat_deg=0.0,
                name="TEST", number=99350):
    line1, line2 = synthesize_tle(altitude_km, inclination_deg, epoch, raan_deg, arg_lat_deg, catalog_number=number)
    return parse_tle(f"{name}\n{line1}\n{line2}\n", "test.tle")[0]


def tle_text(**kwargs):
    e = element_set(**kwargs)
    return f"{e.name}\n{e.tle[0]}\n{e.tle[1]}\n"


def run(capsys, *args):
    """Run the command line in-process; return (exit status, stdout, stderr)."""
    from tracker.cli import main

    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code, out, err
