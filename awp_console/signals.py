"""What crosses the machine link: valve flow demands one way, sensor readings the other.

Immutable records with named fields, SI units, signed flows (positive = extend /
counter-clockwise / up). Axis order everywhere: :data:`AXES`. The small per-sample records are
named tuples (built ~3x faster than frozen dataclasses: the twin makes hundreds per simulated
second and the controller tick has a 50 us budget); :class:`SensorFrame` is a frozen dataclass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

AXES = ("slew", "lift", "tele", "yaw")


class ValveDemands(NamedTuple):
    """Flow demand per valve section, m^3/s, signed (positive extends the actuator)."""

    slew_m3s: float = 0.0
    lift_m3s: float = 0.0
    tele_m3s: float = 0.0
    yaw_m3s: float = 0.0
    t_s: float = 0.0

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.slew_m3s, self.lift_m3s, self.tele_m3s, self.yaw_m3s)

    @classmethod
    def from_tuple(cls, q: tuple[float, float, float, float] | list[float], t_s: float = 0.0) -> ValveDemands:
        return cls(float(q[0]), float(q[1]), float(q[2]), float(q[3]), t_s)

    def is_neutral(self) -> bool:
        return self.slew_m3s == 0.0 and self.lift_m3s == 0.0 and self.tele_m3s == 0.0 and self.yaw_m3s == 0.0

    def check_finite(self) -> None:
        # every flow finite <=> the sum of flow * 0 is (+-)0 (inf * 0 and nan * 0 are nan): one
        # expression for the loop's every tick, the names only when one is not
        if self[0] * 0.0 + self[1] * 0.0 + self[2] * 0.0 + self[3] * 0.0 == 0.0:
            return
        for name, v in zip(AXES, self.as_tuple()):
            if not math.isfinite(v):
                raise ValueError(f"valve demand {name}_m3s is not finite ({v})")


NEUTRAL = ValveDemands()


class Reading(NamedTuple):
    """One sensor value and the time it was measured (link time, s)."""

    value: float
    t_s: float


class AccelSample(NamedTuple):
    """Tip accelerometer sample, m/s^2, in the basket frame (x forward along the boom's
    horizontal projection, y left, z up), gravity removed."""

    t_s: float
    ax_mps2: float
    ay_mps2: float
    az_mps2: float


class ValveStatus(NamedTuple):
    """Valve section feedback: measured flow, port pressures, fault code (0 = none)."""

    flow_m3s: float
    p_a_Pa: float
    p_b_Pa: float
    fault: int = 0
    t_s: float = 0.0


#: proprietary J1939 SPNs (520192-524287 are for manufacturer use), the one table: the sensors'
#: readings, the valve sections, the ECU's own (docs/interfaces.md, "Faults")
SPN_READING = {"theta1_rad": 520192, "l_ab_m": 520193, "tele_stroke_m": 520194, "theta5_rad": 520195}
SPN_VALVE = {"slew": 520196, "lift": 520197, "tele": 520198, "yaw": 520199}
SPN_COMMAND = 520200  # the operator command
SPN_LOOP = 520201  # the control loop
SPN_LOAD = 520202  # basket load
SPN_ACCEL = 520203  # tip accelerometer
SPN_TILT = 520204  # chassis tilt


class Fault(NamedTuple):
    """An active fault as the ECU reports it: a J1939-73 DTC (SPN, FMI) and the operator's text."""

    spn: int
    fmi: int
    text: str


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """Everything the ECU knows about the machine at time ``t_s``.

    The actuator-space measurement Y_a of the paper: slew encoder theta1, lift-cylinder pin-to-pin
    length l_AB, telescope-cylinder stroke, basket yaw encoder theta5; plus the tip accelerometer
    samples that arrived since the previous frame (oldest first) and valve status in AXES order.
    """

    t_s: float
    theta1_rad: Reading
    l_ab_m: Reading
    tele_stroke_m: Reading
    theta5_rad: Reading
    accel: tuple[AccelSample, ...] = ()
    valves: tuple[ValveStatus, ...] = ()
    load_kg: Reading | None = None  # basket load-sensing cell (EN 280 overload), if fitted
    tilt_deg: Reading | None = None  # chassis tilt sensor (inclination from level, deg), if fitted

    def readings(self) -> dict[str, Reading]:
        return {
            "theta1_rad": self.theta1_rad,
            "l_ab_m": self.l_ab_m,
            "tele_stroke_m": self.tele_stroke_m,
            "theta5_rad": self.theta5_rad,
        }
