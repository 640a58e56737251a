"""Where the package's data files (MJCF models, bundled scenarios) live, installed or in a source checkout.

A wheel carries ``models/`` and ``scenarios/`` inside the package as ``harness/_data/...`` (see pyproject.toml);
an editable install or a plain checkout reads them from the repository's top-level folders.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    installed = _PACKAGE / "_data" / name
    if installed.is_dir():
        return installed
    return _PACKAGE.parent / name


def models_dir() -> Path:
    """The folder holding ``cybership2.xml`` and ``cybership_fleet.xml``."""
    return _data_dir("models")


def scenarios_dir() -> Path:
    """The folder holding the bundled scenario files (``*.toml``)."""
    return _data_dir("scenarios")


def bundled_scenarios() -> dict[str, Path]:
    """Bundled scenarios by name (file stem), sorted."""
    return {p.stem: p for p in sorted(scenarios_dir().glob("*.toml"))}
