"""The test bed's servo valve and rotary actuator: thesis eqs. 9-22 and section 3.3, in SI.

Two models; the machine file's ``hydraulics.thesis_code_quirks`` picks one.

The default (``false``): the thesis's EQUATIONS, physically consistent. The load pressure is a
state carried from cycle to cycle (eq. 11); the motor's rotor is the beam's base shaft, so the
motor velocity in eq. 11 is the base's velocity as it evolves within the cycle, eq. 12's Jm and
Bm + Cd Dm mu act on the base, and the beam is the motor's load. Friction opposes motion: the
thesis's section 3.3 Coulomb friction of the test bed's actuator (8 N m: zero torque below it at
rest, the deadband, and ``coulomb_friction_Nm`` against the motion when moving, regularized
below 1e-3 rad/s). The +-1000 N m saturation is a cross-port relief: the pressure is held at
+-1000 N m / Dm. At rest with the valve closed nothing moves: dP/dt = 0, no torque. eq. 12's
``Dm Cf Ps`` (1845 N m, 1.8 times the torque limit: on the shaft it would lock the beam) is not
used; in the code it only ever reached the flow through the quirk below. The plant
(:mod:`sim.fbtb`) integrates this by the exact zero-order hold of the linear part with the
valve flow held over the cycle (:func:`sim.fbtb_beam.discretize_coupled`);
:func:`coupled_rk4_cycle` is the thesis's RK4 at 1e-5 s of the same equations, the reference the
tests compare it with (within 1 %).

``thesis_code_quirks: true`` reproduces the thesis's CODE: what it does in one 1 ms TeleGRIP cycle
(``hydraulic_model``):
- the load pressure starts from ``PL[0] = 0`` at every call (no pressure memory), and eqs. 11-12
  are integrated by RK4 at 1e-5 s, 100 substeps;
- the motor velocity is the joint's velocity at the start of the cycle. Eq. 12's stage
  increments (``kthtdot``) enter the pressure stages (eqs. 15-20) but the velocity is never
  advanced: in effect the flow sees ``w0 + (h/2) * theta_m''`` with h the RK4 step;
- ``aa = sign(w0)`` with ``aa = 1`` at rest, and the Coulomb term ``Dm aa Cf Ps`` of eqs. 14-20
  (eq. 12 as printed drops ``Cf Ps``);
- torque ``Tg = PL Dm`` (eq. 22) is zero below 8 N m and clamped to +-1000 N m. The code returns
  ``Tg[99]``, after 99 of the 100 substeps; we return the pressure at the end of the cycle.
So the actuator is an algebraic torque source, about 42.8 N m/V - 689 N m s/rad * w, plus the
stage-velocity term: with aa = sign(w0) the Coulomb term enters the flow as a velocity
``-(h/2) Dm Cf Ps aa / Jm`` = -0.034 rad/s * aa, i.e. +23 N m IN the direction of motion at 0 V
(an anti-friction below ~0.034 rad/s), which drives self-sustained end oscillations. Not the
twin's default for that reason, but the model the thesis's Tables 1-2 came from: the
fbtb-table experiments reproduce them with it (``--model thesis-code``, their default, with the
controller fit ``controller.fits.thesis_code``).

:func:`rk4_cycle` is that scheme, step for step. :func:`fast_cycle` integrates the same effective
ODE (``dP/dt = 4 beta/Vt (Q - Dm (w0 + ~h/2 a(P)) - Ctm P)``) with four RK4 steps per cycle; the
tests show it within 1e-4 of :func:`rk4_cycle` (the issue asks 1 %), 25 times cheaper.
All functions take and return plain floats.
"""

from __future__ import annotations

import math

from awp_console.config.fbtb import Hydraulics


def load_flow(h: Hydraulics, xv: float, p: float) -> float:
    """Q_L of eq. 9 (orifice, zero once P_L >= P_s as in the code) or eq. 10 (linearized)."""
    if h.flow_model == "linear":
        return h.Kq_m3_s_V * xv - h.Kc_m3_s_Pa * p
    d = h.supply_pressure_Pa - p
    return h.Cv_m3_s_V_Pa05 * xv * math.sqrt(d) if d > 0.0 else 0.0


def motor_accel(h: Hydraulics, p: float, w: float, aa: float) -> float:
    """theta_m'' of eqs. 12/14: (Dm (P - aa Cf Ps) - (Bm + Cd Dm mu) w) / Jm."""
    b = h.motor_damping_Nms_rad + h.motor_extra_damping_Nms_rad
    return (
        h.displacement_m3_rad * (p - aa * h.coulomb_coefficient * h.supply_pressure_Pa) - b * w
    ) / h.motor_inertia_kg_m2


def pressure_rate(h: Hydraulics, xv: float, p: float, w: float) -> float:
    """dP_L/dt of eq. 11."""
    c = 4.0 * h.bulk_modulus_Pa / h.total_volume_m3
    return c * (load_flow(h, xv, p) - h.displacement_m3_rad * w - h.leakage_m3_s_Pa * p)


def _sign(w: float) -> float:
    return -1.0 if w < 0.0 else 1.0  # the code: aa = 1 when theta_m_dot == 0


