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
from sim.hydraulics import SpoolZoh, compensator_factor, deadband, stroke_increment
from sim.lift_geometry import LiftGeometry
from sim.modal_table import modal_table
from sim.sensors import AccelChannel, Channel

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
        self.s_acc = AccelChannel(s.tip_accelerometer, dt, seed + 5, "sensors.tip_accelerometer")
        self.s_valve = [Channel(s.valve_status, dt, seed + 10 + i, "sensors.valve_status") for i in range(4)]
        ps = self.machine.plant.pressure_sensor
        self.p_noise, self.p_lsb = ps.noise_std, ps.quantization
        self.s_load = Channel(self.machine.plant.load_cell, dt, seed + 6, "plant.load_cell", self.payload_kg)
        self.valve_latest: tuple[ValveStatus, ...] = tuple(ValveStatus(0.0, 0.0, 0.0) for _ in range(4))
        self.valve_pending: list = []
        self.acc_hist = [self._tip_world()] * 2
        self._sample_all()

    def set_payload(self, kg: float, *, _reset: bool = False) -> None:
        """Basket load, kg: 0 .. 120 % of the rated load (beyond rated, the overload alarm)."""
        kg = float(kg)
        if not (0.0 <= kg <= self.max_payload_kg + 1e-9):
            raise InputError(f"payload {kg:g} kg outside 0 .. {self.max_payload_kg:g} kg "
                             f"(120 % of the rated {self.rated_kg:g} kg)")
        self.payload_kg = kg
        self.slice = self.table.at_payload(kg)
        if not _reset:
            self._refresh()

    def set_demands(self, d: ValveDemands) -> None:
        """Hold these flow demands (m^3/s, signed) until the next call."""
        db, qm = self.deadband, self.qmax
        out = []
        for q, m in zip((d.slew_m3s, d.lift_m3s, d.tele_m3s, d.yaw_m3s), qm):
            f = q / m
            f = 1.0 if f > 1.0 else -1.0 if f < -1.0 else f
            out.append(deadband(f, db))
        self.u = out

    # -- the modal refresh (every modal_refresh_s) ----------------------------------------
    def _refresh(self) -> None:
        l3 = self.l3_ret + self.tele_ratio * self.pos[2]
        th2 = self.th2
        sl = self.slice
        wL, zL, gL, qsg, jL, mL = sl.lookup(sl.lift, l3, th2)
        wS, zS, gS, _, jS, mS = sl.lookup(sl.slew, l3, th2)
        self.mode = (wL, zL, wS, zS)
        self.gamL, self.gamS = gL / (wL * wL), gS / (wS * wS)
        self.qsL = qsg * G * math.sin(th2)  # g . n_lift = g sin(theta2) (eq. 9's sin theta2)
        self.jL, self.jS = jL, jS
        self.lever = self.geom.dl_ab_dtheta2(th2)
        self.zohL = _osc_zoh(wL, zL, self.dt)
        self.zohS = _osc_zoh(wS, zS, self.dt)
        # Port pressures. The static (gravity) loads set the compensators' margin; the dynamic
        # part from the modal root moment is reported (clipped at relief) but does not feed back
        # into the flow: the flow-driven actuator model has no rigid-body inertia to balance it.
        ft = G * math.cos(th2) * (self.tele_mass_moment + self.tele_tip_stage * (self.basket_kg + self.payload_kg))
        static = [(0.0, 0.0), _ports(-mL * self.qsL / self.lever, self.area[1][0], self.area[1][1]),
                  _ports(ft, self.area[2][0], self.area[2][1]), (0.0, 0.0)]
        dyn = [_ports(mS * self.qS / self.area[0][0], 1.0, 1.0),
               _ports(-mL * self.qL / self.lever, self.area[1][0], self.area[1][1]), static[2], (0.0, 0.0)]
        ps = self.ps
        comp, press = [], []
        for i in range(4):
            lo, hi = self.stops[i]
            x = self.pos[i]
            pa, pb = static[i]
            da, db = dyn[i]
            if x >= hi - 1e-12 and self.y[i] > 0.0:
                pa = da = ps  # pushing on the stop: relief pressure
            if x <= lo + 1e-12 and self.y[i] < 0.0:
                pb = db = ps
            comp.append((compensator_factor(ps - pa, self.margin), compensator_factor(ps - pb, self.margin)))
            press.append((min(da, ps), min(db, ps)))
        self.press = press
        self.comp = comp

    # -- stepping -------------------------------------------------------------------------
    def step(self, dt_s: float | None = None) -> None:
        """Advance by ``dt_s`` (default one step) in whole plant steps."""
        n = 1 if dt_s is None else round(dt_s / self.dt)
        if dt_s is not None and abs(n * self.dt - dt_s) > 1e-9:
            raise InputError(f"step: dt_s = {dt_s} is not a multiple of plant.step_s = {self.dt}")
        self.run_steps(n)

    def run_steps(self, n: int) -> None:
        """``n`` plant steps; the hot loop, plain floats only (design.md section 8)."""
        dt = self.dt
        sp = self.spool
        a11, a12, a21, a22, b1, b2 = sp.a11, sp.a12, sp.a21, sp.a22, sp.b1, sp.b2
        u, y, yv, pos = self.u, self.y, self.yv, self.pos
        gains, stops = self.gains, self.stops
        geom_theta2 = self.geom.theta2
        inv_dt2 = 1.0 / (dt * dt)
        acc_every, pos_every = self.s_acc.every, self.s_lift.every
        refresh_every = self.refresh_every
        for _ in range(n):
            comp = self.comp
            at_stop = self.at_stop
            for i in range(4):
                y0, v0, ui = y[i], yv[i], u[i]
                y1 = a11 * y0 + a12 * v0 + b1 * ui
                yv[i] = a21 * y0 + a22 * v0 + b2 * ui
                if ui == 0.0 and -1e-12 < y1 < 1e-12 and -1e-9 < yv[i] < 1e-9:
                    y1 = yv[i] = 0.0  # spool back at neutral
                y[i] = y1
                if y0 == 0.0 and y1 == 0.0:
                    continue
                cp, cn = comp[i]
                gp, gn = gains[i]
                x = pos[i] + stroke_increment(y0, y1, dt, gp * cp, gn * cn)
                lo, hi = stops[i]
                if x >= hi and y1 > 0.0:
                    x, at_stop[i] = hi, True
                elif x <= lo and y1 < 0.0:
                    x, at_stop[i] = lo, True
                else:
                    at_stop[i] = False
                pos[i] = x
            # rigid angular accelerations (second differences), then the two modes (exact ZOH)
            th2 = geom_theta2(pos[1])
            p1, p2 = self.th2_hist
            aL = (th2 - 2.0 * p1 + p2) * inv_dt2
            self.th2_hist = (th2, p1)
            th1 = pos[0]
            p1, p2 = self.th1_hist
            aS = (th1 - 2.0 * p1 + p2) * inv_dt2
            self.th1_hist = (th1, p1)
            self.th2 = th2
            c11, c12, c21, c22 = self.zohL
            e = self.qsL - self.gamL * aL
            x0 = self.qL - e
            v0 = self.vL
            self.qL = e + c11 * x0 + c12 * v0
            self.vL = c21 * x0 + c22 * v0
            c11, c12, c21, c22 = self.zohS
            e = -self.gamS * aS
            x0 = self.qS - e
            v0 = self.vS
            self.qS = e + c11 * x0 + c12 * v0
            self.vS = c21 * x0 + c22 * v0
            self.n += 1
            k = self.n
            self.t_s = k * dt
            if k % refresh_every == 0:
                self._refresh()
            if k % acc_every == 0:
                self._sample_accel()
            if k % pos_every == 0:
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

    def _tip_accel_basket(self) -> tuple[float, float, float]:
        h = self.s_acc.every * self.dt
        (x2, y2, z2), (x1, y1, z1) = self.acc_hist
        x0, y0, z0 = self._tip_world()
        k = 1.0 / (h * h)
        ax, ay, az = (x0 - 2 * x1 + x2) * k, (y0 - 2 * y1 + y2) * k, (z0 - 2 * z1 + z2) * k
        s1, c1 = math.sin(self.pos[0]), math.cos(self.pos[0])
        return (c1 * ax + s1 * ay, -s1 * ax + c1 * ay, az)

    def _sample_accel(self) -> None:
        a = self._tip_accel_basket()
        self.acc_hist = [self.acc_hist[1], self._tip_world()]
        # the second difference is centred one sample period back
        self.s_acc.sample(self.t_s - self.s_acc.every * self.dt, *a)
        self._last_accel = a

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
        self.s_lift.sample(t, self._l_ab_true())
        self.s_tele.sample(t, self.pos[2])
        self.s_slew.sample(t, self.pos[0] + self.jS * self.qS)
        self.s_yaw.sample(t, self.pos[3])
        if self.n % self.s_load.every == 0:
            self.s_load.sample(t, self.payload_kg)
        flows = self._flows()
        self._poll_valves(t)
        g, n, q = self.s_valve[0].rng.gauss, self.p_noise, self.p_lsb
        for i, ch in enumerate(self.s_valve):
            ch.sample(t, flows[i])
            pa, pb = self.press[i]
            if n > 0.0:
                pa, pb = pa + g(0.0, n), pb + g(0.0, n)
            self.valve_pending.append((t + ch.latency, i, round(pa / q) * q if q else pa,
                                       round(pb / q) * q if q else pb))

    # -- outputs --------------------------------------------------------------------------
    def sensor_frame(self) -> SensorFrame:
        """What the ECU sees now: latest visible readings, accel samples since the last call."""
        now = self.t_s
        self._poll_valves(now)
        return SensorFrame(now, self.s_slew.poll(now), self.s_lift.poll(now), self.s_tele.poll(now),
                           self.s_yaw.poll(now), self.s_acc.poll(now), self.valve_latest,
                           **self._extra_fields(now))

    def _poll_valves(self, now: float) -> None:
        vl = list(self.valve_latest)
        keep = []
        for item in self.valve_pending:
            t_av, i, pa, pb = item
            if t_av <= now + 1e-9:
                r = self.s_valve[i].poll(now)
                vl[i] = ValveStatus(r.value, pa, pb, 0, r.t_s)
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


def _ports(force: float, a_pos: float, a_neg: float) -> tuple[float, float]:
    """Port pressures (p_a, p_b) holding ``force`` (positive pushes the extend side)."""
    return (force / a_pos, 0.0) if force >= 0.0 else (0.0, -force / a_neg)


def _osc_zoh(w: float, z: float, dt: float) -> tuple[float, float, float, float]:
    """Exact transition of x'' + 2 z w x' + w^2 x = 0 over dt: (x, v) <- (c11 x + c12 v, c21 x + c22 v)."""
    s = z * w
    wd = w * math.sqrt(1.0 - z * z)
    e = math.exp(-s * dt)
    c, sn = math.cos(wd * dt), math.sin(wd * dt)
    return (e * (c + s / wd * sn), e * sn / wd, -e * w * w / wd * sn, e * (c - s / wd * sn))
