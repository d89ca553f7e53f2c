"""What the scene's drawing needs of the machine, and the drawn tip deflection, as plain floats
(no viser). The frame's parts themselves come from one compiled call
(:mod:`awp_console.console.scene_kernel`), held to the numpy geometry of
:mod:`awp_console.console.geometry` by ``tests/test_console_scene.py``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

Vec = tuple[float, float, float]
Quat = tuple[float, float, float, float]


class BoomShape(NamedTuple):
    """What the drawing needs of the machine (m, rad)."""

    L01_m: float
    lengths_m: tuple[float, ...]
    l3_min_m: float
    mount: tuple[float, float, float, float]  # L_AO1, L_BO1, angle O0O1A, angle BO1O3
    closed_m: float  # the lift cylinder's closed length


def bending_only(d: Vec, theta1: float, theta2: float) -> Vec:
    """A tip deflection without its part along the boom (the boom does not stretch)."""
    e = theta2 + math.pi / 2
    ce = math.cos(e)
    ax, ay, az = ce * math.cos(theta1), ce * math.sin(theta1), math.sin(e)
    k = d[0] * ax + d[1] * ay + d[2] * az
    return (d[0] - k * ax, d[1] - k * ay, d[2] - k * az)
