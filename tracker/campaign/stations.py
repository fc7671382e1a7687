"""The stations of a campaign: each with its own platform and settings (:class:`StationSetup`).

A stations file is TOML, an array of tables, each with the keys of a configuration's ``[station]``
table and an optional ``config = "FILE"`` naming that station's configuration (its platform, limits,
settings; relative to the stations file); without it, the campaign's ``--config``::

    [[station]]
    name = "Tenerife"
    latitude_deg = 28.3
    longitude_deg = -16.51
    height_m = 2390
    config = "ogs-designed.toml"

    [station.weather]      # belongs to the station above
    temperature_c = 5

Names are unique (case-insensitive). The TOML is read at the edge (:mod:`tracker.cli.campaign_inputs`);
this module holds what the engine ships to its workers and the pure helpers.
"""

from dataclasses import dataclass
import re


@dataclass(frozen=True)
class StationSetup:
    """Everything the campaign's tasks need of one station, picklable (sent once to each worker).

    ``config_toml``/``config_source`` are what a recording of ``tracker plan`` with this station's
    configuration says (:class:`tracker.record.writer.RecordingInputs`).
    """

    index: int
    name: str
    station: object  # tracker.sky.station.Station
    hexapod: object  # tracker.hexapod.platform.Hexapod
    pointing: object  # tracker.sky.pointing.PointingSettings
    plan: object  # tracker.plan.trajectory.PlanSettings
    orbit: object  # tracker.sky.elements.OrbitSettings
    earth: object  # tracker.sky.earth.EarthOrientationSettings
    ephemeris_sigma_m: float  # orbit_uncertainty.ephemeris_sigma_m (an OEM without covariance)
    config_toml: str
    config_source: str
    where: str  # FILE:LINE of its [[station]] header
    acquisition: object = None  # tracker.plan.acquisition.AcquisitionSettings (the plan's verdicts and scan)


_HEADER = re.compile(r"^\s*\[\[\s*station\s*\]\]\s*(#.*)?$")
_ANY_HEADER = re.compile(r"^\s*\[")
_SUB_HEADER = re.compile(r"^\s*\[\s*station\s*\.\s*([A-Za-z0-9_-]+)\s*\]\s*(#.*)?$")


def block_lines(text):
    """Return the 1-based line of each ``[[station]]`` header of a stations file, in order.

    >>> block_lines('# s\\n[[station]]\\nname = "a"\\n\\n[[ station ]]\\n')
    [2, 5]
    """
    return [number for number, line in enumerate(text.splitlines(), start=1) if _HEADER.match(line)]


def key_line(text, block, key, table=None):
    """Return the line of ``key`` in the ``block``-th (0-based) ``[[station]]`` table, or in its sub-table
    ``[station.TABLE]``; the header's line when it is not written there (None without such a block)."""
    headers = block_lines(text)
    if block >= len(headers):
        return None
    lines = text.splitlines()
    start = headers[block]
    end = headers[block + 1] - 1 if block + 1 < len(headers) else len(lines)
    inside = table is None
    pattern = re.compile(r"^\s*" + re.escape(key) + r"\s*=") if key else None
    table_line = None
    for number in range(start + 1, end + 1):
        line = lines[number - 1]
        sub = _SUB_HEADER.match(line)
        if sub or (_ANY_HEADER.match(line) and not line.lstrip().startswith("[[")):
            inside = bool(sub) and sub.group(1) == table
            if inside:
                table_line = number
            continue
        if inside and pattern is not None and pattern.match(line):
            return number
    return table_line or start


def file_name(name):
    """Return a station's or satellite's name as a safe file-name part: letters, digits, ``.``, ``_`` and ``-``
    kept, anything else ``_``, at most 60 characters.

    >>> file_name("Observatorio del Teide / OGS")
    'Observatorio_del_Teide_OGS'
    """
    cleaned = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "unnamed"
    return cleaned[:60]
