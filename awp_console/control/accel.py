"""The tip accelerometer's samples as motion: gravity removed, rotated out of the basket frame.

The sensor as fitted (a MEMS unit on the basket) reports specific force f = a - g in its own
frame: x forward along the basket's heading, y to its left, z up; at rest it reads about
(0, 0, +9.81) m/s^2. The basket is kept level (theta4 = -theta2) and heads at theta1 + theta5,
so its frame is the world's turned by that yaw. Everything that wants the tip's vibration
(identification, calibration, plots, the console's scores) goes through
:func:`tip_accel_world` (or :func:`tip_accel_turntable`) with the joints measured at the same
time, never subtracting gravity on its own.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Protocol, TypeAlias, cast

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike


class AccelXyz(Protocol):
    """An accelerometer sample with named axes (the link's ``AccelSample``)."""

    @property
    def ax_mps2(self) -> float: ...
    @property
    def ay_mps2(self) -> float: ...
    @property
    def az_mps2(self) -> float: ...


class _Yaws(Protocol):
    """Joint angles with the two yaws (the measured ``Joints``)."""

    @property
    def theta1(self) -> float: ...
    @property
    def theta5(self) -> float: ...


AccelLike: TypeAlias = "AccelXyz | Sequence[float]"  # a sample or (ax, ay, az), m/s^2

G_MPS2 = 9.80665  # standard gravity, as the twin's


def _rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


def basket_to_turntable(sample: AccelLike, theta5_rad: float) -> tuple[float, float, float]:
    """Specific force of ``sample`` (an ``AccelSample`` or (ax, ay, az)) in the turntable frame
    (x along the boom's horizontal direction), gravity still in."""
    ax, ay, az = _xyz(sample)
    x, y = _rotate(ax, ay, theta5_rad)
    return x, y, az


def tip_accel_turntable(sample: AccelLike, theta5_rad: float) -> tuple[float, float, float]:
    """The tip's acceleration, m/s^2, in the turntable frame (x along the boom, y lateral: the
    slew plane, z up: with x the lift plane), gravity removed."""
    x, y, z = basket_to_turntable(sample, theta5_rad)
    return x, y, z - G_MPS2


def tip_accels_turntable(samples: Iterable[AccelLike], theta5_rad: float) -> list[tuple[float, float, float]]:
    """:func:`tip_accel_turntable` of each of ``samples`` at one yaw (the rotation made once:
    the console's telemetry turns every sample of every tick)."""
    c, s = math.cos(theta5_rad), math.sin(theta5_rad)
    out = []
    for sample in samples:
        ax, ay, az = _xyz(sample)
        out.append((c * ax - s * ay, s * ax + c * ay, az - G_MPS2))  # _rotate's arithmetic
    return out


def tip_accel_world(sample: AccelLike, joints: _Yaws) -> tuple[float, float, float]:
    """The tip's acceleration, m/s^2, in the world frame O0 (z up), gravity removed.
    ``joints``: anything with ``theta1`` and ``theta5`` in rad (the measured ``Joints``)."""
    ax, ay, az = _xyz(sample)
    x, y = _rotate(ax, ay, joints.theta1 + joints.theta5)
    return x, y, az - G_MPS2


def vibration_magnitude(sample: AccelLike) -> float:
    """|a| of the tip, m/s^2, gravity removed (the basket is level: gravity is on its z axis;
    the magnitude does not depend on the yaw)."""
    ax, ay, az = _xyz(sample)
    return math.sqrt(ax * ax + ay * ay + (az - G_MPS2) ** 2)


def _xyz(sample: AccelLike) -> tuple[float, float, float]:
    if hasattr(sample, "ax_mps2"):  # before unpacking: the link's AccelSample is a tuple too
        named = cast(AccelXyz, sample)
        return named.ax_mps2, named.ay_mps2, named.az_mps2
    ax, ay, az = sample
    return float(ax), float(ay), float(az)


def tip_accel_world_array(acc: ArrayLike, theta1_rad: ArrayLike, theta5_rad: ArrayLike) -> np.ndarray:
    """:func:`tip_accel_world` on arrays: ``acc`` (n, 3) samples in the basket frame,
    ``theta1_rad``, ``theta5_rad`` scalars or (n,) arrays -> (n, 3) world frame, gravity removed."""
    import numpy as np

    a = np.asarray(acc, dtype=float)
    yaw = np.asarray(theta1_rad, dtype=float) + np.asarray(theta5_rad, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty_like(a)
    out[:, 0] = c * a[:, 0] - s * a[:, 1]
    out[:, 1] = s * a[:, 0] + c * a[:, 1]
    out[:, 2] = a[:, 2] - G_MPS2
    return out


__all__ = [
    "G_MPS2",
    "AccelLike",
    "AccelXyz",
    "basket_to_turntable",
    "tip_accel_turntable",
    "tip_accels_turntable",
    "tip_accel_world",
    "tip_accel_world_array",
    "vibration_magnitude",
]
