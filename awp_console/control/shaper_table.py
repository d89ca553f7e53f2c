"""Eq. 14 extended: the calibration table f_omega, f_zeta looked up at the measured boom length,
elevation and basket load.

The paper schedules on l3 alone, "with the assumption that ... the effect from payload is
negligibly small". On the twin omega moves about 16 % between an empty and a rated basket and
about 28 % between -10 and 70 deg of elevation (the oil column's lever and the gravity
stiffening change with the boom angle), so a :class:`ShaperTable` may carry a payload axis and
an elevation axis: f(l3, elevation, m), linear along each axis (trilinear with both), clamped at
the edges, exact at the table's own points. The controller passes its measured l3 and theta2
(elevation = theta2 + 90 deg) and its payload estimate (the basket load cell, low-passed).
"""

from __future__ import annotations

import functools
import math
from bisect import bisect_right
from typing import TYPE_CHECKING

from awp_console.config.awp import ShaperTable
from awp_console.control import shaper_kernel as sk
from awp_console.errors import InputError

if TYPE_CHECKING:
    import numpy as np

HALF_PI = sk.HALF_PI


class TableGrid:
    """A :class:`ShaperTable` as plain-float lists for the per-tick lookup of eq. 14:
    (omega, zeta) at (l3, payload, elevation). Axes a table lacks have one point (used at every
    value). ``es`` holds the elevations in radians; ``packed`` is the table as the shaper's
    kernel reads it (:func:`awp_console.control.shaper_kernel.pack_table`)."""

    __slots__ = ("xs", "ps", "es", "w", "z", "packed", "_cell")

    def __init__(self, table: ShaperTable):
        self.xs = [float(v) for v in table.l3_m]
        self.ps = [float(v) for v in table.payload_axis]
        self.es = [math.radians(float(v)) for v in table.elevation_axis_deg]
        self.w = [[[float(v) for v in row] for row in block] for block in table.grid("omega_rad_s")]
        self.z = [[[float(v) for v in row] for row in block] for block in table.grid("zeta")]
        self.packed = sk.pack_table(self.xs, self.ps, self.es, self.w, self.z)
        # the (l3, payload, elevation) cell of the last lookup and its corner values: a value
        # inside it skips the bisection (the weights are computed as segment() computes them)
        self._cell = sk.new_cell()

    def at(self, l3: float, payload_kg: float, elevation_rad: float = 0.0) -> tuple[float, float]:
        """(omega, zeta) at (l3, payload, elevation): :func:`segment` per axis, then the
        trilinear blend by :func:`_bilerp`'s operations (the shaper's lookup,
        :func:`awp_console.control.shaper_kernel.table_at`, run as Python)."""
        return sk.table_at(self.packed, self._cell, 0, l3, payload_kg, elevation_rad)


def segment(xs: list[float], x: float) -> tuple[int, float]:
    """(i, f): x = xs[i] + f (xs[i+1] - xs[i]), clamped to the ends (f = 0 there: exact values)."""
    if x <= xs[0]:
        return 0, 0.0
    if x >= xs[-1]:
        return len(xs) - 1, 0.0
    i = bisect_right(xs, x) - 1
    return i, (x - xs[i]) / (xs[i + 1] - xs[i])


def _lerp(row: list[float], i: int, f: float) -> float:
    return row[i] if f == 0.0 else row[i] + f * (row[i + 1] - row[i])


def _bilerp(block: list[list[float]], k: int, h: float, i: int, f: float) -> float:
    v = _lerp(block[k], i, f)
    return v if h == 0.0 else v + h * (_lerp(block[k + 1], i, f) - v)


@functools.lru_cache(maxsize=64)
def table_grid(table: ShaperTable) -> TableGrid:
    """The (cached) :class:`TableGrid` of a table (tables are frozen, so hashable)."""
    return TableGrid(table)


