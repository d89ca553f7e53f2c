"""The digital twin of the 24 m AWP: hydraulics -> rigid joints -> flexible boom -> sensors.

Public API (used by :class:`awp_console.link.twin.TwinLink`, the CAN vehicle node and scripts)::

    plant = AwpPlant(machine, initial=None, payload_kg=None, seed=None)
    plant.set_demands(ValveDemands(...))   # flow demands, m^3/s, held until the next call
    plant.step(dt_s)                       # advance by dt_s in whole plant.step_s substeps
    plant.sensor_frame() -> SensorFrame    # what the ECU sees (accel samples since last call)
    plant.truth() -> Truth                 # ground truth, for experiments and the console only
    plant.set_payload(kg); plant.reset(joints=None, payload_kg=None)

Model (one fixed step ``plant.step_s``):
- valves: spool lag discretised exactly per step, deadband, saturation at max flow, pressure
  compensation (flow independent of load until the compensator loses its margin);
- actuators: flow-driven (the valves are flow-demand sections), piston/annulus areas by
  direction with a reversal inside a step split at the zero crossing, end stops;
- boom: one dominant mode per plane (lift, slew) with omega, zeta, participation, static
  deflection and root compliance read from :mod:`sim.modal_table` every ``modal_refresh_s``;
  the modal oscillator is integrated exactly (ZOH) per step, forced by the joint's rigid
  angular acceleration; its equilibrium is the static deflection under gravity;
- sensors: lasers on the cylinder lengths (they include the oil compression), encoders,
  tip accelerometer (second difference of the true tip position over its sample period).

Conventions (docs/interfaces.md): theta2 from the vertical, r = -l3 sin(theta2), z = l3 cos(theta2);
the lift-plane deflection is along d(tip)/d(theta2), the slew-plane one along d(tip)/d(theta1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from awp_console.errors import InputError
from awp_console.link.signals import Reading, SensorFrame, ValveDemands, ValveStatus
from awp_console.sim.hydraulics import SpoolZoh, compensator_factor, deadband, stroke_increment
from awp_console.sim.lift_geometry import LiftGeometry
from awp_console.sim.modal_table import modal_table
from awp_console.sim.sensors import AccelChannel, Channel, refill_normals

G = 9.80665  # standard gravity, m/s^2


@dataclass(frozen=True, slots=True)
class PlantJoints:
    """Joint values (rad, m): the plant's own, duck-compatible with control.kinematics.Joints."""

    theta1: float
    theta2: float
    l3: float
    theta5: float


@dataclass(frozen=True, slots=True)
class Truth:
    """Ground truth at ``t_s``. Never given to the controller."""

    t_s: float
    joints: PlantJoints  # rigid joints (from the oil volumes, without compliance)
    tip: tuple[float, float, float]  # true tip (O5) in frame O0, with deflection and vibration, m
    tip_rigid: tuple[float, float, float]  # tip of the rigid boom at `joints`, m
    phi: float  # basket heading theta1 + theta5, rad
    deflection_lift_m: float  # tip displacement along d tip/d theta2 (negative = sag)
    deflection_slew_m: float  # tip displacement along d tip/d theta1
    static_deflection_lift_m: float  # the equilibrium part (gravity)
    omega_lift: float  # dominant mode now, rad/s
    zeta_lift: float
    omega_slew: float
    zeta_slew: float
    payload_kg: float
    overload: bool  # payload above the rated load
    valve_flows_m3s: tuple[float, float, float, float]  # delivered, AXES order
    pressures_Pa: tuple[tuple[float, float], ...]  # (p_a, p_b) per valve, AXES order
    l_ab_m: float  # true lift-cylinder length (with oil compression)
    tele_stroke_m: float
    tip_accel_mps2: tuple[float, float, float]  # basket frame, gravity removed, noise-free
    at_stop: tuple[bool, bool, bool, bool]  # actuator at an end stop, AXES order


