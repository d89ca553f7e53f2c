"""The basket load from the lift cylinder's pressures: the statics of the boom inverted.

At rest the lift cylinder holds the boom's weight moment about the pivot O1:

    F lever = g r (M0 + M1 l3 + (m_basket + m_payload) l3),   r = -sin(theta2) = cos(elevation)

with F = p_a A_piston - p_b A_annulus (the valve section's port pressures), ``lever`` the
cylinder's lever arm dl_AB/dtheta2 (eq. 11's geometry, :meth:`Kinematics.dl_ab_dtheta2`) and
M0 + M1 l3 the boom's mass moment along its axis (the machine file's
``controller.payload_estimate``). Solved for m_payload. The estimate is a second opinion beside
the basket's load cell: no controller decision uses it.

Sensitivity: one pressure LSB (1e4 Pa on the piston side, 0.02 m^2) is 200 N; at 9.5 m and 70 deg
elevation (the worst of the envelope: least reach) that is about 5 kg, so the estimate is
low-passed over ``filter_s``. It is undefined with the boom vertical (no reach), and meaningless
with the cylinder on an end stop (relief pressure): :func:`payload_from_pressures` says so.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from awp_console.errors import InputError

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine, PayloadEstimateParams
    from awp_console.control.kinematics import Kinematics
    from awp_console.signals import SensorFrame

G_MPS2 = 9.80665
MIN_REACH = 0.1  # cos(elevation) below this (elevation > 84 deg): no estimate


def cylinder_force_N(p_a_Pa: float, p_b_Pa: float, area_piston_m2: float, area_annulus_m2: float) -> float:
    """Net force pushing the rod out, N."""
    return p_a_Pa * area_piston_m2 - p_b_Pa * area_annulus_m2


def payload_from_pressures(
    p_a_Pa: float, p_b_Pa: float, theta2_rad: float, l3_m: float, kin: Kinematics, params: PayloadEstimateParams
) -> float:
    """Basket load, kg, from the lift section's port pressures at measured theta2 and l3.
    ``kin``: the :class:`~awp_console.control.kinematics.Kinematics` (geometry, cylinder areas);
    ``params``: :class:`~awp_console.config.awp.PayloadEstimateParams`."""
    reach = -math.sin(theta2_rad)
    if reach < MIN_REACH:
        raise InputError(
            f"payload from pressure: the boom is at {math.degrees(theta2_rad) + 90:.0f} deg elevation, "
            f"too steep to weigh (its reach is {reach:.2f} of its length)"
        )
    if not l3_m > 0.0:
        raise InputError(f"payload from pressure: l3 {l3_m!r} m must be > 0")
    cyl = kin.machine.hardware.lift_cylinder
    f = cylinder_force_N(p_a_Pa, p_b_Pa, cyl.area_piston_m2, cyl.area_annulus_m2)
    moment_kg_m = f * kin.dl_ab_dtheta2(theta2_rad) / (G_MPS2 * reach)
    return (moment_kg_m - params.boom_moment_kg_m - params.boom_moment_per_l3_kg * l3_m) / l3_m - params.basket_mass_kg


class PayloadEstimator:
    """:func:`payload_from_pressures` on every frame, low-passed over ``params.filter_s``.
    ``update`` returns the estimate (kg) or None while it cannot weigh (no pressures, a stale
    valve status, the cylinder at an end stop, the boom too steep); :attr:`why` says why."""

    def __init__(self, machine: AwpMachine, kin: Kinematics, dt_s: float) -> None:
        p = machine.controller.payload_estimate
        if p is None:
            raise InputError(f"machine {machine.name}: controller.payload_estimate is not set")
        self.params, self.kin = p, kin
        self._alpha = min(1.0, dt_s / p.filter_s)
        cyl = machine.hardware.lift_cylinder
        self._stroke = (cyl.closed_length_m + 1e-3, cyl.closed_length_m + cyl.stroke_m - 1e-3)
        self._stale_s = 3.0 / machine.sensors.valve_status.rate_hz
        self.value: float | None = None
        self.why = "no valve status yet"

    def reset(self) -> None:
        self.value = None

    def update(self, t_s: float, frame: SensorFrame, theta2_rad: float, l3_m: float) -> float | None:
        if len(frame.valves) < 2:
            self._none("no lift valve status")
            return None
        v = frame.valves[1]
        if t_s - v.t_s > self._stale_s:
            self._none("lift valve status stale")
            return None
        lo, hi = self._stroke
        if not lo < frame.l_ab_m.value < hi:
            self._none("lift cylinder at an end stop")
            return None
        try:
            kg = payload_from_pressures(v.p_a_Pa, v.p_b_Pa, theta2_rad, l3_m, self.kin, self.params)
        except InputError as e:
            self._none(str(e))
            return None
        self.value = kg if self.value is None else self.value + (kg - self.value) * self._alpha
        self.why = ""
        return self.value

    def _none(self, why: str) -> None:
        self.value, self.why = None, why
        return None


def describe(estimate_kg: float | None, load_cell_kg: float | None, why: str = "") -> str:
    """One status line: the load cell's reading and the pressure estimate beside it."""
    cell = "n/a" if load_cell_kg is None else f"{load_cell_kg:.0f} kg"
    est = f"{estimate_kg:.0f} kg" if estimate_kg is not None else f"n/a ({why})" if why else "n/a"
    return f"basket load: cell {cell}, from lift pressure {est}"


__all__ = ["PayloadEstimator", "cylinder_force_N", "describe", "payload_from_pressures"]
