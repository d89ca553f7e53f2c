"""Lazy look-up of pluggable modules by name (commands, experiments, benchmarks, link backends)."""

from __future__ import annotations

import importlib
from types import ModuleType


def import_if_present(name: str) -> ModuleType | None:
    """Import module ``name``; None if that module itself does not exist (an error inside it,
    or a missing dependency of it, still raises)."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name == name:
            return None
        raise
