"""Where the robots/ and lessons/ folders are, in a checkout and in an installed wheel."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_MARKER = {"robots": "registry.toml", "lessons": "01_pd_horizontal.toml"}


def _data_dir(folder: str) -> Path:
    # A source checkout (and an editable install) has the folders beside lab/; the wheel
    # maps them into the package as lab/_robots and lab/_lessons (see pyproject.toml).
    for candidate in (_PACKAGE.parent / folder, _PACKAGE / f"_{folder}"):
        if (candidate / _MARKER[folder]).is_file():
            return candidate
    raise FileNotFoundError(f"the lab's {folder}/ folder is missing from {_PACKAGE} (a broken install)")


def robots_dir() -> Path:
    """The folder holding the lab's URDFs and registry.toml."""
    return _data_dir("robots")


def lessons_dir() -> Path:
    """The folder holding the lesson presets shipped with the lab."""
    return _data_dir("lessons")
