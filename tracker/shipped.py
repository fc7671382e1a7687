"""Files shipped with the package: ``config/`` and ``data/`` of the repository.

Installed, they are the packages ``tracker.shipped_config`` and ``tracker.shipped_data`` (see
pyproject.toml); run from a source checkout (``python -m pytest`` puts the checkout first on the path),
they are the repository's own folders.
"""

from importlib import resources
from pathlib import Path

_PACKAGES = {"config": "tracker.shipped_config", "data": "tracker.shipped_data"}


def shipped_file(folder, name):
    """Return a traversable (``read_text``, ``read_bytes``) for ``name`` in the shipped ``folder``."""
    try:
        return resources.files(_PACKAGES[folder]).joinpath(name)
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent / folder / name
