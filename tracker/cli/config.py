"""TOML configuration -> the settings each stage defines; validated once, here, at the edge.

Each table is read by the metadata of its settings dataclass (:mod:`tracker.settings`): the key and
its unit, the default, the range. Every error names the file, the line where it can be found, and
the key path, and all errors of a file are reported at once, in file order::

    site.toml:14: platform.base_radius_m: must be > 0, got -1.5

Unknown keys and tables are errors, with a "did you mean" when a known name is close (a typo must not
silently fall back to a default). Renamed keys are still read, with a warning.

Layering: a configuration file says only what differs from the shipped default (``config/default.toml``
in the repo: the designed platform of ``config/designed-example.toml`` with the paper's Table 1 budget);
every key it does not give is the shipped default's, the same for every file (a site file with only
``[station]`` plans on the shipped platform). ``--config NAME``, a bare name without a folder or a suffix,
is a shipped configuration (``paper``: the paper's Section 3.1 platform; ``default``;
``designed-example``) from any folder; ``./NAME`` is a file of that name. The library's own dataclass
defaults stay the paper's (the maths is checked against the paper with them).
"""

from dataclasses import dataclass, field, replace
import difflib
import enum
import json
import math
from pathlib import Path
import re

from tracker.exceptions import ConfigError, SettingError
from tracker.files import read_text
from tracker.hexapod.attitude import AttitudeSettings
from tracker.hexapod.calibration import CalibrationSettings
from tracker.hexapod.design import DesignSettings
from tracker.hexapod.envelopes import ErrorBudget
from tracker.hexapod.geometry import PlatformGeometry
from tracker.hexapod.limits import Limits
from tracker.hexapod.platform import ActuatorSettings, Hexapod
from tracker.plan.acquisition import AcquisitionSettings
from tracker.plan.trajectory import PlanSettings
from tracker.settings import REQUIRED, default_of, describe_shape, flatten_shaped, map_shaped, specs, to_table
from tracker.shipped import shipped_file
from tracker.sky.earth import EarthOrientationSettings
from tracker.sky.elements import OrbitSettings
from tracker.sky.pointing import PointingSettings
from tracker.sky.station import Station
from tracker.sky.uncertainty import OrbitUncertaintyModel, OrbitUncertaintySettings
from tracker.text import shown

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

#: the configurations shipped in config/, reachable as --config NAME from any folder
SHIPPED_CONFIGS = ("default", "designed-example", "paper")
DEFAULT_CONFIG_NAME = "default.toml"  # the shipped configuration every file is layered on

#: table name -> {Config attribute: settings class}, in the order of the shipped file
TABLES = {
    "station": {"station": Station},
    "earth_orientation": {"earth": EarthOrientationSettings},
    "orbit": {"orbit": OrbitSettings},
    "orbit_uncertainty": {"orbit_uncertainty_source": OrbitUncertaintySettings,
                          "orbit_uncertainty": OrbitUncertaintyModel},
    "platform": {"geometry": PlatformGeometry, "attitude": AttitudeSettings},
    "error_budget": {"budget": ErrorBudget},
    "actuator": {"actuator": ActuatorSettings},
    "limits": {"limits": Limits},
    "pointing": {"pointing": PointingSettings},
    "plan": {"plan": PlanSettings},
    "acquisition": {"acquisition": AcquisitionSettings},
    "design": {"design": DesignSettings},
    "calibration": {"calibration": CalibrationSettings},
}
#: old table name -> new one
RENAMED_TABLES = {"errors": "error_budget"}
#: (old table, key) -> new table, for keys that moved
MOVED_KEYS = {("platform", "beta_max_deg"): "limits"}


