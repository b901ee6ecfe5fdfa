"""Where the robots/ and lessons/ folders are, in a checkout and in an installed wheel."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parent.parent


def _data_dir(package: str, folder: str) -> Path:
    # In a source checkout (and an editable install) the folders sit beside lab/;
    # a wheel maps them into the package as lab._robots and lab._lessons.
    local = _CHECKOUT / folder
    if (local / _MARKER[folder]).is_file():
        return local
    return Path(str(resources.files(package)))


_MARKER = {"robots": "registry.toml", "lessons": "01_pd_horizontal.toml"}


def robots_dir() -> Path:
    """The folder holding the lab's URDFs and registry.toml."""
    return _data_dir("lab._robots", "robots")


def lessons_dir() -> Path:
    """The folder holding the lesson presets shipped with the lab."""
    return _data_dir("lab._lessons", "lessons")
