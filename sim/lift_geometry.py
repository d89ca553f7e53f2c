"""Lift-cylinder geometry of paper eq. 11 for the plant (sim's private copy).

l_AB(theta2) = sqrt(L_BO1^2 + L_AO1^2 - 2 L_AO1 L_BO1 cos(angle BO1A)),
angle BO1A = 90 deg + angle O0O1A - theta2 - angle BO1O3 (eq. 11).
The controller has its own copy in awp_console.control.kinematics; the plant keeps this one so
that sim/ never depends on controller code (docs/design.md section 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LiftGeometry:
    L_AO1: float
    L_BO1: float
    offset: float  # 90 deg + angle O0O1A - angle BO1O3, rad: angle BO1A = offset - theta2

    @classmethod
    def from_machine(cls, machine) -> LiftGeometry:
        m = machine.geometry.lift_mount
        return cls(m.L_AO1_m, m.L_BO1_m, math.radians(90.0 + m.angle_O0O1A_deg - m.angle_BO1O3_deg))

    def l_ab(self, theta2: float) -> float:
        """Cylinder pin-to-pin length, m (eq. 11)."""
        a, b = self.L_AO1, self.L_BO1
        return math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(self.offset - theta2))

    def dl_ab_dtheta2(self, theta2: float) -> float:
        """d l_AB / d theta2, m/rad (the cylinder's lever arm, signed)."""
        a, b = self.L_AO1, self.L_BO1
        return -a * b * math.sin(self.offset - theta2) / self.l_ab(theta2)

    def theta2(self, l_ab: float) -> float:
        """Inverse of eq. 11 on the branch where angle BO1A lies in (180, 360) deg."""
        a, b = self.L_AO1, self.L_BO1
        c = (a * a + b * b - l_ab * l_ab) / (2.0 * a * b)
        c = 1.0 if c > 1.0 else -1.0 if c < -1.0 else c
        return self.offset - (2.0 * math.pi - math.acos(c))
