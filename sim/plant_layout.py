"""Where the twin keeps its numbers: the flat state vector and the flat parameter vector.

The step (:mod:`sim.plant_step`) and the refresh (:mod:`sim.boom_modes`, :mod:`sim.port_pressures`)
read and write one state vector ``S`` and read one parameter vector ``P`` by the index
constants below: a ``list`` of floats when they run as Python, a float64 ``numpy`` array when
they run compiled (:mod:`sim.plant_jit`). :class:`StateView` gives the plant the familiar named
attributes (``plant.pos``, ``plant.qL`` ...) over the vector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from awp_console.sim.sensors import AccelChannel

# -- event records written by the step -----------------------------------------------------------
ACC_REC = 6  # t, ax, ay, az (turntable frame, noise-free), theta1, theta5 at the sample
ACC_OUT = 4  # t, ax, ay, az: the accelerometer's readings (basket frame, noise, quantisation)
SAMPLE_REC = 19  # t, lift, tele, slew, yaw readings, load sampled (0/1), load, 4 flows, 4 x (p_a, p_b)
TRUE_REC = 18  # noise-free: t, l_AB, tele, slew, yaw, 4 flows, 4 x (p_a, p_b), n (the reference step)

# -- state vector S -----------------------------------------------------------------------------
U = 0  # 4 demand fractions after deadband and saturation, AXES order
Y = 4  # 4 spool positions (flow fractions)
YV = 8  # 4 spool velocities
POS = 12  # 4 actuator positions: theta1 rad, l_AB m, tele stroke m, theta5 rad
AT_STOP = 16  # 4 flags, 1.0 at an end stop
TH2 = 20  # rigid theta2 from l_AB
H2A, H2B = 21, 22  # theta2 one and two steps back
H1A, H1B = 23, 24  # theta1 one and two steps back
QL, VL, QS, VS = 25, 26, 27, 28  # modal coordinates (tip deflection, m) and rates, lift / slew
N = 29  # step count
COMP = 30  # 4 x (positive, negative) compensator factors in force now
PRESS = 38  # 4 x (p_a, p_b) port pressures, Pa
MODE = 46  # omega_lift, zeta_lift, omega_slew, zeta_slew
GAML, GAMS = 50, 51  # participation / omega^2 per plane
QSL = 52  # static lift deflection, m
JL, JS = 53, 54  # joint rotation (oil compression) per metre of tip deflection
ML, MS = 55, 56  # root moment per metre of tip deflection
LEVER = 57  # d l_AB / d theta2, m/rad
ZOHL, ZOHS = 58, 62  # 2x2 oscillator transitions, row-major
STATIC = 66  # 4 x (p_a, p_b) static (gravity) port pressures
PRESS2 = 74  # tele port pressures clipped at relief
COMP_FREE = 76  # 4 x 2 compensator factors off the stops
MODAL_L3, MODAL_TH2 = 84, 85  # where the modal part was last computed (NaN: stale)
ACC_HIST = 86  # tip (x, y, z) two and one accelerometer periods back
PAYLOAD = 92  # basket load, kg
LAST_ACCEL = 93  # last noise-free accelerometer sample (basket frame)
F_STATIC_LIFT = 96  # lift-cylinder force holding the boom's weight (statics), N
YAW_HIST = 97  # basket heading theta1 + theta5 two and one accelerometer samples back
# the sensors' latency (sim.sensors.Channel's queues, in the vector): what the ECU sees now ...
VIS = 99  # (value, t) of slew, lift, tele, yaw, load; then the valve status: t, 4 flows, 4 x (p_a, p_b)
VIS_VALVE = VIS + 10
VIS_LEN = 23
# ... then the rest of what AwpPlant.sensor_frame reads, right after (one slice from VIS, written by
# sim.plant_step.stage_frame): the plant's time, the load cell's VIS_SEQ entry, the accelerometer's
# records to hand out (from the first, up to the first not due: counts) and, when they are at most
# FRAME_ACC_CAP (a 200 Hz accelerometer read at 100 Hz), those records (ACC_OUT each)
FRAME_T = VIS + VIS_LEN
FRAME_LOAD_SEQ, FRAME_FIRST, FRAME_DUE, FRAME_ACC = FRAME_T + 1, FRAME_T + 2, FRAME_T + 3, FRAME_T + 4
FRAME_ACC_CAP = 2  # (at least 2: AwpPlant._accel_due writes the pair out from here)
VIS_SEQ = (
    FRAME_ACC + FRAME_ACC_CAP * ACC_OUT
)  # per VIS_GROUPS entry: the ring record it shows (-1: the initial reading)
RING_N = VIS_SEQ + 6  # sample records pushed since the reset
RING = RING_N + 1  # ... and the last RING_CAP sample records (SAMPLE_REC each), oldest overwritten
RING_CAP = 16
STATE_LEN = RING + RING_CAP * 19
CORE_LEN = VIS  # the plant's own state (what truth() reads)

# -- parameter vector P -------------------------------------------------------------------------
DT = 0
SPOOL = 1  # a11 a12 a21 a22 b1 b2
GAINS = 7  # 4 x (positive, negative) motion per unit flow fraction and second
STOPS = 15  # 4 x (lo, hi)
STOP_BAND = 23  # 4 x (lo + 1e-12, hi - 1e-12)
GEOM = 31  # L_AO1, L_BO1, offset
L3_RET, TELE_RATIO, L_O0O1 = 34, 35, 36
PS, MARGIN = 37, 38  # supply pressure, compensator margin, Pa
AREA = 39  # 4 x (side a, side b) areas (flow per rad for the motors)
TELE_MASS_MOMENT, TELE_TIP_STAGE, BASKET_KG = 47, 48, 49
EVERY_REFRESH, EVERY_ACCEL, EVERY_SAMPLE = 50, 51, 52  # plant steps between events
ACC_K, ACC_LAG = 53, 54  # 1 / h^2 and h of the accelerometer's second difference
GRID = 55  # l3_0, dl3, n_l3, th_0, dth, n_th of the modal table
QMAX = 61  # 4 max flows, m^3/s
GRAVITY = 65
NOISE = 66  # per noisy channel (CHANNELS order): noise std, quantisation step
P_NOISE, P_LSB = 84, 85  # valve port pressure sensors, Pa
EVERY_LOAD = 86
BOOM_M0, BOOM_M1 = 87, 88  # the sections' first mass moment about the pivot: M0 + M1 l3, kg m
LATENCY = 89  # per VIS_GROUPS entry, s
ACC_NOISE, ACC_LSB = 95, 96  # tip accelerometer
MOUNT = 97  # accelerometer mount offset x, y (basket frame), m; 1.0 if it has one
PARAM_LEN = 100

# -- sensor channels whose noise and quantisation the step applies -------------------------------
CHANNELS = (
    "lift_laser",
    "tele_laser",
    "slew_encoder",
    "yaw_encoder",
    "valve0",
    "valve1",
    "valve2",
    "valve3",
    "load_cell",
)  # valve0's stream also carries the pressure noise
C_LIFT, C_TELE, C_SLEW, C_YAW, C_VALVE, C_LOAD = 0, 1, 2, 3, 4, 8
C_ACCEL = 9  # the accelerometer's stream (three deviates per accelerometer sample)

# -- latency groups: the readings each takes from a sample record (VIS order) ----------------------
VIS_GROUPS = ("slew_encoder", "lift_laser", "tele_laser", "yaw_encoder", "load_cell", "valve_status")

# -- the accelerometer's latency queue Q (sim.plant_step.queue_accel) ------------------------------
# counts of records since the reset: pushed, due by the plant's time (the count handed out is the
# caller's); then the latency, s, and the ring of the last ACC_CAP records (ACC_OUT each; the
# oldest beyond go, as from sim.sensors.AccelChannel's deque), written twice over (slot i and
# i + ACC_CAP) so that any ACC_CAP consecutive records lie back to back
ACC_W, ACC_D, ACC_LAT = 0, 1, 2
ACC_RING = 3
ACC_CAP = AccelChannel.MAX_BACKLOG
ACC_Q_LEN = ACC_RING + 2 * ACC_CAP * ACC_OUT

G = 9.80665  # standard gravity, m/s^2


@dataclass(frozen=True)
class PlantParams:
    """The plant's constants, from the machine file (one place that reads it for the step)."""

    dt: float
    spool: tuple[float, ...]
    gains: tuple[tuple[float, float], ...]
    stops: tuple[tuple[float, float], ...]
    geom: tuple[float, float, float]
    l3_ret: float
    tele_ratio: float
    L01: float
    ps: float
    margin: float
    area: tuple[tuple[float, float], ...]
    tele_mass_moment: float
    tele_tip_stage: int
    basket_kg: float
    every: tuple[int, int, int]  # refresh, accelerometer, position sampling
    acc_h: float
    qmax: tuple[float, float, float, float]
    noise: tuple[tuple[float, float], ...]  # (std, quantisation) per CHANNELS entry
    pressure_noise: tuple[float, float]
    every_load: int
    boom_moment: tuple[float, float]  # (M0, M1): sum over sections of mass x centre = M0 + M1 l3
    latency: tuple[float, ...] = (0.0,) * 6  # per VIS_GROUPS entry, s
    accel: tuple[float, float] = (0.0, 0.0)  # accelerometer noise std, quantisation
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # its offset x, y and 1.0 if it has one

    @staticmethod
    def boom_mass_moment(sections, l3_ret: float) -> tuple[float, float]:
        """(M0, M1) with sum_k m_k (start_k(l3) + L_k / 2) = M0 + M1 l3 for the layout of
        sim.boom.Layout.starts (stage k starts at k (tip0 + l3 - l3_ret) / (n - 1))."""
        n = len(sections)
        m = [s.length_m * s.mass_per_length_kg_m for s in sections]
        half = sum(mk * s.length_m / 2 for mk, s in zip(m, sections))
        if n == 1:
            return half, 0.0
        tip0 = l3_ret - sections[-1].length_m
        m1 = sum(k * mk for k, mk in enumerate(m)) / (n - 1)
        return half + m1 * (tip0 - l3_ret), m1

    @classmethod
    def from_machine(cls, machine, every_accel: int, every_sample: int) -> PlantParams:
        from awp_console.sim.hydraulics import SpoolZoh
        from awp_console.sim.lift_geometry import LiftGeometry
        from awp_console.sim.sensors import steps_per_sample

        p, hw = machine.plant, machine.hardware
        lc, tc = hw.lift_cylinder, hw.tele_cylinder
        v = hw.valves
        qmax = (v.slew.max_flow_m3s, v.lift.max_flow_m3s, v.tele.max_flow_m3s, v.yaw.max_flow_m3s)
        fs, fy = hw.slew_drive.flow_per_rad_m3, hw.yaw_drive.flow_per_rad_m3
        area = ((fs, fs), (lc.area_piston_m2, lc.area_annulus_m2), (tc.area_piston_m2, tc.area_annulus_m2), (fy, fy))
        jl = machine.limits.joints
        stops = (
            (math.radians(jl.theta1_deg.min), math.radians(jl.theta1_deg.max)),
            (lc.closed_length_m, lc.closed_length_m + lc.stroke_m),
            (0.0, tc.stroke_m),
            (math.radians(jl.theta5_deg.min), math.radians(jl.theta5_deg.max)),
        )
        sp = SpoolZoh.build(p.valves.bandwidth_hz, p.valves.damping, p.step_s)
        g = LiftGeometry.from_machine(machine)
        secs = p.boom.sections
        # masses for the telescope load: stage k moves k times the cylinder (tele_ratio = n-1)
        return cls(
            p.step_s,
            (sp.a11, sp.a12, sp.a21, sp.a22, sp.b1, sp.b2),
            tuple((q / a, q / b) for q, (a, b) in zip(qmax, area)),
            stops,
            (g.L_AO1, g.L_BO1, g.offset),
            machine.geometry.l3_retracted_m,
            machine.geometry.tele_ratio,
            machine.geometry.L_O0O1_m,
            p.valves.supply_pressure_Pa,
            p.valves.compensator_margin_Pa,
            area,
            sum(k * s.length_m * s.mass_per_length_kg_m for k, s in enumerate(secs)),
            len(secs) - 1,
            p.boom.basket_mass_kg,
            (max(1, round(p.modal_refresh_s / p.step_s)), every_accel, every_sample),
            every_accel * p.step_s,
            qmax,
            _noise(machine),
            (p.pressure_sensor.noise_std, p.pressure_sensor.quantization),
            steps_per_sample(p.load_cell.rate_hz, p.step_s, "plant.load_cell"),
            cls.boom_mass_moment(secs, machine.geometry.l3_retracted_m),
            _latency(machine, every_sample * p.step_s),
            (float(machine.sensors.tip_accelerometer.noise_std), float(machine.sensors.tip_accelerometer.quantization)),
            _mount(machine),
        )

    def vector(self, grid: tuple[float, ...]) -> list[float]:
        """The parameter vector P (plain floats), with the modal table's grid."""
        P = [0.0] * PARAM_LEN
        P[DT] = self.dt
        P[SPOOL : SPOOL + 6] = self.spool
        P[GAINS : GAINS + 8] = [g for pair in self.gains for g in pair]
        P[STOPS : STOPS + 8] = [s for pair in self.stops for s in pair]
        P[STOP_BAND : STOP_BAND + 8] = [v for lo, hi in self.stops for v in (lo + 1e-12, hi - 1e-12)]
        P[GEOM : GEOM + 3] = self.geom
        P[L3_RET], P[TELE_RATIO], P[L_O0O1] = self.l3_ret, self.tele_ratio, self.L01
        P[PS], P[MARGIN] = self.ps, self.margin
        P[AREA : AREA + 8] = [a for pair in self.area for a in pair]
        P[TELE_MASS_MOMENT], P[TELE_TIP_STAGE], P[BASKET_KG] = (
            self.tele_mass_moment,
            self.tele_tip_stage,
            self.basket_kg,
        )
        P[EVERY_REFRESH], P[EVERY_ACCEL], P[EVERY_SAMPLE] = self.every
        P[ACC_K], P[ACC_LAG] = 1.0 / (self.acc_h * self.acc_h), self.acc_h
        P[GRID : GRID + 6] = grid
        P[QMAX : QMAX + 4] = self.qmax
        P[GRAVITY] = G
        P[NOISE : NOISE + 18] = [v for pair in self.noise for v in pair]
        P[P_NOISE], P[P_LSB] = self.pressure_noise
        P[EVERY_LOAD] = self.every_load
        P[BOOM_M0], P[BOOM_M1] = self.boom_moment
        P[LATENCY : LATENCY + 6] = self.latency
        P[ACC_NOISE], P[ACC_LSB] = self.accel
        P[MOUNT : MOUNT + 3] = self.mount
        return [float(v) for v in P]


