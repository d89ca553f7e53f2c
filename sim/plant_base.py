"""What every implementation of the AWP twin shares: set-up from the machine, start pose and
payload checks, demands, sensors, outputs (truth, joints). The state is read and written
through named attributes (``pos``, ``y``, ``qL`` ...); subclasses keep it where their step
wants it (:class:`sim.awp.AwpPlant`: one flat vector; :class:`sim.reference_step.ReferencePlant`:
plain attributes) and provide ``run_steps``, ``_refresh`` and ``_invalidate_modal``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from awp_console.errors import InputError
from awp_console.signals import SensorFrame, ValveDemands
from awp_console.sim.faults import PlantFaults
from awp_console.sim.lift_geometry import LiftGeometry
from awp_console.sim.modal_table import modal_table
from awp_console.sim.plant_layout import PlantParams
from awp_console.sim.plant_sensors import PlantSensors
from awp_console.sim.sensors import steps_per_sample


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


class PlantBase:
    """Set-up, inputs and outputs of the twin (see :mod:`sim.awp` for the API)."""

    def __init__(self, machine, *, initial=None, payload_kg: float | None = None, seed: int | None = None):
        p = machine.plant
        self.machine = machine
        self.dt = p.step_s
        self.seed = p.seed if seed is None else int(seed)
        self.geom = LiftGeometry.from_machine(machine)
        self.table = modal_table(machine)
        s = machine.sensors
        self.params = prm = PlantParams.from_machine(
            machine,
            steps_per_sample(s.tip_accelerometer.rate_hz, self.dt, "sensors.tip_accelerometer"),
            steps_per_sample(s.lift_laser.rate_hz, self.dt, "sensors.lift_laser"),
        )
        self.rated_kg = machine.rated_payload_kg
        self.max_payload_kg = 1.2 * machine.rated_payload_kg
        self.l3_ret, self.tele_ratio, self.L01 = prm.l3_ret, prm.tele_ratio, prm.L01
        self.qmax, self.gains, self.area, self.stops = prm.qmax, prm.gains, prm.area, prm.stops
        self.deadband = p.valves.deadband_frac
        self._payload0 = self.rated_kg if payload_kg is None else payload_kg

    # -- set-up ---------------------------------------------------------------------------
    def _start_joints(self, joints) -> PlantJoints:
        if joints is None:
            sp = self.machine.plant.start_pose
            return PlantJoints(
                math.radians(sp.theta1_deg), math.radians(sp.theta2_deg), sp.l3_m, math.radians(sp.theta5_deg)
            )
        try:
            j = PlantJoints(float(joints.theta1), float(joints.theta2), float(joints.l3), float(joints.theta5))
        except AttributeError:
            raise InputError("initial joints need theta1, theta2, l3, theta5 attributes") from None
        s = self.stops
        checks = (
            ("theta1", j.theta1, s[0]),
            ("l_AB", self.geom.l_ab(j.theta2), s[1]),
            ("tele stroke", (j.l3 - self.l3_ret) / self.tele_ratio, s[2]),
            ("theta5", j.theta5, s[3]),
        )
        for name, val, (lo, hi) in checks:
            if not lo - 1e-9 <= val <= hi + 1e-9:
                raise InputError(f"initial {name} = {val:.4g} outside the machine's travel [{lo:.4g}, {hi:.4g}]")
        return j

    def reset(self, joints=None, payload_kg: float | None = None) -> None:
        """Back to rest at ``joints`` (None: the machine file's start pose), boom at static
        equilibrium, valves closed, time 0, noise streams restarted."""
        j = self._start_joints(joints)
        self.faults = PlantFaults()  # what the instructor broke (sim/faults.py); none after a reset
        self.n = 0
        self.u = [0.0] * 4
        self.y = [0.0] * 4
        self.yv = [0.0] * 4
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
        pos = self.pos
        self.sensors = s = PlantSensors(
            self.machine, self.dt, self.seed, self._l_ab_true(), pos[2], pos[0], pos[3], self.payload_kg
        )
        self.s_acc, self.s_lift = s.s_acc, s.s_lift
        self.acc_hist = [self._tip_world()] * 2  # subclasses then take the first sample (t = 0)

    def _sample_record(self) -> list[float]:
        """The true values the position/valve sampling reads now (as the step records them)."""
        pos, y, comp = self.pos, self.y, self.comp
        flows = [
            0.0
            if self.at_stop[i] and (y[i] > 0.0) == (pos[i] >= self.stops[i][1])
            else y[i] * (comp[i][0] if y[i] > 0.0 else comp[i][1]) * self.qmax[i]
            for i in range(4)
        ]
        return [
            self.t_s,
            self._l_ab_true(),
            pos[2],
            pos[0] + self.jS * self.qS,
            pos[3],
            *flows,
            *(p for pair in self.press for p in pair),
            float(self.n),
        ]

    def set_payload(self, kg: float, *, _reset: bool = False) -> None:
        """Basket load, kg: 0 .. 120 % of the rated load (beyond rated, the overload alarm)."""
        kg = float(kg)
        if not (0.0 <= kg <= self.max_payload_kg + 1e-9):
            raise InputError(
                f"payload {kg:g} kg outside 0 .. {self.max_payload_kg:g} kg (120 % of the rated {self.rated_kg:g} kg)"
            )
        self.payload_kg = kg
        self.slice = self.table.at_payload(kg)
        self._invalidate_modal()  # the modal part of the refresh is stale
        if not _reset:
            self._refresh()

    def set_demands(self, d: ValveDemands) -> None:
        """Hold these flow demands (m^3/s, signed) until the next call."""
        self.u = self._valve_fractions(d)

    def _valve_fractions(self, d: ValveDemands) -> list[float]:
        """The demands as valve fractions: saturated, deadband, then the injected faults."""
        db = self.deadband
        m0, m1, m2, m3 = self.qmax
        # float(): a numpy scalar demand would slow the whole step; saturation, then deadband()
        # (the four axes written out: every tick of the closed loop)
        f0, f1, f2, f3 = float(d.slew_m3s) / m0, float(d.lift_m3s) / m1, float(d.tele_m3s) / m2, float(d.yaw_m3s) / m3
        f0 = 1.0 if f0 > 1.0 else -1.0 if f0 < -1.0 else f0
        f1 = 1.0 if f1 > 1.0 else -1.0 if f1 < -1.0 else f1
        f2 = 1.0 if f2 > 1.0 else -1.0 if f2 < -1.0 else f2
        f3 = 1.0 if f3 > 1.0 else -1.0 if f3 < -1.0 else f3
        out = [
            0.0 if -db <= f0 <= db else f0,
            0.0 if -db <= f1 <= db else f1,
            0.0 if -db <= f2 <= db else f2,
            0.0 if -db <= f3 <= db else f3,
        ]
        return self.faults.valves(out) if self.faults.active else out

    # -- stepping -------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.n * self.dt

    def step(self, dt_s: float | None = None) -> None:
        """Advance by ``dt_s`` (default one step) in whole plant steps."""
        n = 1 if dt_s is None else round(dt_s / self.dt)
        if dt_s is not None and abs(n * self.dt - dt_s) > 1e-9:
            raise InputError(f"step: dt_s = {dt_s} is not a multiple of plant.step_s = {self.dt}")
        self.run_steps(n)

    # -- outputs --------------------------------------------------------------------------
    def _tip_world(self) -> tuple[float, float, float]:
        pos, th2, qL, qS = self.pos, self.th2, self.qL, self.qS
        l3 = self.l3_ret + self.tele_ratio * pos[2]
        s2, c2 = math.sin(th2), math.cos(th2)
        r = self.L01 - l3 * s2 - c2 * qL  # n_lift = (-cos th2, -sin th2) in (r, z)
        z = l3 * c2 - s2 * qL
        s1, c1 = math.sin(pos[0]), math.cos(pos[0])
        return (r * c1 - s1 * qS, r * s1 + c1 * qS, z)

    def _l_ab_true(self) -> float:
        return self.pos[1] + self.lever * self.jL * self.qL

    def _flows(self) -> tuple[float, float, float, float]:
        return tuple(self._sample_record()[5:9])

    def sensor_frame(self) -> SensorFrame:
        """What the ECU sees now: latest visible readings, accel samples since the last call
        (through the injected faults, :mod:`sim.faults`)."""
        f = self.sensors.frame(self.t_s)
        return self.faults.frame(f) if self.faults else f

    def joints(self) -> PlantJoints:
        pos = self.pos
        return PlantJoints(pos[0], self.th2, self.l3_ret + self.tele_ratio * pos[2], pos[3])

    def truth(self) -> Truth:
        j = self.joints()
        s2, c2 = math.sin(j.theta2), math.cos(j.theta2)
        r = self.L01 - j.l3 * s2
        rigid = (r * math.cos(j.theta1), r * math.sin(j.theta1), j.l3 * c2)
        wL, zL, wS, zS = self.mode
        qL, qS = self.qL, self.qS
        return Truth(
            self.t_s,
            j,
            self._tip_world(),
            rigid,
            j.theta1 + j.theta5,
            qL,
            qS,
            self.qsL,
            wL,
            zL,
            wS,
            zS,
            self.payload_kg,
            self.payload_kg > self.rated_kg + 1e-9,
            self._flows(),
            tuple(self.press),
            self._l_ab_true(),
            self.pos[2],
            tuple(self.last_accel),
            tuple(self.at_stop),
        )
