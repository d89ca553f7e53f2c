"""Static deflection compensation (paper eqs. 9-10) plus the root compliance the paper omits.

theta2 is measured from the vertical (negative = forward reach). Gravity's component across the
boom is g sin(theta2) (signed), so for a forward reach the tip sags down and the rigid boom with
the same tip position has theta2' = theta2 + delta_theta2 with delta_theta2 < 0 (eq. 10's sign).

- Beam bending (eq. 9 / l3, eq. 10): a uniform cantilever of length l3 with a tip mass m and mass
  per length rho: delta = (m g l3^3 / 3EI + rho g l3^4 / 8EI) sin(theta2).
- Root compliance (not in the paper): the lift cylinder's oil columns and the turntable let the
  whole boom turn about the pivot by M / k_root, where M = (m l3 + rho l3^2 / 2) g sin(theta2) is
  the moment of tip mass and boom about the pivot. Used when ``root_stiffness_Nm_rad`` is set.

``compensate`` evaluates the sag at the measured l3, theta2 (as the paper says, from Y_a) and
commands theta2_d - delta_theta2, so the deflected tip lands on the target.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from awp_console.config.awp import DeflectionEstimate
from awp_console.errors import InputError
from ref_control_v0.kinematics import Joints

G = 9.80665  # m/s^2, standard gravity


def delta_theta2(l3: float, theta2: float, est: DeflectionEstimate, payload_kg: float) -> float:
    """Rigid-equivalent sag angle theta2' - theta2 (rad): eq. 10 plus the root term."""
    if not payload_kg >= 0.0:
        raise InputError(f"payload {payload_kg!r} kg: expected a mass >= 0")
    m = est.tip_mass_kg + payload_kg
    s = G * math.sin(theta2)
    bend = (m * l3 * l3 / (3.0 * est.EI_Nm2) + est.rho_kg_m * l3**3 / (8.0 * est.EI_Nm2)) * s  # eq. 10
    k = est.root_stiffness_Nm_rad
    if k is None:
        return bend
    return bend + (m * l3 + 0.5 * est.rho_kg_m * l3 * l3) * s / k


def sag_function(est: DeflectionEstimate) -> Callable[[float, float, float], float]:
    """:func:`delta_theta2` for one estimate, its constants read once: ``f(l3, theta2,
    payload_kg)`` (the controller's tick). The same float operations, so the same result."""
    tip, rho = est.tip_mass_kg, est.rho_kg_m
    ei3, ei8 = 3.0 * est.EI_Nm2, 8.0 * est.EI_Nm2
    half_rho, k = 0.5 * rho, est.root_stiffness_Nm_rad
    sin = math.sin

    def sag(l3: float, theta2: float, payload_kg: float) -> float:
        if not payload_kg >= 0.0:
            raise InputError(f"payload {payload_kg!r} kg: expected a mass >= 0")
        m = tip + payload_kg
        s = G * sin(theta2)
        bend = (m * l3 * l3 / ei3 + rho * l3**3 / ei8) * s  # eq. 10
        if k is None:
            return bend
        return bend + (m * l3 + half_rho * l3 * l3) * s / k

    return sag


def compensate(
    joints_d: Joints, l3_meas: float, theta2_meas: float, est: DeflectionEstimate, payload_kg: float
) -> Joints:
    """Theta'_d = Theta_d - delta Theta (Fig. 2): only theta2 changes."""
    return Joints(
        joints_d.theta1,
        joints_d.theta2 - delta_theta2(l3_meas, theta2_meas, est, payload_kg),
        joints_d.l3,
        joints_d.theta5,
    )