class AwpPlant:
    """The 24 m AWP twin. See the module docstring for the API and the model."""

    def __init__(self, machine, *, initial=None, payload_kg: float | None = None, seed: int | None = None):
        p = machine.plant
        self.machine = machine
        self.dt = p.step_s
        self.seed = p.seed if seed is None else int(seed)
        self.geom = LiftGeometry.from_machine(machine)
        self.table = modal_table(machine)
        hw = machine.hardware
        lc, tc = hw.lift_cylinder, hw.tele_cylinder
        self.rated_kg = machine.rated_payload_kg
        self.max_payload_kg = 1.2 * machine.rated_payload_kg
        self.l3_ret = machine.geometry.l3_retracted_m
        self.tele_ratio = machine.geometry.tele_ratio
        self.L01 = machine.geometry.L_O0O1_m
        v = hw.valves
        self.qmax = (v.slew.max_flow_m3s, v.lift.max_flow_m3s, v.tele.max_flow_m3s, v.yaw.max_flow_m3s)
        fs, fy = hw.slew_drive.flow_per_rad_m3, hw.yaw_drive.flow_per_rad_m3
        # motion per unit flow fraction and second: (positive, negative) direction
        self.gains = ((self.qmax[0] / fs, self.qmax[0] / fs),
                      (self.qmax[1] / lc.area_piston_m2, self.qmax[1] / lc.area_annulus_m2),
                      (self.qmax[2] / tc.area_piston_m2, self.qmax[2] / tc.area_annulus_m2),
                      (self.qmax[3] / fy, self.qmax[3] / fy))
        self.area = ((fs, fs), (lc.area_piston_m2, lc.area_annulus_m2),
                     (tc.area_piston_m2, tc.area_annulus_m2), (fy, fy))
        jl = machine.limits.joints
        self.stops = ((math.radians(jl.theta1_deg.min), math.radians(jl.theta1_deg.max)),
                      (lc.closed_length_m, lc.closed_length_m + lc.stroke_m),
                      (0.0, tc.stroke_m),
                      (math.radians(jl.theta5_deg.min), math.radians(jl.theta5_deg.max)))
        (self._area00, _), (self._area10, self._area11), (self._area20, self._area21), _ = self.area
        self._stop_band = tuple((lo + 1e-12, hi - 1e-12) for lo, hi in self.stops)  # at a stop, for the refresh
        vd = p.valves
        self.spool = SpoolZoh.build(vd.bandwidth_hz, vd.damping, self.dt)
        self.deadband = vd.deadband_frac
        self.ps = vd.supply_pressure_Pa
        self.margin = vd.compensator_margin_Pa
        self.refresh_every = max(1, round(p.modal_refresh_s / self.dt))
        # masses for the telescope load: stage k moves k times the cylinder (tele_ratio = n-1)
        secs = p.boom.sections
        self.tele_mass_moment = sum(k * s.length_m * s.mass_per_length_kg_m for k, s in enumerate(secs))
        self.tele_tip_stage = len(secs) - 1
        self.basket_kg = p.boom.basket_mass_kg
        self._initial = initial
        self._payload0 = self.rated_kg if payload_kg is None else payload_kg
        self.reset(initial, self._payload0)

    # -- set-up ---------------------------------------------------------------------------
    def _start_joints(self, joints) -> PlantJoints:
        if joints is None:
            sp = self.machine.plant.start_pose
            return PlantJoints(math.radians(sp.theta1_deg), math.radians(sp.theta2_deg), sp.l3_m,
                               math.radians(sp.theta5_deg))
        try:
            j = PlantJoints(float(joints.theta1), float(joints.theta2), float(joints.l3), float(joints.theta5))
        except AttributeError:
            raise InputError("initial joints need theta1, theta2, l3, theta5 attributes") from None
        s = self.stops
        checks = (("theta1", j.theta1, s[0]), ("l_AB", self.geom.l_ab(j.theta2), s[1]),
                  ("tele stroke", (j.l3 - self.l3_ret) / self.tele_ratio, s[2]), ("theta5", j.theta5, s[3]))
        for name, val, (lo, hi) in checks:
            if not lo - 1e-9 <= val <= hi + 1e-9:
                raise InputError(f"initial {name} = {val:.4g} outside the machine's travel [{lo:.4g}, {hi:.4g}]")
        return j

    def reset(self, joints=None, payload_kg: float | None = None) -> None:
        """Back to rest at ``joints`` (None: the machine file's start pose), boom at static
        equilibrium, valves closed, time 0, noise streams restarted."""
        j = self._start_joints(joints)
        self.n = 0
        self.t_s = 0.0
        self.u = [0.0, 0.0, 0.0, 0.0]
        self.y = [0.0, 0.0, 0.0, 0.0]
        self.yv = [0.0, 0.0, 0.0, 0.0]
        self.pos = [j.theta1, self.geom.l_ab(j.theta2), (j.l3 - self.l3_ret) / self.tele_ratio, j.theta5]
        self.comp = [(1.0, 1.0)] * 4
        self.press = [(0.0, 0.0)] * 4
        self.at_stop = [False] * 4
        self.th2 = j.theta2
        self.th2_hist = (j.theta2, j.theta2)
        self.th1_hist = (j.theta1, j.theta1)
        self.qL = self.vL = self.qS = self.vS = 0.0
        self.set_payload(self._payload0 if payload_kg is None else payload_kg, _reset=True)
        self._refresh()
        self.qL, self.vL = self.qsL, 0.0
        self.qS, self.vS = 0.0, 0.0
        self._refresh()
        self._make_sensors()

    def _make_sensors(self) -> None:
        s, dt, seed = self.machine.sensors, self.dt, self.seed * 1000
        self.s_lift = Channel(s.lift_laser, dt, seed + 1, "sensors.lift_laser", self._l_ab_true())
        self.s_tele = Channel(s.tele_laser, dt, seed + 2, "sensors.tele_laser", self.pos[2])
        self.s_slew = Channel(s.slew_encoder, dt, seed + 3, "sensors.slew_encoder", self.pos[0])
        self.s_yaw = Channel(s.yaw_encoder, dt, seed + 4, "sensors.yaw_encoder", self.pos[3])
        self.s_acc = AccelChannel(s.tip_accelerometer, dt, seed + 5, "sensors.tip_accelerometer", pose=self.pos)
        self.s_valve = [Channel(s.valve_status, dt, seed + 10 + i, "sensors.valve_status") for i in range(4)]
        ps = self.machine.plant.pressure_sensor
        self.p_noise, self.p_lsb = ps.noise_std, ps.quantization
        self.s_load = Channel(self.machine.plant.load_cell, dt, seed + 6, "plant.load_cell", self.payload_kg)
        self.valve_latest: tuple[ValveStatus, ...] = tuple(ValveStatus(0.0, 0.0, 0.0) for _ in range(4))
        self.valve_pending: list = []
        self._polled = (self.s_slew, self.s_lift, self.s_tele, self.s_yaw)
        self.acc_hist = [self._tip_world()] * 2
        h = self.s_acc.every * self.dt
        self._acc_lag, self._acc_k = h, 1.0 / (h * h)
        self._sample_all()

    def set_payload(self, kg: float, *, _reset: bool = False) -> None:
        """Basket load, kg: 0 .. 120 % of the rated load (beyond rated, the overload alarm)."""
        kg = float(kg)
        if not (0.0 <= kg <= self.max_payload_kg + 1e-9):
            raise InputError(f"payload {kg:g} kg outside 0 .. {self.max_payload_kg:g} kg "
                             f"(120 % of the rated {self.rated_kg:g} kg)")
        self.payload_kg = kg
        self.slice = self.table.at_payload(kg)
        self._modal_l3 = self._modal_th2 = None  # the modal part of the refresh is stale
        if not _reset:
            self._refresh()

    def set_demands(self, d: ValveDemands) -> None:
        """Hold these flow demands (m^3/s, signed) until the next call."""
        db, qm = self.deadband, self.qmax
        out = []
        for q, m in zip((d.slew_m3s, d.lift_m3s, d.tele_m3s, d.yaw_m3s), qm):
            f = float(q) / m  # a numpy scalar demand would slow the whole step (docs/design.md 8)
            f = 1.0 if f > 1.0 else -1.0 if f < -1.0 else f
            out.append(deadband(f, db))
        self.u = out

    # -- the modal refresh (every modal_refresh_s) ----------------------------------------
    def _refresh(self) -> None:
        pos = self.pos
        l3 = self.l3_ret + self.tele_ratio * pos[2]
        th2 = self.th2
        if l3 != self._modal_l3 or th2 != self._modal_th2:
            self._refresh_modal(l3, th2)
        # Port pressures. The static (gravity) loads set the compensators' margin; the dynamic
        # part from the modal root moment is reported (clipped at relief) but does not feed back
        # into the flow: the flow-driven actuator model has no rigid-body inertia to balance it.
        static = self._static
        f = self._mS * self.qS / self._area00  # port pressures (p_a, p_b) holding force f
        d0 = (f / 1.0, 0.0) if f >= 0.0 else (0.0, -f / 1.0)
        f = -self._mL * self.qL / self.lever
        d1 = (f / self._area10, 0.0) if f >= 0.0 else (0.0, -f / self._area11)
        ps = self.ps
        y = self.y
        b = self._stop_band
        if (b[0][0] < pos[0] < b[0][1] and b[1][0] < pos[1] < b[1][1] and b[2][0] < pos[2] < b[2][1]
                and b[3][0] < pos[3] < b[3][1]):  # no actuator at a stop (the common case)
            self.press = [(ps if ps < d0[0] else d0[0], ps if ps < d0[1] else d0[1]),
                          (ps if ps < d1[0] else d1[0], ps if ps < d1[1] else d1[1]),
                          self._press2, (0.0, 0.0)]
            self.comp = list(self._comp_free)
            return
        comp, press = None, []
        for i, (da, db) in enumerate((d0, d1, static[2], (0.0, 0.0))):
            x = pos[i]
            lo, hi = self._stop_band[i]
            hit_hi = x >= hi and y[i] > 0.0
            hit_lo = x <= lo and y[i] < 0.0
            if hit_hi or hit_lo:
                pa, pb = static[i]
                if hit_hi:
                    pa = da = ps  # pushing on the stop: relief pressure
                if hit_lo:
                    pb = db = ps
                if comp is None:
                    comp = list(self._comp_free)
                comp[i] = (compensator_factor(ps - pa, self.margin), compensator_factor(ps - pb, self.margin))
            press.append((ps if ps < da else da, ps if ps < db else db))  # min(d, ps)
        self.press = press
        self.comp = list(self._comp_free) if comp is None else comp

    def _refresh_modal(self, l3: float, th2: float) -> None:
        """The part of the refresh that depends only on (l3, theta2) and the payload: the
        modal-table lookup (PayloadSlice.lookup, fields inline), the oscillators' exact ZOH transition, the lever
        arm (LiftGeometry.dl_ab_dtheta2) and the static loads, inlined with the same arithmetic."""
        sl = self.slice
        i, j, w00, w01, w10, w11 = sl.cell(l3, th2)
        r0, r1 = sl.lift[i], sl.lift[i + 1]
        a, b, c, d = r0[j], r0[j + 1], r1[j], r1[j + 1]
        wL = w00 * a[0] + w01 * b[0] + w10 * c[0] + w11 * d[0]
        zL = w00 * a[1] + w01 * b[1] + w10 * c[1] + w11 * d[1]
        gL = w00 * a[2] + w01 * b[2] + w10 * c[2] + w11 * d[2]
        qsg = w00 * a[3] + w01 * b[3] + w10 * c[3] + w11 * d[3]
        jL = w00 * a[4] + w01 * b[4] + w10 * c[4] + w11 * d[4]
        mL = w00 * a[5] + w01 * b[5] + w10 * c[5] + w11 * d[5]
        r0, r1 = sl.slew[i], sl.slew[i + 1]
        a, b, c, d = r0[j], r0[j + 1], r1[j], r1[j + 1]
        wS = w00 * a[0] + w01 * b[0] + w10 * c[0] + w11 * d[0]
        zS = w00 * a[1] + w01 * b[1] + w10 * c[1] + w11 * d[1]
        gS = w00 * a[2] + w01 * b[2] + w10 * c[2] + w11 * d[2]
        jS = w00 * a[4] + w01 * b[4] + w10 * c[4] + w11 * d[4]
        mS = w00 * a[5] + w01 * b[5] + w10 * c[5] + w11 * d[5]
        self.mode = (wL, zL, wS, zS)
        self.gamL, self.gamS = gL / (wL * wL), gS / (wS * wS)
        sin, cos, sqrt, exp = math.sin, math.cos, math.sqrt, math.exp
        self.qsL = qsL = qsg * G * sin(th2)  # g . n_lift = g sin(theta2) (eq. 9's sin theta2)
        self.jL, self.jS = jL, jS
        self._mL, self._mS = mL, mS
        g = self.geom
        a, b, ang = g.L_AO1, g.L_BO1, g.offset - th2
        self.lever = lever = -a * b * sin(ang) / sqrt(a * a + b * b - 2.0 * a * b * cos(ang))
        dt = self.dt
        for plane, w, z in ((0, wL, zL), (1, wS, zS)):  # exact transition of x'' + 2 z w x' + w^2 x = 0 over dt
            s = z * w
            wd = w * sqrt(1.0 - z * z)
            e = exp(-s * dt)
            c, sn = cos(wd * dt), sin(wd * dt)
            zoh = (e * (c + s / wd * sn), e * sn / wd, -e * w * w / wd * sn, e * (c - s / wd * sn))
            if plane == 0:
                self.zohL = zoh
            else:
                self.zohS = zoh
        ft = G * cos(th2) * (self.tele_mass_moment + self.tele_tip_stage * (self.basket_kg + self.payload_kg))
        f = -mL * qsL / lever
        s1 = (f / self._area10, 0.0) if f >= 0.0 else (0.0, -f / self._area11)  # (p_a, p_b) holding force f
        s2 = (ft / self._area20, 0.0) if ft >= 0.0 else (0.0, -ft / self._area21)
        self._static = ((0.0, 0.0), s1, s2, (0.0, 0.0))
        ps, m = self.ps, self.margin
        self._press2 = (ps if ps < s2[0] else s2[0], ps if ps < s2[1] else s2[1])  # min(p, ps)
        cf = []
        for dp in (ps - 0.0, ps - s1[0], ps - s1[1], ps - s2[0], ps - s2[1]):  # compensator_factor
            cf.append(1.0 if dp >= m else 0.0 if dp <= 0.0 else sqrt(dp / m))
        free = cf[0]
        self._comp_free = ((free, free), (cf[1], cf[2]), (cf[3], cf[4]), (free, free))
        self._modal_l3, self._modal_th2 = l3, th2

    # -- stepping -------------------------------------------------------------------------
    def step(self, dt_s: float | None = None) -> None:
        """Advance by ``dt_s`` (default one step) in whole plant steps."""
        n = 1 if dt_s is None else round(dt_s / self.dt)
        if dt_s is not None and abs(n * self.dt - dt_s) > 1e-9:
            raise InputError(f"step: dt_s = {dt_s} is not a multiple of plant.step_s = {self.dt}")
        self.run_steps(n)

    def run_steps(self, n: int) -> None:
        """``n`` plant steps; the hot loop, plain floats only (docs/design.md section 8).

        The state lives in locals (the four axes unrolled); it is written back to the
        attributes before each event (modal refresh, accelerometer and position sampling,
        which read it) and at the end. Between events the loop does no attribute access.
        """
        if n <= 0:
            return
        dt = self.dt
        hdt = 0.5 * dt
        inv_dt2 = 1.0 / (dt * dt)
        sp = self.spool
        a11, a12, a21, a22, b1, b2 = sp.a11, sp.a12, sp.a21, sp.a22, sp.b1, sp.b2
        u0, u1, u2, u3 = self.u
        y, yv, pos, at_stop = self.y, self.yv, self.pos, self.at_stop
        y0, y1, y2, y3 = y
        w0, w1, w2, w3 = yv
        x0, x1, x2, x3 = pos
        s0, s1, s2, s3 = at_stop
        (lo0, hi0), (lo1, hi1), (lo2, hi2), (lo3, hi3) = self.stops
        gains = self.gains
        # theta2 from the lift-cylinder length (LiftGeometry.theta2, same arithmetic), recomputed
        # only when the cylinder moves
        geom = self.geom
        ka, kb = geom.L_AO1, geom.L_BO1
        kab2, k2ab, koff, two_pi = ka * ka + kb * kb, 2.0 * ka * kb, geom.offset, 2.0 * math.pi
        acos = math.acos
        c = (kab2 - x1 * x1) / k2ab
        c = 1.0 if c > 1.0 else -1.0 if c < -1.0 else c
        th2 = koff - (two_pi - acos(c))
        h2a, h2b = self.th2_hist
        h1a, h1b = self.th1_hist
        qL, vL, qS, vS = self.qL, self.vL, self.qS, self.vS
        l3_ret, tele_ratio, L01 = self.l3_ret, self.tele_ratio, self.L01
        sin, cos = math.sin, math.cos
        s_acc, acc_k, acc_lag = self.s_acc, self._acc_k, self._acc_lag
        reload = True
        k = self.n
        end = k + n
        R, A, P = self.refresh_every, self.s_acc.every, self.s_lift.every
        while k < end:
            if reload:  # what the modal refresh sets
                reload = False
                cm = self.comp
                gp0, gn0 = gains[0][0] * cm[0][0], gains[0][1] * cm[0][1]
                gp1, gn1 = gains[1][0] * cm[1][0], gains[1][1] * cm[1][1]
                gp2, gn2 = gains[2][0] * cm[2][0], gains[2][1] * cm[2][1]
                gp3, gn3 = gains[3][0] * cm[3][0], gains[3][1] * cm[3][1]
                qsL, gamL, ngamS = self.qsL, self.gamL, -self.gamS
                L11, L12, L21, L22 = self.zohL
                S11, S12, S21, S22 = self.zohS
            nxt = min(end, k - k % R + R, k - k % A + A, k - k % P + P)
            for _ in range(nxt - k):
                # valves: spool ZOH; an idle valve at neutral (u = y = y' = 0) stays there
                if u0 != 0.0 or y0 != 0.0 or w0 != 0.0:
                    yn = a11 * y0 + a12 * w0 + b1 * u0
                    w0 = a21 * y0 + a22 * w0 + b2 * u0
                    if u0 == 0.0 and -1e-12 < yn < 1e-12 and -1e-9 < w0 < 1e-9:
                        yn = w0 = 0.0  # spool back at neutral
                    if y0 != 0.0 or yn != 0.0:
                        if y0 >= 0.0 and yn >= 0.0:
                            x = x0 + hdt * (y0 + yn) * gp0
                        elif y0 <= 0.0 and yn <= 0.0:
                            x = x0 + hdt * (y0 + yn) * gn0
                        else:
                            x = x0 + stroke_increment(y0, yn, dt, gp0, gn0)
                        if lo0 < x < hi0:  # in travel (the common case)
                            x0, s0 = x, False
                        elif x >= hi0 and yn > 0.0:
                            x0, s0 = hi0, True
                        elif x <= lo0 and yn < 0.0:
                            x0, s0 = lo0, True
                        else:
                            x0, s0 = x, False
                    y0 = yn
                if u1 != 0.0 or y1 != 0.0 or w1 != 0.0:
                    yn = a11 * y1 + a12 * w1 + b1 * u1
                    w1 = a21 * y1 + a22 * w1 + b2 * u1
                    if u1 == 0.0 and -1e-12 < yn < 1e-12 and -1e-9 < w1 < 1e-9:
                        yn = w1 = 0.0
                    if y1 != 0.0 or yn != 0.0:
                        if y1 >= 0.0 and yn >= 0.0:
                            x = x1 + hdt * (y1 + yn) * gp1
                        elif y1 <= 0.0 and yn <= 0.0:
                            x = x1 + hdt * (y1 + yn) * gn1
                        else:
                            x = x1 + stroke_increment(y1, yn, dt, gp1, gn1)
                        if lo1 < x < hi1:  # in travel (the common case)
                            x1, s1 = x, False
                        elif x >= hi1 and yn > 0.0:
                            x1, s1 = hi1, True
                        elif x <= lo1 and yn < 0.0:
                            x1, s1 = lo1, True
                        else:
                            x1, s1 = x, False
                        c = (kab2 - x1 * x1) / k2ab
                        c = 1.0 if c > 1.0 else -1.0 if c < -1.0 else c
                        th2 = koff - (two_pi - acos(c))
                    y1 = yn
                if u2 != 0.0 or y2 != 0.0 or w2 != 0.0:
                    yn = a11 * y2 + a12 * w2 + b1 * u2
                    w2 = a21 * y2 + a22 * w2 + b2 * u2
                    if u2 == 0.0 and -1e-12 < yn < 1e-12 and -1e-9 < w2 < 1e-9:
                        yn = w2 = 0.0
                    if y2 != 0.0 or yn != 0.0:
                        if y2 >= 0.0 and yn >= 0.0:
                            x = x2 + hdt * (y2 + yn) * gp2
                        elif y2 <= 0.0 and yn <= 0.0:
                            x = x2 + hdt * (y2 + yn) * gn2
                        else:
                            x = x2 + stroke_increment(y2, yn, dt, gp2, gn2)
                        if lo2 < x < hi2:  # in travel (the common case)
                            x2, s2 = x, False
                        elif x >= hi2 and yn > 0.0:
                            x2, s2 = hi2, True
                        elif x <= lo2 and yn < 0.0:
                            x2, s2 = lo2, True
                        else:
                            x2, s2 = x, False
                    y2 = yn
                if u3 != 0.0 or y3 != 0.0 or w3 != 0.0:
                    yn = a11 * y3 + a12 * w3 + b1 * u3
                    w3 = a21 * y3 + a22 * w3 + b2 * u3
                    if u3 == 0.0 and -1e-12 < yn < 1e-12 and -1e-9 < w3 < 1e-9:
                        yn = w3 = 0.0
                    if y3 != 0.0 or yn != 0.0:
                        if y3 >= 0.0 and yn >= 0.0:
                            x = x3 + hdt * (y3 + yn) * gp3
                        elif y3 <= 0.0 and yn <= 0.0:
                            x = x3 + hdt * (y3 + yn) * gn3
                        else:
                            x = x3 + stroke_increment(y3, yn, dt, gp3, gn3)
                        if lo3 < x < hi3:  # in travel (the common case)
                            x3, s3 = x, False
                        elif x >= hi3 and yn > 0.0:
                            x3, s3 = hi3, True
                        elif x <= lo3 and yn < 0.0:
                            x3, s3 = lo3, True
                        else:
                            x3, s3 = x, False
                    y3 = yn
                # rigid angular accelerations (second differences), then the two modes (exact ZOH)
                aL = (th2 - 2.0 * h2a + h2b) * inv_dt2
                h2b, h2a = h2a, th2
                aS = (x0 - 2.0 * h1a + h1b) * inv_dt2
                h1b, h1a = h1a, x0
                e = qsL - gamL * aL
                d = qL - e
                qL, vL = e + L11 * d + L12 * vL, L21 * d + L22 * vL
                e = ngamS * aS
                d = qS - e
                qS, vS = e + S11 * d + S12 * vS, S21 * d + S22 * vS
            k = nxt
            ev_r, ev_a, ev_p = k % R == 0, k % A == 0, k % P == 0
            if ev_r or ev_a or ev_p or k == end:
                y[0], y[1], y[2], y[3] = y0, y1, y2, y3
                yv[0], yv[1], yv[2], yv[3] = w0, w1, w2, w3
                pos[0], pos[1], pos[2], pos[3] = x0, x1, x2, x3
                at_stop[0], at_stop[1], at_stop[2], at_stop[3] = s0, s1, s2, s3
                self.th2 = th2
                self.th2_hist = (h2a, h2b)
                self.th1_hist = (h1a, h1b)
                self.qL, self.vL, self.qS, self.vS = qL, vL, qS, vS
                self.n = k
                self.t_s = k * dt
                if ev_r:
                    self._refresh()
                    reload = True
                if ev_a:  # the accelerometer: second difference of the tip (as _tip_world)
                    l3 = l3_ret + tele_ratio * x2
                    sn2, cs2 = sin(th2), cos(th2)
                    r = L01 - l3 * sn2 - cs2 * qL
                    tz = l3 * cs2 - sn2 * qL
                    sn1, cs1 = sin(x0), cos(x0)
                    tx, ty = r * cs1 - sn1 * qS, r * sn1 + cs1 * qS
                    hist = self.acc_hist
                    (hx2, hy2, hz2), (hx1, hy1, hz1) = hist
                    ax = (tx - 2 * hx1 + hx2) * acc_k
                    ay = (ty - 2 * hy1 + hy2) * acc_k
                    az = (tz - 2 * hz1 + hz2) * acc_k
                    a = (cs1 * ax + sn1 * ay, -sn1 * ax + cs1 * ay, az)
                    self.acc_hist = [hist[1], (tx, ty, tz)]
                    # the second difference is centred one sample period back
                    s_acc.sample(k * dt - acc_lag, *a)
                    self._last_accel = a
                if ev_p:
                    self._sample_all()

    # -- kinematics of the true tip -------------------------------------------------------
    def _tip_world(self) -> tuple[float, float, float]:
        th1, th2 = self.pos[0], self.th2
        l3 = self.l3_ret + self.tele_ratio * self.pos[2]
        s2, c2 = math.sin(th2), math.cos(th2)
        r = self.L01 - l3 * s2 - c2 * self.qL  # n_lift = (-cos th2, -sin th2) in (r, z)
        z = l3 * c2 - s2 * self.qL
        s1, c1 = math.sin(th1), math.cos(th1)
        return (r * c1 - s1 * self.qS, r * s1 + c1 * self.qS, z)

    def _l_ab_true(self) -> float:
        return self.pos[1] + self.lever * self.jL * self.qL if hasattr(self, "lever") else self.pos[1]

    def _flows(self) -> tuple[float, float, float, float]:
        out = []
        for i in range(4):
            yi = self.y[i]
            c = self.comp[i][0] if yi > 0.0 else self.comp[i][1]
            out.append(0.0 if self.at_stop[i] and (yi > 0.0) == (self.pos[i] >= self.stops[i][1]) else yi * c * self.qmax[i])
        return tuple(out)

    def _sample_all(self) -> None:
        t = self.t_s
        pos = self.pos
        self.s_lift.sample(t, self._l_ab_true())
        self.s_tele.sample(t, pos[2])
        self.s_slew.sample(t, pos[0] + self.jS * self.qS)
        self.s_yaw.sample(t, pos[3])
        if self.n % self.s_load.every == 0:
            self.s_load.sample(t, self.payload_kg)
        if self.valve_pending:
            self._poll_valves(t)
        n, q = self.p_noise, self.p_lsb
        press, pending, valves = self.press, self.valve_pending, self.s_valve
        y, comp, at_stop, stops, qmax = self.y, self.comp, self.at_stop, self.stops, self.qmax
        z0 = valves[0].z  # the pressure noise comes from valve 0's stream, after its flow noise
        for i in range(4):
            yi = y[i]  # the delivered flow, as _flows()
            if at_stop[i] and (yi > 0.0) == (pos[i] >= stops[i][1]):
                f = 0.0
            else:
                f = yi * (comp[i][0] if yi > 0.0 else comp[i][1]) * qmax[i]
            # the flow reading as Channel.sample() makes it; it travels with the pressures in
            # valve_pending (same latency), so the channel's own queue is not used
            ch = valves[i]
            if ch.noise > 0.0:
                z = ch.z
                if not z:
                    refill_normals(ch.rng, z)
                f += 0.0 + z.pop() * ch.noise
            lsb = ch.lsb
            if lsb > 0.0:
                f = round(f / lsb) * lsb
            pa, pb = press[i]
            if n > 0.0:
                if len(z0) < 2:
                    refill_normals(valves[0].rng, z0)
                pa += 0.0 + z0.pop() * n  # rng.gauss(0.0, n)
                pb += 0.0 + z0.pop() * n
            pending.append((t + ch.latency, i, f, t, round(pa / q) * q if q else pa,
                            round(pb / q) * q if q else pb))

    # -- outputs --------------------------------------------------------------------------
    def sensor_frame(self) -> SensorFrame:
        """What the ECU sees now: latest visible readings, accel samples since the last call."""
        now = self.t_s
        if self.valve_pending:
            self._poll_valves(now)
        lim = now + 1e-9
        for ch in self._polled:  # Channel.poll(now), inlined
            p = ch.pending
            while p and p[0][0] <= lim:
                _, v, t = p.popleft()
                ch.latest = Reading(v, t)
        return SensorFrame(now, self.s_slew.latest, self.s_lift.latest, self.s_tele.latest,
                           self.s_yaw.latest, self.s_acc.poll(now), self.valve_latest,
                           **self._extra_fields(now))

    def _poll_valves(self, now: float) -> None:
        pending = self.valve_pending
        lim = now + 1e-9
        if not pending or pending[0][0] > lim:  # sampled in time order: nothing due yet
            return
        vl = list(self.valve_latest)
        keep = []
        for item in pending:
            if item[0] <= lim:
                _, i, f, ts, pa, pb = item
                vl[i] = ValveStatus(f, pa, pb, 0, ts)
            else:
                keep.append(item)
        self.valve_pending = keep
        self.valve_latest = tuple(vl)

    def _extra_fields(self, now: float) -> dict:
        return {"load_kg": self.s_load.poll(now)}

    def joints(self) -> PlantJoints:
        return PlantJoints(self.pos[0], self.th2, self.l3_ret + self.tele_ratio * self.pos[2], self.pos[3])

    def truth(self) -> Truth:
        j = self.joints()
        s2, c2 = math.sin(j.theta2), math.cos(j.theta2)
        r = self.L01 - j.l3 * s2
        rigid = (r * math.cos(j.theta1), r * math.sin(j.theta1), j.l3 * c2)
        wL, zL, wS, zS = self.mode
        return Truth(self.t_s, j, self._tip_world(), rigid, j.theta1 + j.theta5, self.qL, self.qS,
                     self.qsL, wL, zL, wS, zS, self.payload_kg, self.payload_kg > self.rated_kg + 1e-9,
                     self._flows(), tuple(self.press), self._l_ab_true(), self.pos[2],
                     getattr(self, "_last_accel", (0.0, 0.0, 0.0)), tuple(self.at_stop))
