"""The inputs of ``tracker campaign`` read at the edge: the stations file (TOML, ``[[station]]``) -> one
configuration per station, with every error named ``FILE:LINE: station[i].key: ...``.

A station's table has the keys of a configuration's ``[station]`` (read by the same metadata, units and
ranges: :mod:`tracker.cli.config`) and an optional ``config = "FILE"`` (relative to the stations file):
that station's configuration, else ``--config``. The station's keys replace those of the configuration's
``[station]``, key by key (what the table does not write, e.g. a calibrated mount alignment, is kept);
when it is the same station (equal in every setting) the configuration is used as it is, so that a
plan of the campaign is byte for byte the plan ``tracker plan --config FILE`` writes.
"""

from pathlib import Path

from tracker.cli.config import _Errors, _read_class, _unknown, load_config  # the config's own reader, reused
from tracker.cli.tomldepth import check_nesting
from tracker.exceptions import ConfigError
from tracker.files import read_text
from tracker.settings import specs
from tracker.sky.station import Station
from tracker.text import note_values, shown

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

POSITION_KEYS = ("latitude_deg", "longitude_deg", "height_m")
_KEYS = {k for spec in specs(Station).values() for k in (spec.key, *spec.deprecated)}


class _StationErrors(_Errors):
    """The config reader's error collector, with lines found inside the i-th ``[[station]]`` table."""

    def __init__(self, source, text, block):
        super().__init__(source, text)
        self.block = block

    def add(self, path, key, message, warning=False):
        from tracker.campaign.stations import key_line

        table = path[1] if len(path) > 1 else None
        line = key_line(self.text, self.block, key, table)
        where = f"{self.source}:{line}" if line else self.source
        name = shown(".".join((f"station[{self.block + 1}]",) + tuple(path[1:]) + ((key,) if key else ())), 120)
        (self.warnings if warning else self.found).append((line or 0, f"{where}: {name}: {message}"))


def _inherited(station, table, base):
    """``station`` with every setting its table does not write taken from ``base`` (the ``[station]`` of
    its configuration): a calibrated mount alignment, the mask, the weather stay what that file says, as
    ``tracker plan --station`` keeps them."""
    from dataclasses import replace

    kept = {name: getattr(base, name) for name, spec in specs(Station).items()
            if spec.key not in table and not any(old in table for old in spec.deprecated)}
    return replace(station, **kept)


def read_stations(path, default_config, load=load_config):
    """Return ``[(station, config, where)]`` of a stations file: each station's
    :class:`~tracker.sky.station.Station`, its :class:`~tracker.cli.config.Config` (its ``config`` file or
    ``default_config``, the station in its ``[station]``) and ``FILE:LINE`` of its table.

    Raises :class:`ConfigError` with every error of the file (one line each, file order): not TOML, no
    ``[[station]]``, a station without a position (``latitude_deg``, ``longitude_deg``, ``height_m``) or
    a name, a bad or unknown key, a duplicate name (case-insensitive), a ``config`` that cannot be read.
    """
    from tracker.campaign.stations import block_lines

    source = str(path)
    text = read_text(path, ConfigError, "stations")
    check_nesting(text, source)  # tomllib recurses: a 50,000-deep array would be a RecursionError
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        import re

        match = re.search(r"line (\d+)", str(exc))
        raise ConfigError(f"{source}{':' + match.group(1) if match else ''}: invalid TOML: {exc}") from None
    lines = block_lines(text)
    other = [k for k in document if k != "station"]
    if other:
        raise ConfigError(f"{source}: {shown(other[0], 60)}: unknown key or table (a stations file holds [[station]] "
                          "tables only)")
    tables = document.get("station")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise ConfigError(f"{source}: no [[station]] table (an array of tables, one per station)")
    base = Path(path).resolve().parent
    found, errors_all, names = [], [], {}
    for i, table in enumerate(tables):
        where = f"{source}:{lines[i]}" if i < len(lines) else source
        errors = _StationErrors(source, text, i)
        table = dict(table)
        config_name = table.pop("config", None)
        missing = [k for k in POSITION_KEYS if k not in table]
        if missing:
            errors.add(("station",), None, f"no position: {', '.join(missing)} missing (each station needs "
                                           "latitude_deg, longitude_deg and height_m)")
        if "name" not in table:
            errors.add(("station",), None, "no name (each station needs a unique name)")
        used = set()
        station = None if missing else _read_class(Station, table, ("station",), used, errors, base)
        if not missing:
            _unknown(table, used | {k for k in table if k in _KEYS}, specs(Station), ("station",), errors)
        name = table.get("name")
        if isinstance(name, str):
            note_values(name)  # shown escaped wherever it is printed (tracker.text)
        if isinstance(name, str) and name.strip():
            folded = name.strip().casefold()
            if folded in names:
                errors.add(("station",), "name", f"{shown(name, quote=True)}: a duplicate name (station "
                                                 f"{names[folded][0]} is called so, {names[folded][1]})")
            else:
                names[folded] = (i + 1, where)
        elif "name" in table:
            errors.add(("station",), "name", "must be a non-empty string")
        config = None
        if config_name is not None:
            if not isinstance(config_name, str) or not config_name.strip():
                errors.add(("station",), "config", "must be the path of a configuration file")
            else:
                config_path = Path(config_name).expanduser()
                config_path = config_path if config_path.is_absolute() else base / config_path
                try:
                    config = load(str(config_path))
                except ConfigError as exc:
                    errors.add(("station",), "config", str(exc).split("\n")[0])
        errors_all += errors.found
        if station is not None and not errors.found:
            config = config or default_config
            station = _inherited(station, table, config.station)
            if station != config.station:
                config = config.overridden(f"[station] of {where}", station=station)
            found.append((station, config, where))
    if errors_all:
        raise ConfigError("\n".join(m for _, m in sorted(errors_all, key=lambda item: item[0])))
    return found
