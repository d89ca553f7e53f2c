"""Axis control (paper eq. 13): velocity feedforward + PI per actuator, flow out.

The gains are in velocity units (``AxisGains``): the requested actuator velocity is
``v = kf*ydot_d + kp*e + ki*int(e)`` and the flow demand is ``q = A_dir * v``, where ``A_dir`` is the
flow per unit of motion in the direction of ``v`` (piston or annulus area for a cylinder,
displacement*gear for a motor). So the flow gains differ by direction by the area ratio, as the
paper notes below eq. 13, with one tuning per axis.

Anti-windup: the integral is clamped to ``integral_limit`` and is not integrated further while
the flow saturates in the direction the error pushes (conditional integration).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from awp_console.config.awp import AxisGains


@dataclass(frozen=True, slots=True)
class AxisDrive:
    """Flow per unit of actuator motion in each direction, and the valve's flow limit."""

    flow_per_unit_pos: float  # m^3 per m (cylinder extending) or per rad (motor, positive)
    flow_per_unit_neg: float  # retracting / negative rotation
    max_flow_m3s: float

    def flow(self, v: float) -> float:
        """Flow for actuator velocity ``v`` (m/s or rad/s), unsaturated."""
        return v * (self.flow_per_unit_pos if v >= 0.0 else self.flow_per_unit_neg)

    def velocity(self, q: float) -> float:
        """Inverse of :meth:`flow`."""
        return q / (self.flow_per_unit_pos if q >= 0.0 else self.flow_per_unit_neg)


class AxisController:
    """One actuator's eq. 13 loop at a fixed tick ``dt_s``.

    Its state (integral, saturated, q) lives in ``state[offset:offset + 3]``: its own list, or
    the controller's array shared with the compiled motion path
    (:mod:`awp_console.control.motion_kernel`, which runs this step's operations)."""

    __slots__ = ("gains", "drive", "dt_s", "_s", "_o", "_k")

    def __init__(self, gains: AxisGains, drive: AxisDrive, dt_s: float, state: Any = None, offset: int = 0):
        self.gains = gains
        self.drive = drive
        self.dt_s = dt_s
        self._s: Any = [0.0, 0.0, 0.0] if state is None else state
        self._o = offset if state is not None else 0
        self.reset()
        # the tick's constants, read once per tick
        self._k = (
            dt_s,
            gains.integral_limit,
            gains.kf,
            gains.kp_per_s,
            gains.ki_per_s2,
            drive.flow_per_unit_pos,
            drive.flow_per_unit_neg,
            drive.max_flow_m3s,
        )

    @property
    def integral(self) -> float:
        return float(self._s[self._o])

    @property
    def saturated(self) -> bool:
        return bool(self._s[self._o + 1])

    @property
    def q(self) -> float:
        """The last flow demand, m^3/s."""
        return float(self._s[self._o + 2])

    def reset(self) -> None:
        s, o = self._s, self._o
        s[o] = s[o + 1] = s[o + 2] = 0.0

    def step(self, y_d: float, ydot_d: float, y_a: float) -> float:
        """Flow demand q_n (m^3/s) for desired position/velocity and the measurement (eq. 13)."""
        dt, lim, kf, kp, ki, a_pos, a_neg, qmax = self._k
        s, o = self._s, self._o
        e = y_d - y_a
        # conditional integration: hold the integral while saturated in the error's direction
        if not (s[o + 1] and e * s[o + 2] > 0.0):
            integral = float(s[o]) + e * dt
            s[o] = lim if integral > lim else -lim if integral < -lim else integral
        v = kf * ydot_d + kp * e + ki * float(s[o])
        q = v * (a_pos if v >= 0.0 else a_neg)  # AxisDrive.flow written out
        if q > qmax:
            s[o + 1] = 1.0
            q = qmax
        elif q < -qmax:
            s[o + 1] = 1.0
            q = -qmax
        else:
            s[o + 1] = 0.0
        s[o + 2] = q
        return q
