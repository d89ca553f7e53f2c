"""Checks on every value a browser sends, before viser or the console uses it.

Pure functions on decoded viser messages and GUI handles: a reason string when the message must
be refused, None when it may pass. :mod:`awp_console.console.web` calls them on each incoming
message (before viser applies it to a handle) and turns a refusal into a log line with the client
id and the element name, and one line shown to that client.

Rules: a GUI update may only set ``value``; a dropdown/button-group value must be one of its
options; a slider/number a finite number inside [min, max]; a checkbox or button a bool; a text
at most :data:`MAX_TEXT_CHARS` characters; vectors/colours the right length of finite numbers.
Any other message: every number finite, every string at most :data:`MAX_TEXT_CHARS`, nesting
at most :data:`MAX_DEPTH`.
"""

from __future__ import annotations

import math

MAX_TEXT_CHARS = 1024
MAX_DEPTH = 6
MAX_ITEMS = 64


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def element_name(handle) -> str:
    """The label a person sees (fallback: the handle's class)."""
    label = getattr(handle, "label", None)
    return str(label) if label else type(handle).__name__


def check_values(obj: object, depth: int = 0) -> str | None:
    """Finite numbers, bounded strings and containers, anywhere in a decoded message."""
    if depth > MAX_DEPTH:
        return "message nested too deep"
    if obj is None or isinstance(obj, bool):
        return None
    if isinstance(obj, (int, float)):
        return None if math.isfinite(obj) else f"number {_short(obj)} is not finite"
    if isinstance(obj, str):
        return None if len(obj) <= MAX_TEXT_CHARS else f"text of {len(obj)} characters (at most {MAX_TEXT_CHARS})"
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return None if len(obj) <= 65536 else f"binary field of {len(obj)} bytes"
    if isinstance(obj, (list, tuple)):
        if len(obj) > MAX_ITEMS:
            return f"list of {len(obj)} items"
        for v in obj:
            r = check_values(v, depth + 1)
            if r:
                return r
        return None
    if isinstance(obj, dict):
        if len(obj) > MAX_ITEMS:
            return f"map of {len(obj)} entries"
        for k, v in obj.items():
            r = check_values(k, depth + 1) or check_values(v, depth + 1)
            if r:
                return r
        return None
    if hasattr(obj, "__dataclass_fields__"):
        for name in obj.__dataclass_fields__:
            r = check_values(getattr(obj, name, None), depth + 1)
            if r:
                return f"{name}: {r}"
        return None
    return f"value of type {type(obj).__name__}"


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_gui_value(handle, value: object) -> str | None:
    """Why ``value`` may not be assigned to ``handle`` (None: it may)."""
    from viser import _gui_handles as gh

    if isinstance(handle, (gh.GuiDropdownHandle, gh.GuiButtonGroupHandle)):
        options = tuple(handle.options)
        if not isinstance(value, str) or value not in options:
            return f"{_short(value)} is not one of {', '.join(map(str, options))}"
        return None
    if isinstance(handle, (gh.GuiButtonHandle, gh.GuiCheckboxHandle)):
        return None if isinstance(value, bool) else f"{_short(value)} is not true/false"
    if isinstance(handle, (gh.GuiSliderHandle, gh.GuiNumberHandle)):
        if not _is_number(value):
            return f"{_short(value)} is not a finite number"
        lo, hi = handle.min, handle.max
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            return f"{_short(value)} is outside {lo}..{hi}"
        return None
    if isinstance(handle, gh.GuiTextHandle):
        if not isinstance(value, str):
            return f"{_short(value)} is not text"
        return None if len(value) <= MAX_TEXT_CHARS else f"text of {len(value)} characters (at most {MAX_TEXT_CHARS})"
    current = handle.value
    if isinstance(current, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(current):
            return f"{_short(value)} is not {len(current)} values"
        if not all(_is_number(v) for v in value):
            return f"{_short(value)} has a value that is not a finite number"
        return None
    return f"a {type(handle).__name__} takes no input from a browser"


def check_gui_update(handle, updates: object) -> str | None:
    """A GuiUpdateMessage's ``updates`` for ``handle`` (None: no such input: viser ignores it)."""
    if handle is None:
        return None
    if not isinstance(updates, dict) or not updates:
        return "empty or malformed update"
    for prop, value in updates.items():
        if prop != "value":
            return f"property {_short(prop)} may not be set by a browser"
        reason = check_gui_value(handle, value)
        if reason:
            return reason
    return None
