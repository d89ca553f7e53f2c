"""The twin's moving parts for one display frame as one flat vector, and which of them moved
by more than the screen shows since they were last sent: one compiled call (issue 15).

:func:`frame_parts` computes the parts (the turntable, the boom's segments, the lift cylinder,
the basket, the payload box, the laser) into ``out``, part after part (:func:`parts`);
``tests/test_console_scene.py`` holds them to the numpy geometry of
:mod:`awp_console.console.geometry`. :func:`moved_parts` then tells each part whether it moved from
what the browsers were last sent: a position, a scale or a batch of them when its largest
coordinate change reaches the position threshold (as Python's ``max`` reads it, a NaN
included), an orientation when some quaternion of it turned by the angle threshold or more, a
NaN included. ``tests/test_console_scene.py`` holds the scene's messages, frame for frame, to
those rules written in Python. The scene ran in Python floats and those rules before: about
300 us of the display thread a frame at rest (one page), where this call takes 3 us warm and
20-30 us in the display's cold wake (display thread 3.3 -> 2.8 % of a core at rest).
The plain functions run as Python without numba (:mod:`awp_console.jit`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from awp_console.console.boom_kernel import PER_SEGMENT, boom_segments, quat_from_frame
from awp_console.console.geometry import SECTION_LOOK, SEGMENTS_PER_SECTION

POSITION, ANGLE = 0, 1  # how a part's change is measured (moved_parts)


class Part(NamedTuple):
    """One sent value: its key (``node.attribute``), floats in the flat vector, how it moves."""

    key: str
    size: int
    kind: int


def parts(segments: int) -> tuple[Part, ...]:
    """The layout of :func:`frame_parts`' output for a boom drawn as ``segments`` unit boxes,
    in the order the scene sends them."""
    m = segments
    return (
        Part("turntable.wxyz", 4, ANGLE),
        Part("boom.positions", 3 * m, POSITION),
        Part("boom.wxyzs", 4 * m, ANGLE),
        Part("boom.scales", 3 * m, POSITION),
        Part("lift.position", 3, POSITION),
        Part("lift.wxyz", 4, ANGLE),
        Part("barrel.position", 3, POSITION),
        Part("barrel.wxyz", 4, ANGLE),
        Part("barrel.scale", 3, POSITION),
        Part("rod.position", 3, POSITION),
        Part("rod.wxyz", 4, ANGLE),
        Part("rod.scale", 3, POSITION),
        Part("basket.position", 3, POSITION),
        Part("basket.wxyz", 4, ANGLE),
        Part("payload.scale", 3, POSITION),
        # the laser's (only while it hits the building: LASER_PARTS)
        Part("laser_dot.position", 3, POSITION),
        Part("laser_beam.position", 3, POSITION),
        Part("laser_beam.wxyz", 4, ANGLE),
        Part("laser_beam.scale", 3, POSITION),
    )


LASER_PARTS = 4  # the last parts: the laser's dot and beam


def segment_frame(a0, a1, a2, b0, b1, b2):
    """wxyz and length of a unit-x box from a to b, y horizontal unless it stands near vertical."""
    d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
    dn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    x0, x1, x2 = d0 / dn, d1 / dn, d2 / dn
    if abs(x2) < 0.9:
        r0, r1, r2 = 0.0, 0.0, 1.0
    else:
        r0, r1, r2 = 1.0, 0.0, 0.0
    y0, y1, y2 = r1 * x2 - r2 * x1, r2 * x0 - r0 * x2, r0 * x1 - r1 * x0
    yn = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / yn, y1 / yn, y2 / yn
    w, qx, qy, qz = quat_from_frame(
        (x0, x1, x2), (y0, y1, y2), (x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0)
    )
    return w, qx, qy, qz, dn


def frame_parts(
    out, spans, lengths, looks, n, shape, theta1, theta2, l3, theta5, dx, dy, dz, payload_share, laser_on, laser
):
    """Fill ``out`` (:func:`parts` of ``len(lengths) * n`` segments) for joints (rad, rad, m,
    rad), the drawn tip deflection (O0, m), the payload's share of the rated load and the laser
    ray ``laser`` (origin xyz, hit xyz, O0, m) if ``laser_on`` (its parts are left as they are
    while the laser hits nothing).
    ``shape``: L01, l3 retracted, L_AO1, L_BO1, angle O0O1A, angle BO1O3 (m, rad), the lift
    cylinder's closed length (m); ``spans`` (len(lengths), 2) is scratch space."""
    L01, l3_min, L_AO1, L_BO1, angle_O0O1A, angle_BO1O3, closed = (
        shape[0],
        shape[1],
        shape[2],
        shape[3],
        shape[4],
        shape[5],
        shape[6],
    )
    # the sections' spans (as geometry.section_spans)
    ns = lengths.shape[0]
    x = max(0.0, l3 - l3_min) / max(1, ns - 1)
    for k in range(ns):
        end = l3_min - 0.15 * (ns - 1 - k) + x * k
        spans[k, 0] = end - lengths[k]
        spans[k, 1] = end
    m = ns * n
    # the turntable: theta1 about z
    out[0], out[1], out[2], out[3] = math.cos(theta1 / 2), 0.0, 0.0, math.sin(theta1 / 2)
    # the boom: its axis, the bending plane's normal, its bent segments (geometry.boom_instances)
    e = theta2 + math.pi / 2
    c1, s1, ce, se = math.cos(theta1), math.sin(theta1), math.cos(e), math.sin(e)
    px, py = L01 * c1, L01 * s1
    ax, ay, az = ce * c1, ce * s1, se
    bx, by, bz = -s1, c1, 0.0
    nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    boom_segments(out[4 : 4 + m * PER_SEGMENT], spans, looks, n, px, py, ax, ay, az, nx, ny, nz, l3, dx, dy, dz)
    i = 4 + m * PER_SEGMENT
    # the lift cylinder's pins (as geometry.lift_pins)
    c1, s1 = math.cos(theta1), math.sin(theta1)
    alpha = math.pi + angle_O0O1A
    beta = theta2 + math.pi / 2 + angle_BO1O3
    ra, za = L_AO1 * math.cos(alpha), L_AO1 * math.sin(alpha)
    rb, zb = L_BO1 * math.cos(beta), L_BO1 * math.sin(beta)
    a0, a1, a2 = (L01 + ra) * c1, (L01 + ra) * s1, za
    b0, b1, b2 = (L01 + rb) * c1, (L01 + rb) * s1, zb
    out[i], out[i + 1], out[i + 2] = a0, a1, a2
    # its frame: x from A to B, y horizontal
    w, qx, qy, qz, _ = segment_frame(a0, a1, a2, b0, b1, b2)
    out[i + 3], out[i + 4], out[i + 5], out[i + 6] = w, qx, qy, qz
    # |AB|; the barrel (from A, at most 95 % of the closed length) and the rod (from 0.3 |AB| to B)
    ab0, ab1, ab2 = b0 - a0, b1 - a1, b2 - a2
    lab = math.sqrt(ab0 * ab0 + ab1 * ab1 + ab2 * ab2)
    barrel = min(lab, closed * 0.95)
    i += 7
    for length, centre in ((barrel, 0.5 * barrel), (0.7 * lab, 0.65 * lab)):
        out[i], out[i + 1], out[i + 2] = centre, 0.0, 0.0
        out[i + 3], out[i + 4], out[i + 5], out[i + 6] = 1.0, 0.0, 0.0, 0.0
        out[i + 7], out[i + 8], out[i + 9] = length, 1.0, 1.0
        i += 10
    # the basket: at the tip, level (theta4 = -theta2), turned by theta1 + theta5
    out[i], out[i + 1], out[i + 2] = px + l3 * ax + dx, py + l3 * ay + dy, l3 * az + dz
    t = theta1 + theta5
    out[i + 3], out[i + 4], out[i + 5], out[i + 6] = math.cos(t / 2), 0.0, 0.0, math.sin(t / 2)
    # the payload box's height: its share of the rated load, 0.05-2
    out[i + 7], out[i + 8], out[i + 9] = 1.0, 1.0, min(2.0, max(0.05, payload_share))
    i += 10
    if laser_on:
        o0, o1, o2, h0, h1, h2 = laser[0], laser[1], laser[2], laser[3], laser[4], laser[5]
        out[i], out[i + 1], out[i + 2] = h0, h1, h2
        w, qx, qy, qz, length = segment_frame(o0, o1, o2, h0, h1, h2)
        out[i + 3], out[i + 4], out[i + 5] = 0.5 * (o0 + h0), 0.5 * (o1 + h1), 0.5 * (o2 + h2)
        out[i + 6], out[i + 7], out[i + 8], out[i + 9] = w, qx, qy, qz
        out[i + 10], out[i + 11], out[i + 12] = length, 1.0, 1.0


