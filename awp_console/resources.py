"""The one place that finds the project's data files (machines, DBC, scenes, calibration).

In the repository they live in the top-level ``assets/`` folder; the wheel ships that same folder
as package data ``awp_console/_assets`` (``pyproject.toml``'s package-dir mapping), found here with
:mod:`importlib.resources`. Every look-up of an asset goes through :func:`asset_path`, so the
command works from any folder, installed or from a checkout.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.resources
from pathlib import Path

_INSTALLED = "_assets"  # package-data folder inside the installed ``awp_console`` package
_SOURCE = Path(__file__).resolve().parents[1] / "assets"  # the repository's top-level folder
_files = contextlib.ExitStack()
atexit.register(_files.close)


def assets_dir() -> Path:
    """The folder holding ``machines/``, ``can/`` and ``scenes/`` (installed or source tree)."""
    shipped = importlib.resources.files("awp_console") / _INSTALLED
    if shipped.is_dir():
        if isinstance(shipped, Path):
            return shipped
        return Path(_files.enter_context(importlib.resources.as_file(shipped)))  # e.g. a zipped install
    return _SOURCE


def asset_path(*parts: str) -> Path:
    """Path of one asset, e.g. ``asset_path("machines", "awp24.yaml")`` (need not exist)."""
    return assets_dir().joinpath(*parts)


ASSETS_DIR = assets_dir()
MACHINES_DIR = ASSETS_DIR / "machines"
SCENES_DIR = ASSETS_DIR / "scenes"
DBC_PATH = ASSETS_DIR / "can" / "awp.dbc"