def _latency(machine, sample_s: float) -> tuple[float, ...]:
    """The latency groups' latencies; each must fit the ring of sample records."""
    from awp_console.errors import ConfigError

    s = machine.sensors
    specs = (s.slew_encoder, s.lift_laser, s.tele_laser, s.yaw_encoder, machine.plant.load_cell, s.valve_status)
    out = tuple(float(c.latency_s) for c in specs)
    for name, lat in zip(VIS_GROUPS, out):
        if not 0.0 <= lat <= (RING_CAP - 2) * sample_s:
            where = "plant.load_cell" if name == "load_cell" else f"sensors.{name}"
            raise ConfigError(
                "", f"{where}.latency_s", f"{lat:g} s: the twin holds 0 .. {(RING_CAP - 2) * sample_s:g} s"
            )
    return out


def _mount(machine) -> tuple[float, float, float]:
    off = tuple(float(v) for v in getattr(machine.sensors.tip_accelerometer, "mount_offset_m", (0.0, 0.0, 0.0)))
    return (off[0], off[1], 1.0 if any(off) else 0.0)


def _noise(machine) -> tuple[tuple[float, float], ...]:
    s = machine.sensors
    specs = (
        (s.lift_laser, s.tele_laser, s.slew_encoder, s.yaw_encoder) + (s.valve_status,) * 4 + (machine.plant.load_cell,)
    )
    return tuple((float(c.noise_std), float(c.quantization)) for c in specs)