def design_for_l3(
    table: ShaperTable, l3: float, payload_kg: float | None = None, elevation_rad: float | None = None
) -> tuple[float, float]:
    """(f_omega, f_zeta) of eq. 14 at boom length ``l3`` (m), extended by the basket load
    ``payload_kg`` (None: the table's first payload) and the boom elevation ``elevation_rad``
    (theta2 + 90 deg; None: horizontal), interpolated in the table and clamped at its edges."""
    if not math.isfinite(l3):
        raise InputError(f"l3 {l3!r} m must be a finite number")
    grid = table_grid(table)
    if payload_kg is None:
        payload_kg = grid.ps[0]
    elif not math.isfinite(payload_kg):
        raise InputError(f"payload {payload_kg!r} kg must be a finite number")
    if elevation_rad is None:
        elevation_rad = 0.0
    elif not math.isfinite(elevation_rad):
        raise InputError(f"elevation {elevation_rad!r} rad must be a finite number")
    return grid.at(float(l3), float(payload_kg), float(elevation_rad))


def _samples(axis: list[float], per_interval: int) -> list[float]:
    return [
        axis[i] + (axis[i + 1] - axis[i]) * k / per_interval
        for i in range(len(axis) - 1)
        for k in range(per_interval + 1)
    ] or axis


@functools.lru_cache(maxsize=64)
def max_zv_delay(
    table: ShaperTable, samples_per_segment: int = 64, payload_samples: int = 16, elevation_samples: int = 4
) -> float:
    """The longest dT2 (eq. 18) the table can ask for, over the interpolated surface
    (``samples_per_segment`` steps per l3 interval, ``payload_samples`` per payload interval,
    ``elevation_samples`` per elevation interval). Cached: every shaper on a table sizes its
    history with it. Every sample is :meth:`TableGrid.at` and ``shapers.zv_raw``'s dT2 by the same
    float operations, done on arrays (about a million samples a table)."""
    import numpy as np

    grid = table_grid(table)
    i, f = _segments(grid.xs, np.array(_samples(grid.xs, samples_per_segment)))
    j, g = _segments(grid.ps, np.array(_samples(grid.ps, payload_samples)))
    k, h = _segments(grid.es, np.array(_samples(grid.es, elevation_samples)))
    out = []
    for field in (grid.w, grid.z):
        out.append(_trilerp_samples(np.array(field), i, f, j, g, k, h))
    omega, zeta = out
    return float(np.max(math.pi / (omega * np.sqrt(1.0 - zeta * zeta))))


def _trilerp_samples(
    v: np.ndarray, i: np.ndarray, f: np.ndarray, j: np.ndarray, g: np.ndarray, k: np.ndarray, h: np.ndarray
) -> np.ndarray:
    """The table ``v`` ([payload][elevation][l3]) at every (payload j, g; elevation k, h; l3 i, f)
    sample, an array (payloads, elevations, lengths): :meth:`TableGrid.at`'s operations (along
    l3, then elevation, then payload; a zero weight takes the node's value), each step done once
    on the nodes it needs rather than on the whole sample grid (about 30 times fewer
    operations than blending every sample from the corners)."""
    import numpy as np

    row_i = v[:, :, i]
    row_i1 = v[:, :, np.minimum(i + 1, v.shape[2] - 1)]
    along_l3 = np.where(f == 0.0, row_i, row_i + f * (row_i1 - row_i))  # (P, E, lengths)
    lo = along_l3[:, k, :]
    hi = along_l3[:, np.minimum(k + 1, v.shape[1] - 1), :]
    hk = h[:, None]
    along_e = np.where(hk == 0.0, lo, lo + hk * (hi - lo))  # (P, elevations, lengths)
    lo = along_e[j]
    hi = along_e[np.minimum(j + 1, v.shape[0] - 1)]
    gj = g[:, None, None]
    out: np.ndarray = np.where(gj != 0.0, lo + gj * (hi - lo), lo)
    return out


def _segments(axis: list[float], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`segment` of every element of the array ``x``: arrays (i, f)."""
    import numpy as np

    a = np.array(axis)
    i = np.clip(np.searchsorted(a, x, side="right") - 1, 0, max(len(axis) - 2, 0))
    inside = (x > a[0]) & (x < a[-1])
    i1 = np.minimum(i + 1, len(axis) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(inside, (x - a[i]) / (a[i1] - a[i]), 0.0)
    return np.where(x >= a[-1], len(axis) - 1, np.where(inside, i, 0)), f


__all__ = ["HALF_PI", "TableGrid", "design_for_l3", "max_zv_delay", "segment", "table_grid"]
