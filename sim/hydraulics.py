"""Hydraulics of the twin: flow-demand valve sections, cylinders, motors, oil-column stiffness.

The valves are Ultronics-like flow-demand sections (paper section II): an inner spool loop (a
2nd-order lag whose -3 dB point is the file's bandwidth), a deadband on the demand, the maximum
flow, and pressure compensation that keeps the flow independent of load until the compensator
runs out of margin. All functions are plain-float and pure so that the plant's step can inline
their coefficients; the spool lag is discretised exactly (zero-order hold) once per step size.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass


def spool_natural_frequency(bandwidth_hz: float, zeta: float) -> float:
    """omega_n (rad/s) of a 2nd-order lag whose |G(j 2 pi f_bw)| = 1/sqrt(2)."""
    a = 1.0 - 2.0 * zeta * zeta
    return 2.0 * math.pi * bandwidth_hz / math.sqrt(a + math.sqrt(a * a + 1.0))


@dataclass(frozen=True)
class SpoolZoh:
    """Exact ZOH transition of y'' = wn^2 (u - y) - 2 zeta wn y' over one step:
    (y, v) <- (a11 y + a12 v + b1 u, a21 y + a22 v + b2 u)."""

    a11: float
    a12: float
    a21: float
    a22: float
    b1: float
    b2: float

    @classmethod
    def build(cls, bandwidth_hz: float, zeta: float, dt: float) -> SpoolZoh:
        return cls(*_spool_zoh(float(bandwidth_hz), float(zeta), float(dt)))


@functools.lru_cache(maxsize=32)
def _spool_zoh(bandwidth_hz: float, zeta: float, dt: float) -> tuple[float, ...]:
    """SpoolZoh's coefficients, cached: every plant a process builds (a shaping case, a
    classroom station) has the same valves and step, and expm was 40 % of building one."""
    import numpy as np
    import scipy.linalg

    wn = spool_natural_frequency(bandwidth_hz, zeta)
    A = np.array([[0.0, 1.0, 0.0], [-wn * wn, -2 * zeta * wn, wn * wn], [0.0, 0.0, 0.0]])
    E = scipy.linalg.expm(A * dt)
    return float(E[0, 0]), float(E[0, 1]), float(E[1, 0]), float(E[1, 1]), float(E[0, 2]), float(E[1, 2])


def deadband(u: float, band: float) -> float:
    """Demand fraction after the valve's deadband: |u| <= band gives no flow."""
    return 0.0 if -band <= u <= band else u


def compensator_factor(dp_available: float, margin: float) -> float:
    """Fraction of the metered flow delivered: 1 while the compensator has its margin, then the
    orifice law sqrt(dp/margin) down to 0 when the load pressure reaches supply."""
    if dp_available >= margin:
        return 1.0
    if dp_available <= 0.0:
        return 0.0
    return math.sqrt(dp_available / margin)


def stroke_increment(y0: float, y1: float, dt: float, gain_pos: float, gain_neg: float) -> float:
    """Displacement over a step whose flow fraction goes linearly from y0 to y1; the motion gain
    (m or rad per unit flow fraction and second) differs by direction (piston / annulus area).
    A reversal inside the step is split at the zero crossing."""
    if y0 >= 0.0 and y1 >= 0.0:
        return 0.5 * dt * (y0 + y1) * gain_pos
    if y0 <= 0.0 and y1 <= 0.0:
        return 0.5 * dt * (y0 + y1) * gain_neg
    tz = y0 / (y0 - y1)  # fraction of the step before the crossing
    g0, g1 = (gain_pos, gain_neg) if y0 > 0.0 else (gain_neg, gain_pos)
    return 0.5 * dt * (tz * y0 * g0 + (1.0 - tz) * y1 * g1)


def cylinder_stiffness(
    bulk_modulus: float, area_piston: float, area_annulus: float, stroke_pos: float, stroke: float, line_volume: float
) -> float:
    """Axial stiffness of the two trapped oil columns, N/m: beta (A_p^2/V_p + A_a^2/V_a)."""
    vp = area_piston * stroke_pos + line_volume
    va = area_annulus * (stroke - stroke_pos) + line_volume
    return bulk_modulus * (area_piston**2 / vp + area_annulus**2 / va)


def motor_stiffness(bulk_modulus: float, flow_per_rad: float, volume_per_side: float) -> float:
    """Torsional stiffness at the driven joint of a motor + gear, N m/rad:
    beta * (D N)^2 * 2 / V (both sides trapped), D N = flow per joint radian."""
    return 2.0 * bulk_modulus * flow_per_rad**2 / volume_per_side


def series(*k: float) -> float:
    """Springs in series."""
    return 1.0 / sum(1.0 / v for v in k)