@dataclass(frozen=True)
class Config:
    """A whole configuration, validated: one settings object per stage."""

    source: str  # the file it came from (and the command-line overrides), for messages and recordings
    text: str  # its exact text
    station: Station
    earth: EarthOrientationSettings = field(default_factory=EarthOrientationSettings)
    orbit: OrbitSettings = field(default_factory=OrbitSettings)
    orbit_uncertainty_source: OrbitUncertaintySettings = field(default_factory=OrbitUncertaintySettings)
    orbit_uncertainty: OrbitUncertaintyModel = field(default_factory=OrbitUncertaintyModel)
    geometry: PlatformGeometry = field(default_factory=PlatformGeometry)
    attitude: AttitudeSettings = field(default_factory=AttitudeSettings)
    budget: ErrorBudget = field(default_factory=ErrorBudget)
    actuator: ActuatorSettings = field(default_factory=ActuatorSettings)
    limits: Limits = field(default_factory=Limits)
    pointing: PointingSettings = field(default_factory=PointingSettings)
    plan: PlanSettings = field(default_factory=PlanSettings)
    acquisition: AcquisitionSettings = field(default_factory=AcquisitionSettings)
    design: DesignSettings = field(default_factory=DesignSettings)
    calibration: CalibrationSettings = field(default_factory=CalibrationSettings)
    warnings: tuple = ()  # deprecations met while reading, one line each
    overrides: tuple = ()  # command-line overrides applied, e.g. "--rate 1000"
    path: Path | None = None  # the file read (None: a shipped one), an input no output may overwrite

    @property
    def hexapod(self):
        """The :class:`~tracker.hexapod.platform.Hexapod` this configuration describes."""
        return Hexapod(self.geometry, self.attitude.convention, self.budget, self.actuator.tolerance_m, self.limits,
                       self.calibration)

    def overridden(self, option, **changes):
        """Return a copy with settings objects replaced (``station=...``), noting the command-line ``option``."""
        return replace(self, overrides=self.overrides + (option,), **changes)

    def described_source(self):
        """``default.toml (shipped)`` or ``site.toml with --rate 1000``."""
        return self.source + (f" with {' '.join(self.overrides)}" if self.overrides else "")

    def to_toml(self):
        """Return the configuration actually in use as TOML (defaults written out, overrides applied)."""
        lines = [f"# tracker configuration as used: {self.described_source()}"]
        for table, members in TABLES.items():
            values = {}
            for attribute in members:
                values.update(to_table(getattr(self, attribute)))
            nested = {k: v for k, v in values.items() if isinstance(v, dict)}
            lines += ["", f"[{table}]"] + [f"{k} = {_toml_value(v)}" for k, v in values.items() if k not in nested]
            for name, sub in nested.items():
                lines += ["", f"[{table}.{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in sub.items()]
        return "\n".join(lines) + "\n"


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


class _Errors:
    """Collects errors with their line, to report them all at once in file order."""

    def __init__(self, source, text):
        self.source, self.text = source, text
        self.found = []  # (line or 0, message)
        self.warnings = []
        self.inherited = set()  # (table path, key) taken from the shipped default, not written in the file

    def add(self, path, key, message, warning=False):
        line = _line_of(self.text, path, key)
        where = f"{self.source}:{line}" if line else self.source
        name = shown(".".join(path + ((key,) if key else ())), 120)  # a key may hold anything TOML can quote
        if (path, key) in self.inherited:  # a rule between a key of the file and one it left to the default
            message += " (the shipped default's value: this file does not set it)"
        (self.warnings if warning else self.found).append((line or 0, f"{where}: {name}: {message}"))

    def raise_if_any(self):
        if self.found:
            raise ConfigError("\n".join(m for _, m in sorted(self.found, key=lambda item: item[0])))


def _line_of(text, path, key):
    """Return the 1-based line of ``key`` inside table ``path`` of the TOML text (the table's header line
    when ``key`` is None or not written there), or None."""
    lines = text.splitlines()
    start = 0
    if path:
        header = re.compile(r"^\s*\[\s*" + r"\s*\.\s*".join(re.escape(p) for p in path) + r"\s*\]\s*(#.*)?$")
        for number, line in enumerate(lines):
            if header.match(line):
                start = number + 1
                break
        else:
            return None
    if key is None:
        return start or None
    pattern = re.compile(r"^\s*" + re.escape(key) + r"\s*=")
    for number in range(start, len(lines)):
        if number > start and re.match(r"^\s*\[", lines[number]):
            break
        if pattern.match(lines[number]):
            return number + 1
    sub_header = re.compile(r"^\s*\[\s*" + r"\s*\.\s*".join(re.escape(p) for p in path + (key,)) + r"\s*\]")
    for number, line in enumerate(lines):
        if sub_header.match(line):
            return number + 1
    return start or None


def _suggest(name, known):
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def _convert(spec, raw, base_dir):
    """Return the field value of TOML ``raw`` for ``spec`` (SI units), or raise ValueError with the rule."""
    kind = spec.kind
    if spec.shape is not None:
        return _convert_shaped(spec, raw)
    if isinstance(kind, type) and issubclass(kind, enum.Enum):
        choices = [m.value for m in kind]
        if not isinstance(raw, str) or raw not in choices:
            raise ValueError(f"must be one of {', '.join(choices)}, got {shown(raw, quote=True)}"
                             + (_suggest(raw, choices) if isinstance(raw, str) else ""))
        return kind(raw)
    if kind is bool:
        if not isinstance(raw, bool):
            raise ValueError(f"must be true or false, got {shown(raw, quote=True)}")
        return raw
    if kind is str or kind is Path:
        if not isinstance(raw, str):
            raise ValueError(f"must be a string, got {shown(raw, quote=True)}")
        if raw.strip() == "" and spec.optional:
            return None
        if kind is str:
            return raw
        path = Path(raw).expanduser()
        path = path if path.is_absolute() else base_dir / path
        if not path.is_file():
            raise ValueError(f"no such file: {shown(str(path), 240)}")
        return path
    items = raw if spec.count is not None else [raw]
    if spec.count is not None and (not isinstance(raw, list) or len(raw) != spec.count):
        raise ValueError(f"must be a list of {spec.count} numbers, got {shown(raw, quote=True)}")
    for v in items:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"must be a number, got {shown(v, quote=True)}")
        if not math.isfinite(v):
            raise ValueError(f"must be finite, got {v}")
        if not spec.in_range(v):
            what = "every element must be" if spec.count is not None else "must be"
            raise ValueError(f"{what} {spec.describe_range()}, got {shown(raw, quote=True)}" if spec.count is not None
                             else f"{what} {spec.describe_range()}, got {v:g}")
    values = tuple(spec.to_field(float(v)) for v in items)
    return values if spec.count is not None else values[0]


