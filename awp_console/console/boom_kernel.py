"""The boom's drawn box instances for one display frame, compiled with numba (issue 15).

The bent sections' segments (18 unit boxes: centre, orientation, size) are the bulk of a frame's
arithmetic: about 200 us a frame as Python floats, a few us compiled. The same plain function
runs as Python without numba (:mod:`awp_console.jit`). :func:`awp_console.console.scene_kernel.
frame_parts` calls it; ``tests/test_console_scene.py`` holds it to the numpy geometry.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

#: floats per segment in :func:`boom_segments`' output: centre xyz, wxyz, scale xyz
PER_SEGMENT = 10


def quat_from_frame(x, y, z):
    """wxyz of the rotation matrix with columns x, y, z (as geometry._quat_from_frames)."""
    m00, m11, m22 = x[0], y[1], z[2]
    w = math.sqrt(max(0.0, 1 + m00 + m11 + m22)) / 2
    qx = math.copysign(math.sqrt(max(0.0, 1 + m00 - m11 - m22)) / 2, y[2] - z[1])
    qy = math.copysign(math.sqrt(max(0.0, 1 - m00 + m11 - m22)) / 2, z[0] - x[2])
    qz = math.copysign(math.sqrt(max(0.0, 1 - m00 - m11 + m22)) / 2, x[1] - y[0])
    return (w, qx, qy, qz)


def boom_segments(out, spans, looks, n, px, py, ax, ay, az, nx, ny, nz, l3, dx, dy, dz):
    """Fill ``out`` (m = len(spans) * n segments: m centres xyz, then m wxyz, then m scales xyz,
    flat) with the segments of the sections
    spanning ``spans`` (start, end along the boom, m; outer first), ``n`` per section, drawn
    ``looks`` (height, width; the last for any further section). The boom leaves (px, py, 0)
    along the unit axis (ax, ay, az), bent by the tip deflection (dx, dy, dz) over ``l3``;
    (nx, ny, nz) is the bending plane's normal."""
    m = spans.shape[0] * n
    row = 0
    for k in range(spans.shape[0]):
        a, b = spans[k, 0], spans[k, 1]
        look = min(k, looks.shape[0] - 1)
        h, w = looks[look, 0], looks[look, 1]
        step = (b - a) / n
        x0 = y0 = z0 = 0.0
        for i in range(n + 1):
            s = a + i * step if i < n else b  # as np.linspace(a, b, n + 1)
            u = max(0.0, s / l3)
            f = 0.5 * (3 * u * u - u * u * u)  # the cantilever's shape (geometry.bend)
            x1, y1, z1 = px + s * ax + f * dx, py + s * ay + f * dy, s * az + f * dz
            if i:
                vx, vy, vz = x1 - x0, y1 - y0, z1 - z0
                length = math.sqrt(vx * vx + vy * vy + vz * vz)
                vx, vy, vz = vx / length, vy / length, vz / length
                # y = normal x v (normalised), z = v x y: the segment's frame
                wx, wy, wz = ny * vz - nz * vy, nz * vx - nx * vz, nx * vy - ny * vx
                r = math.sqrt(wx * wx + wy * wy + wz * wz)
                wx, wy, wz = wx / r, wy / r, wz / r
                q = quat_from_frame(
                    (vx, vy, vz), (wx, wy, wz), (vy * wz - vz * wy, vz * wx - vx * wz, vx * wy - vy * wx)
                )
                p, o, c = 3 * row, 3 * m + 4 * row, 7 * m + 3 * row
                out[p], out[p + 1], out[p + 2] = 0.5 * (x1 + x0), 0.5 * (y1 + y0), 0.5 * (z1 + z0)
                out[o], out[o + 1], out[o + 2], out[o + 3] = q
                out[c], out[c + 1], out[c + 2] = length * 1.02, w, h
                row += 1
            x0, y0, z0 = x1, y1, z1


@functools.lru_cache(maxsize=1)
def segments() -> Callable[..., Any]:
    """:func:`boom_segments` compiled, or the plain function without numba."""
    try:
        from awp_console.jit import compile_functions

        return compile_functions(quat_from_frame, boom_segments)["boom_segments"]
    except ImportError:
        return boom_segments
