"""The Flexible Beam Test Bed twin: segmented beam + hydraulic base actuator, stepped per cycle.

``FbtbPlant(machine, length_m=4.0)``; ``step(xv_V)`` advances one TeleGRIP cycle (1 ms). Default
(consistent) model: the load pressure is a state integrated with the beam (the motor's rotor is the
base shaft), by the exact zero-order hold of the linear part with the valve flow (eq. 9 at the
cycle's start pressure) and the friction held over the cycle; three modes per cycle: coupled,
inside the 8 N m deadband (pressure does not drive the beam), relief open at +-1000 N m (see
:mod:`sim.fbtb_hydraulics`); the flow is taken at the cycle's mean pressure (a predictor step),
and a cycle in which the relief acts is taken in ``RELIEF_SUBSTEPS`` substeps, so a controller
that feeds back the load pressure (it moves P far within one cycle) stays close to the thesis's
RK4 (0.05 % of the peak pressure over the tests' closed-loop move). With ``thesis_code_quirks`` the actuator turns the valve command
and the base's velocity into a torque held over the cycle (the code returns ``Tg[99]`` to
TeleGRIP), then the beam advances by its exact zero-order-hold discretization. ``translate(to_length_m, duration_s)`` starts mass shifting (2 <-> 4 m); masses are
moved in steps every ``mass_update_s`` (0.1 s, thesis section 2.4.2); at each update the joint
angles and rates are kept and the discretization is recomputed. ``state`` is a :class:`FbtbState`
(time, base angle/rate/acceleration, section angles, tip position, torque, pressure, length) for
the experiments and a console to draw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from awp_console.config.fbtb import FbtbMachine
from awp_console.errors import InputError
from awp_console.sim import fbtb_beam
from awp_console.sim.fbtb_hydraulics import Actuator, coupled_rk4_cycle, friction_torque, output_torque, relief_pressure

RELIEF_SUBSTEPS = 10  # substeps of a cycle in which the relief acts


@dataclass(frozen=True)
class FbtbState:
    t_s: float
    theta_rad: float  # base (actuator) angle
    theta_dot_rad_s: float
    theta_ddot_rad_s2: float
    section_angles_rad: tuple[float, ...]  # absolute angle of each section, base first
    tip_xy_m: tuple[float, float]  # platform centroid in the horizontal plane
    torque_Nm: float
    pressure_Pa: float
    length_m: float  # nominal length: 2 + 2 * extension fraction
    platform_radius_m: float
    inertia_length_m: float = 0.0  # the fixed length with this layout's rigid inertia


class FbtbPlant:
    def __init__(self, machine: FbtbMachine, length_m: float = 4.0, theta_rad: float = 0.0):
        self.machine = machine
        self.beam = machine.plant.beam
        self.dt = machine.plant.step_s
        self.hyd = h = machine.plant.hydraulics
        self.actuator = Actuator(h, self.dt)
        self._quirks = h.thesis_code_quirks
        self._c = 4.0 * h.bulk_modulus_Pa / h.total_volume_m3
        self._leak = h.leakage_m3_s_Pa + (h.Kc_m3_s_Pa if h.flow_model == "linear" else 0.0)
        self._plim = relief_pressure(h)
        self._lam = self._lam_of(length_m)
        self._move: tuple[float, float, float, float] | None = None  # (t0, T, lam0, lam1)
        self._platform_s: float | None = None
        self._extending = True
        n = len(self.beam.section_length_m)
        self._n = n
        self.x = np.zeros(2 * n)
        self.x[0] = theta_rad
        self._z = np.zeros(2 * n + 1)  # (q, q', P): the consistent model's state
        self._z[0] = theta_rad
        self.t = 0.0
        self._ticks = 0
        self._update_every = max(1, round(self.beam.mass_update_s / self.dt))
        self._rebuild()
        self._accel = 0.0

    @staticmethod
    def _lam_of(length_m: float) -> float:
        if not 2.0 - 1e-9 <= length_m <= 4.0 + 1e-9:
            raise InputError(f"fbtb: length {length_m} m outside the 2..4 m of mass shifting")
        return (length_m - 2.0) / 2.0

    def translate(self, to_length_m: float, duration_s: float) -> None:
        """Shift mass from the present length to ``to_length_m`` over ``duration_s``, from now."""
        if not duration_s > 0:
            raise InputError(f"fbtb: translation time {duration_s} s must be > 0")
        lam1 = self._lam_of(to_length_m)
        self._extending = lam1 >= self._lam
        self._move = (self.t, duration_s, self._lam, lam1)

    def _rebuild(self) -> None:
        self.layout = fbtb_beam.layout(self.beam, self._lam, self._platform_s, self._extending)
        self.inertia_length_m = fbtb_beam.inertia_length(self.beam, self.layout)
        if self._quirks:
            Ad, Bd = fbtb_beam.discretize(self.beam, self.layout, self.dt)
            self._Ad, self._Bd = Ad, Bd
            self._acc_row, self._acc_gain = fbtb_beam.accel_row(self.beam, self.layout)
            return
        b, lay, h, dt = self.beam, self.layout, self.hyd, self.dt
        self._Pc, self._Gc = fbtb_beam.discretize_coupled(b, lay, h, dt, True, self._leak)
        self._Pf, self._Gf = fbtb_beam.discretize_coupled(b, lay, h, dt, False, self._leak)
        self._fine = None  # the same at dt / RELIEF_SUBSTEPS, made when the relief first acts
        self._acc_row, self._acc_gain = fbtb_beam.motor_accel_row(b, lay, h)
        self._mcK = fbtb_beam.motor_chain(b, lay, h)

    def _update_masses(self) -> None:
        t0, T, lam0, lam1 = self._move
        s = min(1.0, (self.t - t0) / T)
        self._lam = lam0 + (lam1 - lam0) * s
        self._platform_s = s
        self._rebuild()
        if s >= 1.0:
            self._move = None

    def _flow(self, xv: float, p: float) -> float:
        h = self.hyd
        if h.flow_model == "linear":
            return h.Kq_m3_s_V * xv  # - Kc P is in the matrices
        d = h.supply_pressure_Pa - p
        return h.Cv_m3_s_V_Pa05 * xv * math.sqrt(d) if d > 0.0 else 0.0

    def _zoh_cycle(self, z, q: float):
        """One exact-hold cycle from ``z`` with the valve flow ``q`` held: coupled, inside the
        deadband, or with the relief open. A cycle in which the relief acts is taken in
        ``RELIEF_SUBSTEPS`` substeps, so the relief closes (or opens) within a tenth of a cycle."""
        mats = (self._Pc, self._Gc, self._Pf, self._Gf)
        z1, relief = self._zoh_step(z, q, mats)
        if not relief:
            return z1
        if self._fine is None:
            b, lay, h, dt = self.beam, self.layout, self.hyd, self.dt / RELIEF_SUBSTEPS
            self._fine = (
                *fbtb_beam.discretize_coupled(b, lay, h, dt, True, self._leak),
                *fbtb_beam.discretize_coupled(b, lay, h, dt, False, self._leak),
            )
        plim = self._plim
        for _ in range(RELIEF_SUBSTEPS):
            z, _ = self._zoh_step(z, q, self._fine)
            p = z[2 * self._n]
            if p > plim or p < -plim:
                z[2 * self._n] = math.copysign(plim, p)
        return z

    def _zoh_step(self, z, q: float, mats):
        """(new z, whether the relief acted) over one step of the matrices ``mats``."""
        Pc, Gc, Pf, Gf = mats
        n, h = self._n, self.hyd
        p0, w0 = float(z[2 * n]), float(z[n])
        fr = friction_torque(h, w0)
        dm, plim = h.displacement_m3_rad, self._plim
        if abs(p0 * dm) <= h.torque_deadband_Nm:  # static friction holds: no torque on the beam
            z1 = Pf @ z + Gf @ (q, fr)
            if abs(z1[2 * n] * dm) <= h.torque_deadband_Nm:  # else it leaves the deadband: coupled
                return z1, False
        z1 = Pc @ z + Gc @ (q, fr)
        if abs(z1[2 * n]) > plim:  # the relief is open (or opened within the step)
            return Pf @ z + Gf @ (q, math.copysign(h.torque_limit_Nm, z1[2 * n]) + fr), True
        return z1, False

    def _step_consistent(self, xv: float) -> float:
        """One cycle of the consistent model; returns the base torque at the end of the cycle."""
        z, n, h = self._z, self._n, self.hyd
        if h.integrator == "rk4":
            M, C, K = self._mcK
            z = self._z = coupled_rk4_cycle(h, M, C, K, z, xv, self.dt)
        else:
            p0 = float(z[2 * n])
            z1 = self._zoh_cycle(z, self._flow(xv, p0))
            # the flow at the cycle's mean pressure (a pressure loop may move P far within a cycle)
            z = self._zoh_cycle(z, self._flow(xv, 0.5 * (p0 + float(z1[2 * n]))))
            p1, plim = float(z[2 * n]), self._plim
            if p1 > plim or p1 < -plim:
                z[2 * n] = math.copysign(plim, p1)
            self._z = z
        p = float(z[2 * n])
        self.x = z[: 2 * n]
        self.actuator.pressure_Pa = p
        self.actuator.torque_Nm = output_torque(h, p)
        return self.actuator.torque_Nm + friction_torque(h, float(z[n]))

    def step(self, xv_V: float) -> FbtbState:
        """One cycle with valve command ``xv_V`` (volts); returns the new state."""
        if self._quirks:
            x = self.x
            tau = self.actuator.cycle(xv_V, float(x[self._n]))
            self.x = x = self._Ad @ x + self._Bd * tau
        else:
            tau = self._step_consistent(xv_V)
            x = self.x
        self.t = (self._ticks + 1) * self.dt
        self._ticks += 1
        self._accel = float(self._acc_row @ x) + self._acc_gain * tau
        if self._move is not None and self._ticks % self._update_every == 0:
            self._update_masses()
        return self.state_light()

    def state_light(self) -> tuple[float, float, float, float]:
        """(t, theta, theta_dot, theta_ddot) without building the full state (fast loops)."""
        return self.t, float(self.x[0]), float(self.x[self._n]), self._accel

    @property
    def length_m(self) -> float:
        return 2.0 + 2.0 * self._lam

    @property
    def state(self) -> FbtbState:
        q = [float(v) for v in self.x[: self._n]]
        angles, psi = [], 0.0
        for v in q:
            psi += v
            angles.append(psi)
        radii = fbtb_beam.joint_radii(self.beam)
        r = self.layout.platform_radius_m
        xs = ys = 0.0
        for k, (a, L, ang) in enumerate(zip(radii, self.beam.section_length_m, angles)):
            last = k == self._n - 1 or radii[k + 1] > r
            seg = (r - a) if last else L
            xs += seg * math.cos(ang)
            ys += seg * math.sin(ang)
            if last:
                break
        return FbtbState(
            self.t,
            q[0],
            float(self.x[self._n]),
            self._accel,
            tuple(angles),
            (xs, ys),
            self.actuator.torque_Nm,
            self.actuator.pressure_Pa,
            self.length_m,
            r,
            self.inertia_length_m,
        )
