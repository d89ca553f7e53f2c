"""Scripted Cartesian paths that respect the actuators: time-scaling, and the flag that says so.

A scripted path X_d(t) (pose and rate as functions of time) may ask an actuator for more than
its top speed (valve max flow over the area of the direction of motion; the telescope's
0.255 m/s of l3). Followed as is, the tip lags behind X_d and the error grows silently. Here the
path is kept and its clock slowed: :func:`time_scale` samples the path, maps each rate through
the inverse kinematics' Jacobian (:meth:`Kinematics.actuator_rates`) and finds the factor s >= 1
by which time must stretch so that no actuator needs more than ``share`` of its top speed;
:class:`ScaledPath` then gives X_d(t / s) with rate X_d'(t / s) / s, and its :attr:`flag` (e.g.
"path time-scaled 235 %: tele needs 0.510 m/s, top 0.255 m/s") goes into the controller status
(``CartesianTarget.note``) and the experiment's result.

:func:`overspeed` is the per-tick check the controller makes on any scripted target: the same
ratio for one rate, so a path that was not scaled is flagged too, never lagging silently.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from awp_console.control.kinematics import Actuators, Kinematics, Pose
from awp_console.errors import InputError

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

ACTUATORS = ("slew", "lift", "tele", "yaw")
UNITS = ("rad/s", "m/s", "m/s", "rad/s")
DEFAULT_SHARE = 0.85  # of top speed: the controller's feedforward margin (the PI keeps the rest)
SAMPLES_PER_S = 20  # path samples per second of its own time (and at least 50)


@dataclass(frozen=True)
class TopSpeeds:
    """Top actuator speeds (slew rad/s, lift cylinder m/s, l3 m/s, yaw rad/s), per direction."""

    extend: tuple[float, float, float, float]
    retract: tuple[float, float, float, float]

    @classmethod
    def from_machine(cls, machine: AwpMachine) -> TopSpeeds:
        hw, v = machine.hardware, machine.hardware.valves
        r = machine.geometry.tele_ratio
        lc, tc = hw.lift_cylinder, hw.tele_cylinder
        fs, fy = hw.slew_drive.flow_per_rad_m3, hw.yaw_drive.flow_per_rad_m3
        ext = (
            v.slew.max_flow_m3s / fs,
            v.lift.max_flow_m3s / lc.area_piston_m2,
            r * v.tele.max_flow_m3s / tc.area_piston_m2,
            v.yaw.max_flow_m3s / fy,
        )
        ret = (ext[0], v.lift.max_flow_m3s / lc.area_annulus_m2, r * v.tele.max_flow_m3s / tc.area_annulus_m2, ext[3])
        return cls(ext, ret)


def overspeed(rates: Actuators, top: TopSpeeds) -> tuple[float, int]:
    """(need, axis): the largest |actuator rate| / top speed and its index in :data:`ACTUATORS`."""
    worst, axis = 0.0, 0
    for i, v in enumerate(rates):
        r = v / top.extend[i] if v >= 0.0 else -v / top.retract[i]
        if r > worst:
            worst, axis = r, i
    return worst, axis


def describe_overspeed(rates: Actuators, top: TopSpeeds, axis: int) -> str:
    v = rates[axis]
    cap = top.extend[axis] if v >= 0.0 else top.retract[axis]
    return f"{ACTUATORS[axis]} needs {abs(v):.3f} {UNITS[axis]}, top {cap:.3f} {UNITS[axis]}"


PathFn = Callable[[float], tuple[Pose, Pose]]  # t -> (pose, pose rate)


@dataclass(frozen=True)
class ScaledPath:
    """``path`` slowed by ``scale`` (>= 1): ``at(t)`` = (X_d(t / s), X_d'(t / s) / s)."""

    path: PathFn
    duration_s: float  # of the scaled path
    scale: float
    need: float  # the unscaled path's worst share of top speed
    worst: str  # which actuator and by how much

    def at(self, t_s: float) -> tuple[Pose, Pose]:
        s = self.scale
        p, r = self.path(t_s / s)
        if s == 1.0:
            return p, r
        return p, Pose(r.x / s, r.y / s, r.z / s, r.phi / s)

    @property
    def flag(self) -> str:
        """ "" when the path runs at its own pace, else what was done and why."""
        if self.scale == 1.0:
            return ""
        return f"path time-scaled {100.0 * self.scale:.0f} %: {self.worst}"


def time_scale(
    path: PathFn, duration_s: float, kin: Kinematics, top: TopSpeeds, share: float = DEFAULT_SHARE
) -> ScaledPath:
    """The slowest clock at which ``path`` (defined on 0 .. ``duration_s``) keeps every actuator
    at or below ``share`` of its top speed (sampled; the IK with the previous slew angle)."""
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise InputError(f"path duration {duration_s!r} s must be a finite number > 0")
    if not 0.0 < share <= 1.0:
        raise InputError(f"path timing: share {share!r} of top speed must be in (0, 1]")
    n = max(50, int(math.ceil(duration_s * SAMPLES_PER_S)))
    need, worst = 0.0, ""
    theta1 = 0.0
    for k in range(n + 1):
        pose, rate = path(duration_s * k / n)
        j = kin.ik(pose, theta1_near=theta1)
        theta1 = j.theta1
        rates = kin.actuator_rates(j, rate)
        r, axis = overspeed(rates, top)
        if r > need:
            need, worst = r, describe_overspeed(rates, top, axis)
    scale = max(1.0, need / share)
    return ScaledPath(path, duration_s * scale, scale, need, worst)


__all__ = [
    "ACTUATORS",
    "DEFAULT_SHARE",
    "ScaledPath",
    "TopSpeeds",
    "describe_overspeed",
    "overspeed",
    "time_scale",
]
