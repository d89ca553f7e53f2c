"""The twin's moving parts for one display frame, as tuples of plain floats (no viser).

The same shapes as :mod:`awp_console.console.geometry` (``boom_pose``, ``boom_instances``,
``lift_pins``; the numpy reference, tested against this module) computed with ``math`` on
floats: a frame is a few hundred float operations, which many small numpy calls made cost
milliseconds of the display thread per frame (issue 15); the boom's segments, most of them,
by a compiled kernel (:mod:`.boom_kernel`).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from awp_console.console import boom_kernel
from awp_console.console.boom_kernel import quat_from_frame
from awp_console.console.geometry import SECTION_LOOK, SEGMENTS_PER_SECTION, section_spans

Vec = tuple[float, float, float]
Quat = tuple[float, float, float, float]


class Part(NamedTuple):
    """A unit-x box stretched between two points: its centre, orientation and length (m)."""

    position: Vec
    wxyz: Quat
    length_m: float


class BoomShape(NamedTuple):
    """What the drawing needs of the machine (m, rad)."""

    L01_m: float
    lengths_m: tuple[float, ...]
    l3_min_m: float
    mount: tuple[float, float, float, float]  # L_AO1, L_BO1, angle O0O1A, angle BO1O3
    closed_m: float  # the lift cylinder's closed length


class FramePose(NamedTuple):
    turntable_wxyz: Quat
    boom_positions: tuple[float, ...]  # flat (n * 3)
    boom_wxyzs: tuple[float, ...]  # flat (n * 4)
    boom_scales: tuple[float, ...]  # flat (n * 3)
    lift_pin_a: Vec  # the lift cylinder's frame: at pin A, x towards pin B, y horizontal
    lift_wxyz: Quat
    lift_ab_m: float  # |AB|
    barrel_m: float  # the barrel's length (from A)
    basket_position: Vec
    basket_wxyz: Quat


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def wxyz_z(angle: float) -> Quat:
    """Rotation by ``angle`` (rad) about z."""
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


def segment(a: Vec, b: Vec) -> Part:
    """A unit-x box from ``a`` to ``b`` (y horizontal unless the segment is near vertical)."""
    d = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    x = (d[0] / n, d[1] / n, d[2] / n)
    ref = (0.0, 0.0, 1.0) if abs(x[2]) < 0.9 else (1.0, 0.0, 0.0)
    y = cross(ref, x)
    ny = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    y = (y[0] / ny, y[1] / ny, y[2] / ny)
    centre = (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2]))
    return Part(centre, quat_from_frame(x, y, cross(x, y)), n)


def lift_pins(shape: BoomShape, theta1: float, theta2: float) -> tuple[Vec, Vec]:
    """Pins A (turntable) and B (boom) in O0, as geometry.lift_pins."""
    L_AO1, L_BO1, angle_O0O1A, angle_BO1O3 = shape.mount
    c1, s1 = math.cos(theta1), math.sin(theta1)
    alpha = math.pi + angle_O0O1A
    beta = theta2 + math.pi / 2 + angle_BO1O3
    ra, za = L_AO1 * math.cos(alpha), L_AO1 * math.sin(alpha)
    rb, zb = L_BO1 * math.cos(beta), L_BO1 * math.sin(beta)
    L = shape.L01_m
    return ((L + ra) * c1, (L + ra) * s1, za), ((L + rb) * c1, (L + rb) * s1, zb)


_LOOKS = np.array(SECTION_LOOK, dtype=float)


@functools.lru_cache(maxsize=1)
def _segments():
    """The compiled :func:`boom_kernel.boom_segments`' entry point for frame_pose's argument
    types (no per-call dispatch), or the plain function."""
    from awp_console.jit import entry_point

    out, spans = np.zeros(boom_kernel.PER_SEGMENT), np.zeros((1, 2))
    return entry_point(boom_kernel.segments(), out, spans, _LOOKS, 1, *[0.0] * 12)


def frame_pose(shape: BoomShape, theta1: float, theta2: float, l3: float, theta5: float, d: Vec) -> FramePose:
    """The moving parts for joints (rad, rad, m, rad) and the drawn tip deflection ``d`` (O0, m)."""
    e = theta2 + math.pi / 2
    c1, s1, ce, se = math.cos(theta1), math.sin(theta1), math.cos(e), math.sin(e)
    px, py = shape.L01_m * c1, shape.L01_m * s1
    ax, ay, az = ce * c1, ce * s1, se
    dx, dy, dz = d
    nx, ny, nz = cross((ax, ay, az), (-s1, c1, 0.0))
    spans = np.array(section_spans(shape.lengths_m, shape.l3_min_m, l3), dtype=float)
    m = len(spans) * SEGMENTS_PER_SECTION
    out = np.empty(m * boom_kernel.PER_SEGMENT)
    _segments()(out, spans, _LOOKS, SEGMENTS_PER_SECTION, px, py, ax, ay, az, nx, ny, nz, l3, dx, dy, dz)
    a_pin, b_pin = lift_pins(shape, theta1, theta2)
    ab = (b_pin[0] - a_pin[0], b_pin[1] - a_pin[1], b_pin[2] - a_pin[2])
    lab = math.sqrt(ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2])
    tip = (px + l3 * ax + dx, py + l3 * ay + dy, l3 * az + dz)
    return FramePose(
        turntable_wxyz=wxyz_z(theta1),
        boom_positions=tuple(out[: 3 * m].tolist()),
        boom_wxyzs=tuple(out[3 * m : 7 * m].tolist()),
        boom_scales=tuple(out[7 * m :].tolist()),
        lift_pin_a=a_pin,
        lift_wxyz=segment(a_pin, b_pin).wxyz,
        lift_ab_m=lab,
        barrel_m=min(lab, shape.closed_m * 0.95),
        basket_position=tip,
        basket_wxyz=wxyz_z(theta1 + theta5),  # level: theta4 = -theta2 keeps the floor horizontal
    )


def bending_only(d: Vec, theta1: float, theta2: float) -> Vec:
    """A tip deflection without its part along the boom (the boom does not stretch)."""
    e = theta2 + math.pi / 2
    ce = math.cos(e)
    ax, ay, az = ce * math.cos(theta1), ce * math.sin(theta1), math.sin(e)
    k = d[0] * ax + d[1] * ay + d[2] * az
    return (d[0] - k * ax, d[1] - k * ay, d[2] - k * az)
