"""Human names for the console's dropdowns, and the internal values the server maps them to.

The page shows the label ("Open loop (joints)", "TV-ZV shaper ..."); the controller and the
console keep the internal values (``open_loop``, ``tvzv``). :func:`internal` takes either (the
console itself and the tests may set a dropdown by its internal value).
"""

from __future__ import annotations

from awp_console.errors import InputError

MODE_LABELS = {"open_loop": "Open loop (each joint)", "cartesian": "Cartesian (tip x/y/z/phi)"}
SHAPER_LABELS = {
    "none": "No shaper",
    "zv": "ZV shaper (fixed)",
    "tvzv": "TV-ZV shaper (follows boom length)",
    "zvd": "ZVD shaper",
    "ei": "EI shaper",
}
SCENARIO_LABELS = {"free": "Free operation", "edge": "Building edge", "vibration": "Vibration test"}
#: scenarios started by their own button, not from the dropdown (the mode tracker's "Calibrate")
BUTTON_SCENARIO_LABELS = {"calibrate": "Mode calibration"}


def labels(table: dict[str, str], keys) -> tuple[str, ...]:
    """The dropdown options for ``keys`` (internal values, in order)."""
    return tuple(table.get(k, k) for k in keys)


def label(table: dict[str, str], key: str) -> str:
    return table.get(key, key)


def internal(table: dict[str, str], value: str, what: str = "choice") -> str:
    """The internal value of a dropdown value (its label or the internal value itself)."""
    if value in table:
        return value
    for k, lab in table.items():
        if lab == value:
            return k
    raise InputError(f"{what}: {str(value)[:60]!r} is not one of {', '.join(table.values())}")
