"""What README.md says about the code stays true: the module table, the commands, the channels."""

from pathlib import Path
import re

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
PACKAGE = Path(__file__).resolve().parents[1] / "tracker"


def _section(title):
    start = README.index(title)
    end = README.find("\n## ", start + 1)
    return README[start:end if end > 0 else None]


def test_every_module_of_the_pipeline_table_exists_and_every_module_is_in_it():
    table = _section("## The pipeline")
    family = ""
    named = set()
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or cells[0] in ("family", "---"):
            continue
        family = cells[0].strip("`") or family
        for name in re.findall(r"`([a-z_]+(?:\.py|/))`", cells[1]):
            folder = PACKAGE if family == "leaves" else PACKAGE / family.strip("/")
            assert (folder / name).exists(), f"{family}{name}"
            named.add((folder / name).resolve())
    for path in PACKAGE.rglob("*.py"):
        if path.name == "__init__.py" or any(folder.resolve() in named for folder in path.parents):
            continue  # a module of a package the table names (`oem/`, `earth/`, `design/`)
        if path.parent.name == "cli" and path.name not in ("main.py", "common.py", "config.py", "plots.py"):
            continue  # one module per command: the table says so
        if path.name == "__main__.py":
            continue
        if path.parent.resolve() in named:
            continue  # a package the table names (e.g. `protocol/`) stands for its modules
        assert path.resolve() in named, f"{path.relative_to(PACKAGE)} is not in the README's pipeline table"


def test_every_documented_command_exists():
    from tracker.cli.main import build_parser

    verbs = set(build_parser()._subparsers._group_actions[0].choices)
    documented = set(re.findall(r"^### `tracker ([a-z-]+)", README, flags=re.M))
    assert documented <= verbs
    assert verbs <= documented | {"tle"} | {v for v in verbs if f"tracker {v}" in README}


def test_every_channel_of_the_recording_is_in_the_channel_table():
    table = _section("## The MCAP file")
    topics = set(re.findall(r"^\| `(/[a-z/_]+)`", table, flags=re.M))
    from tracker.record.channels import __doc__ as channels_doc

    recorded = set(re.findall(r"^(/[a-z/_]+)\s", channels_doc, flags=re.M))
    assert recorded and recorded <= topics


def test_every_package_is_in_the_installed_list():
    """A package missing from pyproject.toml's list installs without its modules (pip install ., not -e)."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    listed = set(tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text(encoding="utf-8"))
                 ["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(PACKAGE.parent).parts) for p in PACKAGE.rglob("__init__.py")}
    assert found <= listed, sorted(found - listed)