class _Scalar:
    def __init__(self, i: int, kind=float):
        self.i, self.kind = i, kind

    def __get__(self, obj, cls=None):
        return self if obj is None else self.kind(obj.S[self.i])

    def __set__(self, obj, v) -> None:
        obj.S[self.i] = float(v)


class _Vector:
    def __init__(self, i: int, n: int, kind=float, tuple_out: bool = False):
        self.i, self.n, self.kind, self.tuple_out = i, n, kind, tuple_out

    def __get__(self, obj, cls=None):
        if obj is None:
            return self
        out = [self.kind(v) for v in obj.S[self.i : self.i + self.n]]
        return tuple(out) if self.tuple_out else out

    def __set__(self, obj, v) -> None:
        obj.S[self.i : self.i + self.n] = [float(e) for e in v]


class _Pairs:
    def __init__(self, i: int, n: int):
        self.i, self.n = i, n

    def __get__(self, obj, cls=None):
        if obj is None:
            return self
        s = [float(v) for v in obj.S[self.i : self.i + 2 * self.n]]
        return [(s[2 * k], s[2 * k + 1]) for k in range(self.n)]

    def __set__(self, obj, v) -> None:
        obj.S[self.i : self.i + 2 * self.n] = [float(e) for pair in v for e in pair]