def _convert_shaped(spec, raw):
    """Nested lists of ``spec.shape`` (numbers in the key's unit, or strings) -> nested tuples in field units."""
    leaves = flatten_shaped(raw, spec.shape, (list,))
    if leaves is None:
        raise ValueError(f"must be {describe_shape(spec.shape)}, got {raw!r}")
    for v in leaves:
        if spec.kind is str:
            if not isinstance(v, str):
                raise ValueError(f"every element must be a string, got {v!r}")
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"every element must be a number, got {v!r}")
        if not spec.in_range(v):
            raise ValueError(f"every element must be {spec.describe_range() or 'finite'}, got {v:g}")
    return map_shaped(lambda v: v if spec.kind is str else spec.to_field(float(v)), raw)


def _read_class(cls, table, path, used, errors, base_dir):
    """Return an instance of settings class ``cls`` from the TOML ``table`` (None when it has errors)."""
    kwargs = {}
    ok = True
    for name, spec in specs(cls).items():
        keys = [spec.key] + list(spec.deprecated)
        present = [k for k in keys if k in table]
        if not present:
            if default_of(cls, name) is REQUIRED:
                errors.add(path, spec.key, "missing (required)")
                ok = False
            continue
        if len(present) > 1:
            errors.add(path, present[1], f"give either {spec.key} or its old name {present[1]}, not both")
            ok = False
            continue
        key = present[0]
        used.add(key)
        if key != spec.key:
            errors.add(path, key, f"is now called {spec.key} (the old name is still read; rename it)", warning=True)
        raw = table[key]
        if hasattr(spec.kind, "__dataclass_fields__"):
            if not isinstance(raw, dict):
                errors.add(path, key, "must be a table")
                ok = False
                continue
            sub_used = set()
            value = _read_class(spec.kind, raw, path + (key,), sub_used, errors, base_dir)
            _unknown(raw, sub_used, specs(spec.kind), path + (key,), errors)
            if value is None:
                ok = False
            kwargs[name] = value
            continue
        try:
            kwargs[name] = _convert(spec, raw, base_dir)
        except ValueError as exc:
            errors.add(path, key, str(exc))
            ok = False
    if not ok:
        return None
    try:
        return cls(**kwargs)
    except SettingError as exc:
        errors.add(path, exc.key, exc.rule)
        return None


