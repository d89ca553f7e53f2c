"""Camera views of the AWP page as pure functions: the presets and the basket-eye view (what the
operator standing in the platform sees). Positions in the scene frame O0 (z up), metres."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

VIEWS = ("reset", "side", "top", "basket")
VIEW_LABELS = {
    "reset": "reset view (overview)",
    "side": "side view (depth to the wall)",
    "top": "top view",
    "basket": "basket eye (operator's view)",
}
#: the view a browser starts with (and "reset" returns to)
HOME = ((-9.0, -17.0, 9.0), (7.0, 0.0, 3.0))
#: the operator's eye in the basket frame (tip at the origin, x forward): standing on the floor
#: (1.0 m below the tip) 1.6 m tall, a step behind the front rail
EYE_IN_BASKET_M = (0.35, 0.0, 0.6)
LOOK_AHEAD_M = 10.0
LOOK_DOWN = 0.2  # the view pitches down this much per metre ahead (the rail and the work below)


@dataclass(frozen=True)
class View:
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]


def basket_eye(tip: np.ndarray, heading_rad: float) -> View:
    """The operator's view from the basket whose frame is at ``tip`` facing ``heading_rad``
    (theta1 + theta5; the floor is kept level)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    ex, ey, ez = EYE_IN_BASKET_M
    eye = np.asarray(tip, dtype=float) + np.array([c * ex - s * ey, s * ex + c * ey, ez])
    ahead = eye + LOOK_AHEAD_M * np.array([c, s, -LOOK_DOWN])
    return View(tuple(float(v) for v in eye), tuple(float(v) for v in ahead))


def preset(name: str, tip: np.ndarray | None = None, heading_rad: float = 0.0) -> View:
    """A fixed view by name; "basket" needs the tip and heading."""
    if name == "basket":
        if tip is None:
            return View(*HOME)
        return basket_eye(tip, heading_rad)
    if name == "side":  # across the reach: the gap between basket and wall reads as a distance
        return View((8.0, -26.0, 4.0), (8.0, 0.0, 4.0))
    if name == "top":
        return View((8.0, -0.5, 38.0), (8.0, 0.0, 0.0))
    return View(*HOME)


def apply(client, view: View) -> None:
    """Move one browser's camera (its up is +z)."""
    cam = client.camera
    cam.up_direction = (0.0, 0.0, 1.0)
    cam.position = view.position
    cam.look_at = view.look_at