class StateView:
    """Named, plain-float views of the state vector ``self.S`` (copies: assign whole values)."""

    u = _Vector(U, 4)
    y = _Vector(Y, 4)
    yv = _Vector(YV, 4)
    pos = _Vector(POS, 4)
    at_stop = _Vector(AT_STOP, 4, bool)
    th2 = _Scalar(TH2)
    qL, vL, qS, vS = _Scalar(QL), _Scalar(VL), _Scalar(QS), _Scalar(VS)
    n = _Scalar(N, int)
    comp = _Pairs(COMP, 4)
    press = _Pairs(PRESS, 4)
    mode = _Vector(MODE, 4, float, True)
    gamL, gamS, qsL = _Scalar(GAML), _Scalar(GAMS), _Scalar(QSL)
    jL, jS, lever = _Scalar(JL), _Scalar(JS), _Scalar(LEVER)
    zohL = _Vector(ZOHL, 4, float, True)
    zohS = _Vector(ZOHS, 4, float, True)
    payload_kg = _Scalar(PAYLOAD)

    @property
    def th2_hist(self) -> tuple[float, float]:
        return float(self.S[H2A]), float(self.S[H2B])

    @property
    def th1_hist(self) -> tuple[float, float]:
        return float(self.S[H1A]), float(self.S[H1B])

    @property
    def acc_hist(self) -> list[tuple[float, float, float]]:
        h = [float(v) for v in self.S[ACC_HIST : ACC_HIST + 6]]
        return [tuple(h[0:3]), tuple(h[3:6])]