def _unknown(table, used, known_specs, path, errors):
    known = [s.key for s in known_specs.values()] + [d for s in known_specs.values() for d in s.deprecated]
    for key in table:
        if key not in used:
            errors.add(path, key, "unknown key" + _suggest(key, known))


def shipped_config_text(name="default"):
    """Return the text of a shipped configuration (:data:`SHIPPED_CONFIGS`; default: ``default.toml``)."""
    return shipped_file("config", f"{name}.toml").read_text(encoding="utf-8")


def _shipped_name(path):
    """The shipped configuration a ``--config`` value names (a bare name without folder or suffix), or None."""
    text = str(path)
    if "/" in text or "\\" in text or Path(text).suffix or text not in SHIPPED_CONFIGS:
        return None
    return text


def load_config(path=None):
    """Return the :class:`Config` of ``path`` layered on the shipped default (module docstring), or the shipped
    default when None. A bare shipped name (``"paper"``) is the shipped configuration of that name."""
    if path is None:
        return parse_config(shipped_config_text(), "default.toml (shipped)", Path.cwd(), layered=False)
    name = _shipped_name(path)
    if name is not None:
        config = parse_config(shipped_config_text(name), f"{name}.toml (shipped)", Path.cwd(),
                              layered=name != "default")
        if Path(name).exists():
            config = replace(config, warnings=config.warnings + (
                f"--config {name}: the shipped {name}.toml; ./{name} is a file too: write ./{name} to use it",))
        return config
    written, path = str(path), Path(path)
    if not path.exists() and "/" not in written and "\\" not in written and not path.suffix:
        raise ConfigError(f"--config {written}: no such file, and no shipped configuration of that name (shipped: "
                          f"{', '.join(SHIPPED_CONFIGS)}){_suggest(written, SHIPPED_CONFIGS)}")
    config = parse_config(read_text(written, ConfigError, "config"), written, path.resolve().parent)
    return replace(config, path=path)


_DEFAULT_DOCUMENT = []  # the shipped default, parsed once


def _default_document():
    if not _DEFAULT_DOCUMENT:
        _DEFAULT_DOCUMENT.append(tomllib.loads(shipped_config_text()))
    return _DEFAULT_DOCUMENT[0]


