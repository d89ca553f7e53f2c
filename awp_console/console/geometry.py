"""Where the scene's parts are, as pure functions of joint values (no viser here).

Conventions of docs/interfaces.md: frame O0 on the slew axis at boom-pivot height, x forward at
theta1 = 0, z up; elevation e = theta2 + 90 deg; the pivot O1 sits L_O0O1 forward of the axis.
The boom is drawn as three sections sliding into each other (both stages extend together, so
each moves half the telescope travel) and bent by a tip deflection vector with the shape of a
cantilever under a tip load, w(s) = d (3 (s/l)^2 - (s/l)^3) / 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SEGMENTS_PER_SECTION = 6
#: drawn cross sections (height, width) of the sections, outer first; visual only
SECTION_LOOK = ((0.62, 0.52), (0.50, 0.42), (0.40, 0.33))
SECTION_COLORS = ((230, 120, 20), (245, 170, 40), (250, 210, 60))


@dataclass(frozen=True)
class BoomPose:
    """Rigid boom line: pivot O1, unit axis, length l3, lateral and normal unit vectors."""

    pivot: np.ndarray
    axis: np.ndarray
    lateral: np.ndarray  # horizontal, perpendicular to the boom (y of the turntable)
    normal: np.ndarray  # perpendicular to both, "up" for a horizontal boom
    l3: float

    @property
    def tip(self) -> np.ndarray:
        return self.pivot + self.l3 * self.axis


def boom_pose(L_O0O1: float, theta1: float, theta2: float, l3: float) -> BoomPose:
    e = theta2 + math.pi / 2
    c1, s1 = math.cos(theta1), math.sin(theta1)
    pivot = np.array([L_O0O1 * c1, L_O0O1 * s1, 0.0])
    axis = np.array([math.cos(e) * c1, math.cos(e) * s1, math.sin(e)])
    lateral = np.array([-s1, c1, 0.0])
    normal = np.cross(axis, lateral)
    return BoomPose(pivot, axis, lateral, normal, l3)


def section_spans(lengths: tuple[float, ...], l3_min: float, l3: float) -> list[tuple[float, float]]:
    """(start, end) along the boom of each section, outer first; the inner one ends at l3.

    Retracted, each section's end sits a little behind the next one's (nested); extending, the
    n-1 stages share the travel equally.
    """
    n = len(lengths)
    x = max(0.0, l3 - l3_min) / max(1, n - 1)
    spans = []
    for k, L in enumerate(lengths):
        end = l3_min - 0.15 * (n - 1 - k) + x * k
        spans.append((end - L, end))
    return spans


def bend(s: np.ndarray, l3: float, tip_deflection: np.ndarray) -> np.ndarray:
    """Offset (len(s), 3) of the bent boom line at arc positions ``s``."""
    u = np.clip(s / l3, 0.0, None)
    shape = 0.5 * (3 * u**2 - u**3)
    return shape[:, None] * tip_deflection[None, :]


def _quat_from_frames(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """wxyz (n, 4) for rotation matrices with columns x, y, z (each (n, 3))."""
    m = np.stack([x, y, z], axis=-1)  # (n, 3, 3)
    w = np.sqrt(np.maximum(0.0, 1 + m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2])) / 2
    qx = np.sqrt(np.maximum(0.0, 1 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2])) / 2
    qy = np.sqrt(np.maximum(0.0, 1 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2])) / 2
    qz = np.sqrt(np.maximum(0.0, 1 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2])) / 2
    qx = np.copysign(qx, m[:, 2, 1] - m[:, 1, 2])
    qy = np.copysign(qy, m[:, 0, 2] - m[:, 2, 0])
    qz = np.copysign(qz, m[:, 1, 0] - m[:, 0, 1])
    return np.stack([w, qx, qy, qz], axis=-1)


def boom_instances(
    pose: BoomPose,
    lengths: tuple[float, ...],
    l3_min: float,
    tip_deflection: np.ndarray,
    segments: int = SEGMENTS_PER_SECTION,
):
    """Unit-box instances (positions, wxyzs, scales (n, 3), colors) for the bent sections."""
    pos, xs, scl, col = [], [], [], []
    for k, (a, b) in enumerate(section_spans(lengths, l3_min, pose.l3)):
        edges = np.linspace(a, b, segments + 1)
        pts = pose.pivot + edges[:, None] * pose.axis + bend(edges, pose.l3, tip_deflection)
        d = np.diff(pts, axis=0)
        seg_len = np.linalg.norm(d, axis=1)
        h, w = SECTION_LOOK[min(k, len(SECTION_LOOK) - 1)]
        pos.append(0.5 * (pts[1:] + pts[:-1]))
        xs.append(d / seg_len[:, None])
        scl.append(np.column_stack([seg_len * 1.02, np.full(segments, w), np.full(segments, h)]))
        col.extend([SECTION_COLORS[min(k, len(SECTION_COLORS) - 1)]] * segments)
    x = np.concatenate(xs)
    y = np.cross(np.broadcast_to(pose.normal, x.shape), x)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    z = np.cross(x, y)
    return np.concatenate(pos), _quat_from_frames(x, y, z), np.concatenate(scl), np.array(col, dtype=np.uint8)


def lift_pins(
    L_O0O1: float, theta1: float, theta2: float, L_AO1: float, L_BO1: float, angle_O0O1A: float, angle_BO1O3: float
) -> tuple[np.ndarray, np.ndarray]:
    """Pins A (turntable) and B (boom) in O0 (eq. 11 geometry, radians).

    In the boom's vertical plane (r forward, z up) A lies at angle 180 deg + O0O1A from the
    forward horizontal (O0O1A is measured from the O1->O0 direction) and B at e + BO1O3; then
    angle BO1A = 90 deg + O0O1A - theta2 - BO1O3 as eq. 11 has it.
    """
    e = theta2 + math.pi / 2
    c1, s1 = math.cos(theta1), math.sin(theta1)

    def to_o0(r: float, z: float) -> np.ndarray:
        return np.array([(L_O0O1 + r) * c1, (L_O0O1 + r) * s1, z])

    alpha = math.pi + angle_O0O1A
    beta = e + angle_BO1O3
    return (
        to_o0(L_AO1 * math.cos(alpha), L_AO1 * math.sin(alpha)),
        to_o0(L_BO1 * math.cos(beta), L_BO1 * math.sin(beta)),
    )


def envelope_outline(
    L_O0O1: float,
    theta2_range: tuple[float, float],
    l3_range: tuple[float, float],
    z_min: float,
    reach_max: float,
    n: int = 40,
) -> np.ndarray:
    """Reachable tip envelope in the turntable's vertical plane: (m, 3) points, x = reach, y = 0.

    The boundary of {pivot + l3 (cos e, sin e)} over the joint box, clipped by the Cartesian
    limits (z >= z_min, reach <= reach_max) as the controller applies them.
    """
    (t_lo, t_hi), (l_lo, l_hi) = theta2_range, l3_range
    th = np.linspace(t_lo, t_hi, n)
    outer = np.column_stack([l_hi * np.cos(th + np.pi / 2), l_hi * np.sin(th + np.pi / 2)])
    inner = np.column_stack([l_lo * np.cos(th + np.pi / 2), l_lo * np.sin(th + np.pi / 2)])[::-1]
    loop = np.vstack([outer, inner, outer[:1]])
    loop[:, 0] += L_O0O1
    loop[:, 1] = np.maximum(loop[:, 1], z_min)
    loop[:, 0] = np.minimum(loop[:, 0], reach_max)
    return np.column_stack([loop[:, 0], np.zeros(len(loop)), loop[:, 1]])


def laser_hit(
    origin: np.ndarray, direction: np.ndarray, plane_point: np.ndarray, plane_normal: np.ndarray
) -> np.ndarray | None:
    """Where a ray from the basket meets the building face (None if it points away)."""
    denom = float(direction @ plane_normal)
    if abs(denom) < 1e-9:
        return None
    t = float((plane_point - origin) @ plane_normal) / denom
    return None if t <= 0 else origin + t * direction
