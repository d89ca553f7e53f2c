"""viser 1.1.1's scene-node and GUI setters without their per-call numpy and typing overhead.

``handle.position = v`` runs ``np.allclose`` on a 3-vector and ``handle.scale = v`` resolves
numpy generic aliases on every call: about half of a display frame's cost went there (issue 15).
A plot's ``data`` and a markdown's ``content`` pay the same aliases for every array and every
text: a uPlot's assignment (four 300-point series) took 106 us, :func:`set_plot_data` 15; a
markdown's 28 us, :func:`set_markdown` 14 (warm, this VM). Each browser has its own copy of
every plot, so a classroom's ten pages pay it ten times.
The scene (:mod:`.scene`) has already decided to send each value, so these do the same thing
in plain floats: the handle holds the same state afterwards and the same message is queued
(the same skip test: viser's ``np.allclose`` defaults, the same cast, the same message class),
which ``tests/test_console_scene.py`` checks against viser's own setters. The viser version is
pinned by :mod:`.input_channel`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from viser import _gui_handles, _messages
from viser._scene_api import cast_vector

#: ``np.allclose``'s defaults: viser's pose setters skip a value within them of the one held
RTOL = 1e-5
ATOL = 1e-8


def allclose(new: tuple[float, ...], held: list[float]) -> bool:
    """``np.allclose(new, held)`` for short float vectors (no NaN is ever close)."""
    return all(a == b or abs(a - b) <= ATOL + RTOL * abs(b) for a, b in zip(new, held))


def set_position(handle, value) -> bool:
    """``handle.position = value``; True if a message was queued."""
    return _set_pose(handle, handle._impl.position, value, 3, _messages.SetPositionMessage)


def set_wxyz(handle, value) -> bool:
    """``handle.wxyz = value`` (a unit quaternion); True if a message was queued."""
    return _set_pose(handle, handle._impl.wxyz, value, 4, _messages.SetOrientationMessage)


def _set_pose(handle, held: np.ndarray, value, length: int, message) -> bool:
    v = cast_vector(value, length)
    if allclose(v, held.tolist()):
        return False
    held[:] = v
    handle._impl.api._queue_scene_message(message(handle._impl.name, v))
    return True


def set_prop(handle, name: str, value: Any) -> bool:
    """``handle.<name> = value`` for a plain (hashable, non-array) prop such as a box's
    ``scale`` tuple; True if a message was queued."""
    _check_live(handle, name)
    if getattr(handle._impl.props, name) == value:
        return False
    setattr(handle._impl.props, name, value)
    handle._queue_update(name, value)
    handle._on_prop_assigned(name)
    return True


def set_array(handle, name: str, value: np.ndarray) -> bool:
    """``handle.<name> = value`` for a float32 array prop (the batched boom's positions,
    orientations, scales); ``value`` must be a fresh array the caller does not keep."""
    _check_live(handle, name)
    held = getattr(handle._impl.props, name)
    if held is None:  # not set yet: viser's own path
        setattr(handle, name, value)
        return True
    value = value.astype(held.dtype, copy=False)
    if value.shape == held.shape:
        if np.array_equal(held, value):
            return False
        held[:] = value
    else:
        setattr(handle._impl.props, name, value.copy())
    handle._queue_update(name, value)
    handle._on_prop_assigned(name)
    return True


def set_plot_data(handle, data: tuple) -> None:
    """``handle.data = data`` for a uPlot: a tuple of 1-D arrays, each cast to float64 as
    viser's hint ``Tuple[NDArray[float64], ...]`` casts it (a copy); anything else through
    viser's own setter."""
    if not isinstance(data, tuple):
        handle.data = data
        return
    _check_live(handle, "data")
    value = tuple(np.asarray(a).astype(np.float64) for a in data)
    handle._impl.props.data = value  # (viser never skips a tuple of arrays)
    handle._queue_update("data", value)
    handle._on_prop_assigned("data")


def set_markdown(handle, text: str) -> bool:
    """``handle.content = text`` for a markdown element (its images inlined as viser does);
    True if a message was queued (viser sends nothing for an unchanged text)."""
    _check_live(handle, "content")
    object.__setattr__(handle, "_content", text)
    # (looked up on viser's module at each call: the parser viser's own setter calls, patched or not)
    return set_prop(handle, "_markdown", _gui_handles._parse_markdown(text, handle._image_root))


def _check_live(handle, name: str) -> None:
    if handle._impl.removed:
        raise RuntimeError(f"Cannot assign to {name!r} on a removed {type(handle).__name__}.")