def rk4_cycle(h: Hydraulics, p0: float, w0: float, xv: float, cycle_s: float) -> float:
    """Load pressure after one cycle by the thesis's RK4 (eqs. 13-21), velocity held at w0."""
    dt = h.rk4_step_s
    n = round(cycle_s / dt)
    aa = _sign(w0)
    p = p0
    for _ in range(n):
        kp1 = pressure_rate(h, xv, p, w0) * dt
        kw1 = motor_accel(h, p, w0, aa) * dt
        kp2 = pressure_rate(h, xv, p + 0.5 * kp1, w0 + 0.5 * kw1) * dt
        kw2 = motor_accel(h, p + 0.5 * kp1, w0 + 0.5 * kw1, aa) * dt
        kp3 = pressure_rate(h, xv, p + 0.5 * kp2, w0 + 0.5 * kw2) * dt
        kw3 = motor_accel(h, p + 0.5 * kp2, w0 + 0.5 * kw2, aa) * dt
        kp4 = pressure_rate(h, xv, p + kp3, w0 + kw3) * dt
        p += (kp1 + 2.0 * kp2 + 2.0 * kp3 + kp4) / 6.0  # eq. 21
    return p


def fast_cycle(h: Hydraulics, p0: float, w0: float, xv: float, cycle_s: float, steps: int = 4) -> float:
    """The same cycle as :func:`rk4_cycle`, integrating its effective pressure ODE coarsely."""
    aa = _sign(w0)
    dt_rk = h.rk4_step_s
    # velocity seen by the stages: w0 + (kw1 + kw2 + kw3) / 6, where kw2, kw3 start from
    # w0 + kw/2 (eqs. 16, 18): factor (3 - 2 eps + eps^2) / 6 with eps = (h/2)(Bm + Cd Dm mu)/Jm
    eps = 0.5 * dt_rk * (h.motor_damping_Nms_rad + h.motor_extra_damping_Nms_rad) / h.motor_inertia_kg_m2
    gain = dt_rk * (3.0 - 2.0 * eps + eps * eps) / 6.0

    def f(p: float) -> float:
        return pressure_rate(h, xv, p, w0 + gain * motor_accel(h, p, w0, aa))

    dt = cycle_s / steps
    p = p0
    for _ in range(steps):
        k1 = f(p)
        k2 = f(p + 0.5 * dt * k1)
        k3 = f(p + 0.5 * dt * k2)
        k4 = f(p + dt * k3)
        p += dt * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
    return p


def output_torque(h: Hydraulics, p: float) -> float:
    """Eq. 22 with section 3.3: zero below the 8 N m deadband, saturated at +-1000 N m."""
    tau = p * h.displacement_m3_rad
    if -h.torque_deadband_Nm <= tau <= h.torque_deadband_Nm:
        return 0.0
    lim = h.torque_limit_Nm
    return lim if tau > lim else -lim if tau < -lim else tau


def friction_torque(h: Hydraulics, w: float) -> float:
    """Coulomb friction on the shaft, opposing motion (regularized below 1e-3 rad/s)."""
    f = h.coulomb_friction_Nm
    s = w / 1e-3
    return -f * (1.0 if s > 1.0 else -1.0 if s < -1.0 else s)


def relief_pressure(h: Hydraulics) -> float:
    """The +-1000 N m saturation as a cross-port relief: |P_L| <= torque_limit / Dm."""
    return h.torque_limit_Nm / h.displacement_m3_rad


def base_torque(h: Hydraulics, p: float, w: float) -> float:
    """Torque on the base shaft: eq. 22 with the deadband (static friction) and friction."""
    return output_torque(h, p) + friction_torque(h, w)


def coupled_rk4_cycle(h: Hydraulics, M, C, K, z, xv: float, cycle_s: float, step_s: float | None = None):
    """Reference: the consistent model (eqs. 9, 11, 12 with the beam as the load) over one cycle by
    RK4 at the thesis's 1e-5 s, every nonlinearity (orifice flow, deadband, friction sign, relief)
    evaluated at every stage. ``z = (q, q', P)`` as a list/array; returns the new z (numpy)."""
    import numpy as np

    n = M.shape[0]
    Minv = np.linalg.inv(M)
    c = 4.0 * h.bulk_modulus_Pa / h.total_volume_m3
    dm = h.displacement_m3_rad
    plim = relief_pressure(h)

    def f(z):
        q, qd, p = z[:n], z[n : 2 * n], z[2 * n]
        tau = base_torque(h, p, qd[0])
        qdd = Minv @ (-K @ q - C @ qd)
        qdd = qdd + Minv[:, 0] * tau
        dp = c * (load_flow(h, xv, p) - dm * qd[0] - h.leakage_m3_s_Pa * p)
        if (p >= plim and dp > 0.0) or (p <= -plim and dp < 0.0):
            dp = 0.0  # relief open
        return np.concatenate([qd, qdd, [dp]])

    dt = step_s or h.rk4_step_s
    z = np.array(z, dtype=float)
    for _ in range(round(cycle_s / dt)):
        k1 = f(z)
        k2 = f(z + 0.5 * dt * k1)
        k3 = f(z + 0.5 * dt * k2)
        k4 = f(z + dt * k3)
        z = z + dt * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        z[2 * n] = min(plim, max(-plim, z[2 * n]))
    return z


class Actuator:
    """The base actuator's output as the plant and controller see it (torque, pressure).

    With ``thesis_code_quirks`` its :meth:`cycle` is the code's per-call model (torque held over
    the cycle); in the consistent model the plant integrates the pressure with the beam and
    writes ``pressure_Pa`` / ``torque_Nm`` here."""

    def __init__(self, h: Hydraulics, cycle_s: float):
        self.h = h
        self.cycle_s = cycle_s
        self.pressure_Pa = 0.0
        self.torque_Nm = 0.0
        self._integrate = rk4_cycle if h.integrator == "rk4" else fast_cycle

    def cycle(self, xv: float, w: float) -> float:
        p0 = 0.0  # the code: PL[0] = 0 at every call
        self.pressure_Pa = self._integrate(self.h, p0, w, xv, self.cycle_s)
        self.torque_Nm = output_torque(self.h, self.pressure_Pa)
        return self.torque_Nm
