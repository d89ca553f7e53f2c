"""The AWP machine as URDF: the DH chain of ``geometry.dh`` (paper Table II) as joints and links.

Each DH row ``T = Rz(theta0 + q) Tz(d0 + q) Tx(a) Rx(alpha)`` splits into the joint's motion about
(revolute) or along (prismatic) its parent frame's z axis, and the constant rest
``Rz(theta0) Tz(d0) Tx(a) Rx(alpha)``, which becomes the next joint's origin. A coupled row
(``coupled_to``, e.g. theta4 = -theta2, the basket leveller) becomes a ``<mimic>`` joint. Frames:
``ground`` at the chassis, ``O0`` on the slew axis at boom-pivot height (``geometry.base_height_m``
up), one link per joint named after it, ``basket`` the tip frame O5.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine


def _constant(row: Any) -> np.ndarray:
    """Rz(theta0) Tz(d0) Tx(a) Rx(alpha) of one DH row."""
    th, al = math.radians(row.theta_deg), math.radians(row.alpha_deg)
    ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(al), math.sin(al)
    return np.array(
        [
            [ct, -st * ca, st * sa, row.a_m * ct],
            [st, ct * ca, -ct * sa, row.a_m * st],
            [0.0, sa, ca, row.d_m],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF's fixed-axis roll, pitch, yaw of rotation matrix ``r`` (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(math.cos(pitch)) > 1e-9:
        return math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])
    return math.atan2(-r[1, 2], r[1, 1]), pitch, 0.0


def _origin(parent: ET.Element, t: np.ndarray) -> None:
    def fmt(v: tuple[float, ...]) -> str:
        return " ".join(f"{0.0 if abs(x) < 1e-15 else x:.12g}" for x in v)

    ET.SubElement(parent, "origin", xyz=fmt(tuple(t[:3, 3])), rpy=fmt(_rpy(t[:3, :3])))


def _limits(machine: AwpMachine) -> dict[str, tuple[float, float, float]]:
    """joint -> (lower, upper, velocity) in rad or m and rad/s or m/s, from the machine file."""
    j, hw = machine.limits.joints, machine.hardware
    v = hw.valves
    slew_rate = v.slew.max_flow_m3s / hw.slew_drive.flow_per_rad_m3
    yaw_rate = v.yaw.max_flow_m3s / hw.yaw_drive.flow_per_rad_m3
    tele_rate = v.tele.max_flow_m3s / hw.tele_cylinder.area_piston_m2 * machine.geometry.tele_ratio
    # lift: piston speed over the shortest lever arm of the mount (the slowest boom rate)
    lift_rate = v.lift.max_flow_m3s / hw.lift_cylinder.area_piston_m2 / machine.geometry.lift_mount.L_AO1_m
    r = math.radians
    return {
        "theta1": (r(j.theta1_deg.min), r(j.theta1_deg.max), slew_rate),
        "theta2": (r(j.theta2_deg.min), r(j.theta2_deg.max), lift_rate),
        "l3": (j.l3_m.min, j.l3_m.max, tele_rate),
        "theta5": (r(j.theta5_deg.min), r(j.theta5_deg.max), yaw_rate),
    }


def machine_urdf(machine: AwpMachine) -> str:
    """URDF text of an AWP machine (``kind: awp``)."""
    limits = _limits(machine)
    robot = ET.Element("robot", name=machine.name)
    ET.SubElement(robot, "link", name="ground")
    ET.SubElement(robot, "link", name="O0")
    base = ET.SubElement(robot, "joint", name="base", type="fixed")
    ET.SubElement(base, "parent", link="ground")
    ET.SubElement(base, "child", link="O0")
    _origin(base, np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, machine.geometry.base_height_m], [0, 0, 0, 1.0]]))
    parent, origin = "O0", np.eye(4)
    for row in machine.geometry.dh:
        joint = ET.SubElement(
            robot, "joint", name=row.joint, type="prismatic" if row.type == "prismatic" else "revolute"
        )
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=f"{row.joint}_link")
        _origin(joint, origin)
        ET.SubElement(joint, "axis", xyz="0 0 1")
        if row.coupled_to is not None:
            lo, hi, vel = limits[row.coupled_to]
            g = row.coupling_gain
            lo, hi, vel = min(g * lo, g * hi), max(g * lo, g * hi), abs(g) * vel
            ET.SubElement(joint, "mimic", joint=row.coupled_to, multiplier=f"{g:.12g}", offset="0")
        else:
            lo, hi, vel = limits[row.joint]
        ET.SubElement(joint, "limit", lower=f"{lo:.12g}", upper=f"{hi:.12g}", velocity=f"{vel:.6g}", effort="1e6")
        ET.SubElement(robot, "link", name=f"{row.joint}_link")
        parent, origin = f"{row.joint}_link", _constant(row)
    ET.SubElement(robot, "link", name="basket")
    tip = ET.SubElement(robot, "joint", name="basket_frame", type="fixed")
    ET.SubElement(tip, "parent", link=parent)
    ET.SubElement(tip, "child", link="basket")
    _origin(tip, origin)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