def _inherit(table, defaults, members, path, errors):
    """Add to ``table`` (the file's, its keys normalised) each key of the shipped default's ``defaults`` that it
    does not give, under its own name or an old one; sub-tables are layered the same way.

    A settings class with required keys (the station's location) is one object: a file that gives any of
    them describes its own, and nothing of the shipped one is taken (not its name, not the rest of its
    location: a missing height is an error, never the shipped station's)."""
    aliases, own = {}, set()
    for cls in members.values():
        names_of = {name: [spec.key] + list(spec.deprecated) for name, spec in specs(cls).items()}
        for names in names_of.values():
            aliases.update({n: names for n in names})
        if any(n in table for name, names in names_of.items() if default_of(cls, name) is REQUIRED for n in names):
            own.update(n for names in names_of.values() for n in names)
        for key, replaced in getattr(cls, "LAYER_REPLACES", {}).items():  # alternatives: the file's form wins
            if key in table:
                own.update(n for r in replaced for n in aliases.get(r, [r]))
    for key, value in defaults.items():
        if key in own:
            continue
        given = [n for n in aliases.get(key, [key]) if n in table]
        if not given:
            table[key] = value
            errors.inherited.add((path, key))
        elif isinstance(value, dict) and isinstance(table[given[0]], dict):
            sub = dict(table[given[0]])
            for sub_key, sub_value in value.items():
                if sub_key not in sub:
                    sub[sub_key] = sub_value
                    errors.inherited.add((path + (given[0],), sub_key))
            table[given[0]] = sub


def parse_config(text, source, base_dir, layered=True):
    """Return the :class:`Config` described by TOML ``text``; ``source`` names it in messages.

    ``layered``: every key the text does not give is the shipped default's (the module docstring); else the
    settings dataclasses' own defaults (the paper's). Raises :class:`ConfigError` with every error of the
    file, one per line, in file order.
    """
    from tracker.cli.tomldepth import check_nesting

    check_nesting(text, source)  # tomllib recurses into nested arrays: a 50,000-deep one is a RecursionError
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        match = re.search(r"line (\d+)", str(exc))
        where = f"{source}:{match.group(1)}" if match else source
        raise ConfigError(f"{where}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{source}: invalid TOML: nested too deeply for the parser") from None
    except ValueError as exc:  # not a TOMLDecodeError: an integer of more than 4300 digits (int's own limit)
        raise ConfigError(f"{source}: invalid TOML: {str(exc).split(';')[0]}") from None
    errors = _Errors(source, text)
    base_dir = Path(base_dir)
    tables = {}
    for name, value in document.items():
        target = RENAMED_TABLES.get(name, name)
        if target not in TABLES:
            errors.add((), name, ("unknown table" if isinstance(value, dict) else "unknown key")
                       + _suggest(name, list(TABLES) + list(RENAMED_TABLES)))
            continue
        if not isinstance(value, dict):
            errors.add((), name, "must be a table")
            continue
        if target != name:
            errors.add((name,), None, f"the table [{name}] is now called [{target}] (still read; rename it)",
                       warning=True)
            if target in document:
                errors.add((name,), None, f"give either [{name}] or [{target}], not both")
                continue
        tables[target] = (name, value)
    values = {}
    for target, members in TABLES.items():
        written, table = tables.get(target, (target, {}))
        table = dict(table)
        for (old_table, key), new_table in MOVED_KEYS.items():  # keys that moved here from another table
            if new_table == target and old_table in tables and key in tables[old_table][1]:
                old_written = tables[old_table][0]
                if key in table:
                    errors.add((old_written,), key, f"given in [{target}] too: keep one")
                else:
                    errors.add((old_written,), key, f"belongs in [{target}] now (still read; move it)", warning=True)
                    table[key] = tables[old_table][1][key]
        if layered:  # the shipped default names no file, so its values need no base folder of their own
            _inherit(table, _default_document().get(target, {}), members, (written,), errors)
        used = {key for (old_table, key) in MOVED_KEYS if old_table == target}
        known = {}
        for attribute, cls in members.items():
            values[attribute] = _read_class(cls, table, (written,), used, errors, base_dir)
            known.update({f"{cls.__name__}.{name}": spec for name, spec in specs(cls).items()})
        _unknown(table, used, known, (written,), errors)
    errors.raise_if_any()
    return Config(source=source, text=text, warnings=tuple(m for _, m in sorted(errors.warnings)), **values)