def moved_parts(new, sent, once, starts, kinds, tol_m, cos_half, flags, tested):
    """Set ``flags[p]`` for each of the first ``tested`` parts ``p`` (from ``starts[p]`` to
    ``starts[p + 1]`` in ``new``) that moved from ``sent`` or was never sent (``once[p]``
    False), clear it for the others; returns how many are set."""
    count = 0
    for p in range(tested, kinds.shape[0]):
        flags[p] = False
    for p in range(tested):
        a, b = starts[p], starts[p + 1]
        moved = not once[p]
        if not moved and kinds[p] == POSITION:
            top = abs(new[a] - sent[a])  # as Python's max: a NaN first stays, a later one is passed
            for i in range(a + 1, b):
                d = abs(new[i] - sent[i])
                if d > top:
                    top = d
            moved = top >= tol_m
        elif not moved:
            for i in range(a, b, 4):
                dot = new[i] * sent[i] + new[i + 1] * sent[i + 1] + new[i + 2] * sent[i + 2] + new[i + 3] * sent[i + 3]
                if not abs(dot) > cos_half:  # (a NaN turned)
                    moved = True
                    break
        flags[p] = moved
        if moved:
            count += 1
    return count


def scene_step(
    out,
    sent,
    once,
    flags,
    starts,
    kinds,
    spans,
    lengths,
    looks,
    n,
    shape,
    tol_m,
    cos_half,
    t1,
    t2,
    l3,
    t5,
    dx,
    dy,
    dz,
    share,
    laser_on,
    laser,
):
    """:func:`frame_parts` into ``out``, then :func:`moved_parts` against ``sent`` (the laser's
    parts only while it hits): one call."""
    frame_parts(out, spans, lengths, looks, n, shape, t1, t2, l3, t5, dx, dy, dz, share, laser_on, laser)
    tested = kinds.shape[0] if laser_on else kinds.shape[0] - LASER_PARTS
    return moved_parts(out, sent, once, starts, kinds, tol_m, cos_half, flags, tested)


@functools.lru_cache(maxsize=1)
def kernels() -> dict[str, Callable[..., Any]]:
    """:func:`frame_parts`, :func:`moved_parts` and :func:`scene_step` compiled (by name), or
    the plain functions without numba."""
    try:
        from awp_console.jit import compile_functions

        return compile_functions(quat_from_frame, boom_segments, segment_frame, frame_parts, moved_parts, scene_step)
    except ImportError:
        return {f.__name__: f for f in (frame_parts, moved_parts, scene_step)}


class SentFrame:
    """One frame's parts and what the browsers were last sent of them, as flat vectors, with
    the compiled :func:`scene_step` that fills the one and compares it with the other."""

    def __init__(self, shape, tol_m: float, tol_rad: float):
        """``shape``: a :class:`awp_console.console.scene_frame.BoomShape`."""
        self.lengths = np.array(shape.lengths_m, dtype=float)
        self.n = SEGMENTS_PER_SECTION
        self.parts = parts(len(self.lengths) * self.n)
        self.starts = np.concatenate([[0], np.cumsum([p.size for p in self.parts])]).astype(np.int64)
        self.kinds = np.array([p.kind for p in self.parts], dtype=np.int64)
        size = int(self.starts[-1])
        self.out = np.zeros(size)
        self._sent = np.zeros(size)
        self._once = np.zeros(len(self.parts), dtype=np.bool_)
        self._flags = np.zeros(len(self.parts), dtype=np.bool_)
        self._spans = np.zeros((len(self.lengths), 2))
        self._looks = np.array(SECTION_LOOK, dtype=float)
        self._shape = np.array([shape.L01_m, shape.l3_min_m, *shape.mount, shape.closed_m], dtype=float)
        self.tol_m, self.cos_half = float(tol_m), math.cos(tol_rad / 2)
        self._args = (
            self.out,
            self._sent,
            self._once,
            self._flags,
            self.starts,
            self.kinds,
            self._spans,
            self.lengths,
            self._looks,
            self.n,
            self._shape,
            self.tol_m,
            self.cos_half,
        )
        from awp_console.jit import entry_point

        self._laser = np.zeros(6)
        self._step = entry_point(kernels()["scene_step"], *self._args, *[0.0] * 8, False, self._laser)
        self.laser_first = len(self.parts) - LASER_PARTS

    def step(self, theta1, theta2, l3, theta5, dx: float, dy: float, dz: float, share: float, laser) -> int:
        """Compute the frame (joints rad, rad, m, rad; drawn deflection, m; payload / rated; the
        laser ray (origin, hit) or None) and flag the parts that moved; returns how many did."""
        ray = self._laser
        if laser is not None:
            ray[0:3], ray[3:6] = laser
        return self._step(
            *self._args,
            float(theta1),
            float(theta2),
            float(l3),
            float(theta5),
            float(dx),
            float(dy),
            float(dz),
            float(share),
            laser is not None,
            ray,
        )

    def moved(self) -> list[int]:
        """The parts the last :meth:`step` flagged, in sending order."""
        return np.flatnonzero(self._flags).tolist()

    def value(self, p: int) -> np.ndarray:
        """Part ``p`` of the last frame (a view of :attr:`out`)."""
        return self.out[self.starts[p] : self.starts[p + 1]]

    def record(self, p: int, held) -> None:
        """The browsers now hold ``held`` of part ``p``."""
        self._sent[self.starts[p] : self.starts[p + 1]] = held
        self._once[p] = True

    def sent(self) -> dict[str, tuple[float, ...]]:
        """What was last sent of each part sent so far, by key."""
        return {
            part.key: tuple(self._sent[self.starts[p] : self.starts[p + 1]].tolist())
            for p, part in enumerate(self.parts)
            if self._once[p]
        }
