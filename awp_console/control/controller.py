"""The coordinated controller of the paper's Fig. 2, one tick at ``controller.rate_hz``.

    X_d --IK (eq. 8)--> Theta_d --SDC (eq. 10)--> Theta'_d --eq. 11-12--> Y_d --eq. 13--> U --ramp-->
    --shaper (eqs. 14-19, lift and slew)--> U_s

Inputs are only what the machine's sensors report (a :class:`SensorFrame`) and the operator's
intent (an :class:`OperatorCommand`); the output is the valve flow demand ``U_s``.

Modes (paper section IV):
- ``open_loop``: each stick drives one valve section's flow, as on the original machine;
- ``cartesian``: the sticks set the tip velocity; X_d is integrated from it, starting from the
  measured (deflected) tip pose when the mode is engaged.

Safety (docs/design.md section 7): motion needs ``enable`` held; releasing it, a stale sensor, an
overload or a fault ramps every flow to zero over ``safety.stop_ramp_s`` (through the shaper, so
the boom stops without ringing); e-stop sets zero flow at once, bypasses the shaper and latches
until :meth:`Controller.reset_estop`. The unshaped command U is rate-limited to full flow per
``stop_ramp_s``, so no mode switch or enable press can make a valve command jump.

Faults (docs/interfaces.md, "Faults"): every tick's :class:`ControllerStatus` carries ``reason``
(why motion is not allowed, "" when it is) and ``faults_active`` (J1939 SPN/FMI codes, for DM1).
- Latched until :meth:`reset_estop`: a stale sensor and the sensor plausibility checks
  (:mod:`awp_console.control.plausibility`: jumps, motion not as the valve flow says, valve
  status).
- Held until a neutral command (enable released or sticks centred) re-arms motion: a command
  older than ``safety.deadman_timeout_s`` (``command_age_s`` of :meth:`Controller.step`; a stale
  command that is not enabled is simply neutral), and a ``stop`` the loop passes (loop overrun,
  a failed command source). :meth:`Controller.brake` lets the stop ramp run on for time the loop
  lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np

from awp_console.config.awp import AwpMachine, stale_horizons_s
from awp_console.control import motion_jit
from awp_console.control import motion_kernel as mk
from awp_console.control import shaper_kernel as sk
from awp_console.control.axis import AxisController, AxisDrive
from awp_console.control.deflection import delta_theta2, sag_function
from awp_console.control.kinematics import Actuators, Joints, Kinematics, Pose
from awp_console.control.path_timing import TopSpeeds, describe_overspeed, overspeed
from awp_console.control.plausibility import READINGS, SPN_READING, UNITS, PlausibilityMonitor, params_from_machine
from awp_console.control.shapers import SHAPER_KINDS  # one list, derived from the shaper table
from awp_console.control.shaping import AxisShaper
from awp_console.errors import InputError
from awp_console.jit import entry_point
from awp_console.signals import AXES, SPN_COMMAND, SPN_LOAD, SPN_LOOP, SPN_TILT, Fault, SensorFrame, ValveDemands

Mode = Literal["open_loop", "cartesian"]
MODES = ("open_loop", "cartesian")
_FLOW_MARGIN = 0.85  # share of a valve's flow the Cartesian feedforward may use (rest: PI)
#: proprietary J1939 SPNs of the ECU's own faults (the sensors' and valves' are in plausibility)
# the ECU's own SPNs (signals.py): SPN_COMMAND FMI 9 stale, FMI 2 its source failed;
# SPN_LOOP FMI 9 overrun, FMI 12 an exception in a tick; SPN_LOAD FMI 0 overload
FMI_STALE = 9  # abnormal update rate
FMI_ERRATIC = 2  # data erratic (a reading out of its range)
_new = tuple.__new__  # a named tuple from a tuple of every field, without its Python-level __new__
_STAGE = mk.BLOCK  # the output stage's R | U | O in the controller's arena
_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_T4 = tuple[float, float, float, float]  # a Pose's, Joints' or Actuators' fields, as a plain tuple


@dataclass(frozen=True, slots=True)
class CartesianTarget:
    """A scripted X_d (and its rate) that replaces the stick integration in cartesian mode."""

    pose: Pose
    rate: Pose = Pose(0.0, 0.0, 0.0, 0.0)
    note: str = ""  # what the script did to the path (control/path_timing.py: "path time-scaled ...")


@dataclass(frozen=True, slots=True)
class OperatorCommand:
    """The operator's intent for one tick.

    ``sticks``: four values in [-1, 1]. Open loop: (slew, lift, tele, yaw) flow fractions.
    Cartesian: (vx, vy, vz, phi_rate) fractions of ``limits.cartesian``.
    ``speed``: range multiplier in (0, 1] (creep 0.25, normal 1.0).
    """

    mode: Mode = "open_loop"
    sticks: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    enable: bool = False
    estop: bool = False
    speed: float = 1.0
    target: CartesianTarget | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputError(f"operator command: mode {self.mode!r} is not one of {', '.join(MODES)}")
        if len(self.sticks) != 4:
            raise InputError(f"operator command: expected 4 stick values, got {len(self.sticks)}")
        for name, v in zip(("stick 1 x", "stick 1 y", "stick 2 x", "stick 2 y"), self.sticks):
            if not isinstance(v, (int, float)) or not math.isfinite(v) or not -1.0 <= v <= 1.0:
                raise InputError(f"operator command: joystick value {name} = {v!r} is not a number in [-1, 1]")
        if not isinstance(self.speed, (int, float)) or not 0.0 < self.speed <= 1.0:
            raise InputError(f"operator command: speed {self.speed!r} is not in (0, 1]")


NEUTRAL_COMMAND = OperatorCommand()


class ControllerStatus(NamedTuple):
    """What the console and experiments may show about the ECU's state after a tick.

    A new instance every tick, immutable (a named tuple: built from one tuple in 0.2 us, where a
    slotted dataclass of this size takes 0.9 us and a frozen one 10 us; ``_replace`` makes a
    changed copy). Derived views (``tip``, ``omega_n``, ``zeta``, ``delay_s``) are computed when
    read, not every tick."""

    t_s: float
    mode: str
    enabled: bool  # motion allowed this tick
    joints: Joints  # measured (rigid) joint values
    actuators: Actuators  # measured actuator coordinates Y_a
    sag_rad: float  # predicted rigid-equivalent sag angle (eq. 10 + root; 0 with SDC off)
    x_d: Pose | None  # desired tip (cartesian mode)
    u: tuple[float, ...]  # unshaped flow demand U (after the ramp)
    u_s: tuple[float, ...]  # shaped flow demand U_s sent to the valves
    shaping: tuple[float, float, float, float, float, float]  # omega, zeta, delay: slew, lift
    shaper: str
    sdc: bool
    payload_kg: float
    estop_latched: bool
    clamped: bool  # X_d held at the envelope / a joint limit
    alarms: tuple[str, ...]
    faults: tuple[str, ...]  # latched faults (cleared by the e-stop reset)
    kin: Kinematics
    reason: str = ""  # why motion is not allowed this tick ("" when it is)
    faults_active: tuple[Fault, ...] = ()  # every active fault as SPN/FMI (latched, held, alarms)
    notes: tuple[str, ...] = ()  # scripted path: time-scaled, or faster than an actuator (path_timing)

    @property
    def tip(self) -> Pose:
        """Estimated tip: FK of the measured joints with the SDC sag estimate."""
        j = self.joints
        return self.kin.fk(Joints(j.theta1, j.theta2 + self.sag_rad, j.l3, j.theta5))

    @property
    def omega_n(self) -> dict[str, float]:
        """Current shaper design frequency per shaped axis, rad/s."""
        return {"slew": self.shaping[0], "lift": self.shaping[1]}

    @property
    def zeta(self) -> dict[str, float]:
        return {"slew": self.shaping[2], "lift": self.shaping[3]}

    @property
    def delay_s(self) -> dict[str, float]:
        """Current last-impulse delay per shaped axis, s."""
        return {"slew": self.shaping[4], "lift": self.shaping[5]}


class Controller:
    """The ECU logic. Create once per machine; call :meth:`step` every ``1/rate_hz`` s."""

    # the motion state that reset() (re)sets
    _x_d: Pose | None  # the desired pose X_d; None until engaged from the measured pose
    _j_d: Joints | None  # rigid joints of X_d (previous tick)
    _mode: str

    def __init__(self, machine: AwpMachine, *, shaper: str = "tvzv", sdc: bool = True):
        self.machine = machine
        c = machine.controller
        self.rate_hz = c.rate_hz
        self.dt_s = 1.0 / c.rate_hz
        self.kin = Kinematics(machine)
        hw = machine.hardware
        v = hw.valves
        lift, tele = hw.lift_cylinder, hw.tele_cylinder
        r = machine.geometry.tele_ratio
        self.drives = (
            AxisDrive(hw.slew_drive.flow_per_rad_m3, hw.slew_drive.flow_per_rad_m3, v.slew.max_flow_m3s),
            AxisDrive(lift.area_piston_m2, lift.area_annulus_m2, v.lift.max_flow_m3s),
            # the telescope axis is controlled in l3 (Table I); cylinder moves l3 / tele_ratio
            AxisDrive(tele.area_piston_m2 / r, tele.area_annulus_m2 / r, v.tele.max_flow_m3s),
            AxisDrive(hw.yaw_drive.flow_per_rad_m3, hw.yaw_drive.flow_per_rad_m3, v.yaw.max_flow_m3s),
        )
        g = c.axis
        motion = motion_jit.kernel() if self.kin.closed_form else None
        stage = motion_jit.output_kernel()
        # the compiled calls' one array (numba unboxes each array argument at about 0.2 us):
        # the motion block (P | AX | O, motion_kernel.cartesian), then the output stage's R | U | O
        # at _STAGE (shaper_kernel.output_stage); the attributes are views into it
        self._arena = np.zeros(mk.BLOCK + sk.STAGE_SIZE)
        self._ax_state: Any = [0.0] * (4 * mk.AXIS_STATE)  # the four axes' state, shared with motion
        if motion is not None:
            self._ax_state = self._arena[mk.AX0 : mk.OUT0]
        self.axes = tuple(
            AxisController(gains, drive, self.dt_s, self._ax_state, mk.AXIS_STATE * i)
            for i, (gains, drive) in enumerate(zip((g.slew, g.lift, g.tele, g.yaw), self.drives))
        )
        self._max_flow = tuple(d.max_flow_m3s for d in self.drives)
        self._flow_caps = tuple(
            (d.flow_per_unit_pos, d.flow_per_unit_neg, _FLOW_MARGIN * d.max_flow_m3s) for d in self.drives
        )
        self._ramp_step = tuple(q * self.dt_s / c.safety.stop_ramp_s for q in self._max_flow)
        self._stale_after = stale_horizons_s(machine)
        self._stale_t = tuple(self._stale_after[k] for k in READINGS)
        self._shaper_kind = "none"
        fixed = (c.fixed_zv.omega_rad_s, c.fixed_zv.zeta)
        db = v.deadband_frac  # the shaped demands carry what falls inside the valve's deadband
        self.shapers = {
            "slew": AxisShaper(
                "none", c.rate_hz, table=c.shaper.slew, fixed=fixed, deadband_m3s=db * v.slew.max_flow_m3s
            ),
            "lift": AxisShaper(
                "none", c.rate_hz, table=c.shaper.lift, fixed=fixed, deadband_m3s=db * v.lift.max_flow_m3s
            ),
        }
        self._slew_shaper, self._lift_shaper = self.shapers["slew"], self.shapers["lift"]
        self.set_shaper(shaper)
        self.sdc = sdc
        self._deflection = c.deflection
        self._sag = sag_function(c.deflection)  # delta_theta2 with this estimate
        self._l3_0, self._tele_ratio = machine.geometry.l3_retracted_m, machine.geometry.tele_ratio
        self._open_db = c.open_loop_deadband
        self.payload_kg = c.payload_kg
        lim = machine.limits.cartesian
        self._v_max = (lim.v_xy_max_mps, lim.v_xy_max_mps, lim.v_z_max_mps, math.radians(lim.phi_rate_max_deg_s))
        self._brake_s = c.safety.stop_ramp_s
        self._overload_kg = c.safety.overload_factor * machine.rated_payload_kg
        self._use_load_cell = c.payload_from_load_cell
        self._load_alpha = min(1.0, self.dt_s / c.load_filter_s)
        self._load_stale_s = 1.0  # a load reading older than this falls back to payload_kg
        self._load_filt: float | None = None
        self._overload_hold_s = c.safety.overload_hold_s
        self._tilt_limit_deg = c.safety.tilt_limit_deg
        # a load-cell reading outside this range is a failed cell (a broken wire reads below zero)
        self._load_range = (-0.1 * machine.rated_payload_kg, 3.0 * machine.rated_payload_kg)
        self._deadman_s = c.safety.deadman_timeout_s
        self.plausibility = PlausibilityMonitor(params_from_machine(machine, self.kin), self.dt_s)
        # each position reading's possible range: its travel (end stops) widened by a twentieth of
        # it on each side (noise, quantisation, a sensor mounted a little off); NaN fails it too
        box: list[float] = []
        for ch in self.plausibility.p.channels:
            margin = 0.05 * (ch.hi - ch.lo)
            box += (ch.lo - margin, ch.hi + margin)
        self._reading_box = tuple(box)
        self._good: tuple[float, float, float, float] | None = None  # the last readings inside it
        self._top = TopSpeeds.from_machine(machine)  # a scripted target beyond these is flagged
        self._notes: tuple[str, ...] = ()
        jl = machine.limits.joints
        rad = math.radians
        self._joint_ranges = (
            (rad(jl.theta1_deg.min), rad(jl.theta1_deg.max)),
            (rad(jl.theta2_deg.min), rad(jl.theta2_deg.max)),
            (jl.l3_m.min, jl.l3_m.max),
            (rad(jl.theta5_deg.min), rad(jl.theta5_deg.max)),
        )
        # the compiled Cartesian path and measurement (motion_kernel; None: the Python path only)
        self._motion: Any = None
        self._measure: Any = None
        K = self._arena
        sl, li = self._slew_shaper, self._lift_shaper
        if motion is not None and sl._A is not None and li._A is not None:
            K[: mk.SIZE] = mk.pack(
                self.kin,
                self.dt_s,
                self._brake_s,
                self._flow_caps,
                self._joint_ranges,
                (a._k for a in self.axes),
                c.deflection,
            )
            self._motion_out = K[mk.OUT0 : mk.BLOCK]
            args = (K, sl._A, sl._n_g, li._A, li._n_g, False, *([0.0] * 4), False, *([0.0] * 5), *([0.0] * 4), False)
            self._motion = entry_point(motion, *args, *([0.0] * 8))
            measure = motion_jit.measure_kernel()  # reads P, the array's head
            self._measure = entry_point(measure, K, 0.0, 0.0, 0.0, False) if measure is not None else None
        # the compiled output stage (shaper_kernel.output_stage: the ramp and both shapers; None: Python)
        self._output: Any = None
        self._u: Any = [0.0, 0.0, 0.0, 0.0]  # U after the ramp (an array for the compiled stage)
        if stage is not None and sl._A is not None and li._A is not None:
            o = _STAGE
            K[o : o + 4] = self._ramp_step
            self._u = K[o + 4 : o + 8]
            self._output_out = K[o + 8 : o + sk.STAGE_SIZE]
            self._output = entry_point(stage, K, o, sl._A, sl._n_g, li._A, li._n_g, *([0.0] * 7))
        self.reset()

    # -- settings ---------------------------------------------------------------------------
    def set_shaper(self, kind: str) -> None:
        if kind not in SHAPER_KINDS:
            raise InputError(f"shaper {kind!r} is not one of {', '.join(SHAPER_KINDS)}")
        self._shaper_kind = kind
        for s in self.shapers.values():
            s.set_kind(kind)

    @property
    def shaper_kind(self) -> str:
        return self._shaper_kind

    def set_sdc(self, on: bool) -> None:
        self.sdc = bool(on)
        self._x_d = None  # re-engage from the measured pose: no jump when SDC toggles mid-move

    def set_payload(self, payload_kg: float) -> None:
        if not math.isfinite(payload_kg) or payload_kg < 0:
            raise InputError(f"payload {payload_kg!r} kg must be a number >= 0")
        self.payload_kg = float(payload_kg)
        self._load_filt = None  # a fresh load-cell reading, if any, takes over again
        self._x_d = None

    def reset(self) -> None:
        """Back to rest: no X_d, integrators cleared, shapers refilled with zero, e-stop cleared."""
        for a in self.axes:
            a.reset()
        for s in self.shapers.values():
            s.bypass(0.0)
        self._u[:] = (0.0, 0.0, 0.0, 0.0)  # in place: the compiled output stage holds it
        self._x_d = None
        self._j_d = None
        self._mode = "open_loop"
        self._estop_latched = False
        self._faults: list[str] = []
        self._faults_t: tuple[str, ...] = ()  # the same, as the status shows them
        self._fault_codes: tuple[Fault, ...] = ()  # the latched faults as codes
        self._hold: Fault | None = None  # stale command / loop stop: until a neutral command
        self._overload_since: float | None = None
        self._sent = (0.0, 0.0, 0.0, 0.0)
        self.plausibility.reset()
        self.status: ControllerStatus | None = None

    def reset_estop(self) -> None:
        """Clear a latched e-stop and the latched faults (the operator's reset)."""
        self._estop_latched = False
        self._faults = []
        self._faults_t = ()
        self._fault_codes = ()
        self.plausibility.reset()

    def _latch(self, fault: Fault) -> None:
        """Latch ``fault`` (once per SPN/FMI) until the e-stop reset."""
        for f in self._fault_codes:
            if f.spn == fault.spn and f.fmi == fault.fmi:
                return
        self._fault_codes += (fault,)
        self._faults.append(fault.text)
        self._faults_t = tuple(self._faults)

    @property
    def hold(self) -> Fault | None:
        """The stop waiting for a neutral command (stale command, loop overrun, failed source)."""
        return self._hold

    def brake(self, elapsed_s: float) -> None:
        """Run the stop ramp on for ``elapsed_s`` the loop lost (an overrun): U moves that far
        toward zero; a loss of a whole ``stop_ramp_s`` or more zeroes U and the shapers at once."""
        if not elapsed_s > 0.0:
            return
        if elapsed_s >= self._brake_s:
            self._u[:] = (0.0, 0.0, 0.0, 0.0)
            for s in self.shapers.values():
                s.bypass(0.0)
            return
        k = elapsed_s / self.dt_s
        u = self._u
        for i, step in enumerate(self._ramp_step):
            d = step * k
            u[i] = u[i] - d if u[i] > d else u[i] + d if u[i] < -d else 0.0

    def _out_of_range(self, values: _T4) -> _T4:
        """Latch a data-erratic fault for each position reading outside its possible range
        (``_reading_box``); the values to compute this tick on: the last good ones (the
        middle of the range before any), so the stop ramps down from finite numbers."""
        box, good = self._reading_box, self._good
        out = []
        for i, (name, unit, v) in enumerate(zip(READINGS, UNITS, values)):
            lo, hi = box[2 * i], box[2 * i + 1]
            if lo <= v <= hi:
                out.append(v)
                continue
            self._latch(
                Fault(
                    SPN_READING[name],
                    FMI_ERRATIC,
                    f"implausible {name}: reading {v!r} {unit} outside its possible range "
                    f"[{lo:.4g}, {hi:.4g}] {unit} (FMI 2)",
                )
            )
            out.append(good[i] if good is not None else 0.5 * (lo + hi))
        return out[0], out[1], out[2], out[3]

    # -- the tick ---------------------------------------------------------------------------
    def measured(self, frame: SensorFrame) -> tuple[Actuators, Joints]:
        kin = self.kin
        a = Actuators(
            frame.theta1_rad.value,
            frame.l_ab_m.value,
            kin.l3_from_stroke(frame.tele_stroke_m.value),
            frame.theta5_rad.value,
        )
        return a, kin.to_joints(a)

    def sag(self, j: Joints) -> float:
        """Predicted rigid-equivalent sag angle at measured joints ``j`` (0 with SDC off)."""
        if not self.sdc:
            return 0.0
        return delta_theta2(j.l3, j.theta2, self.machine.controller.deflection, self.payload_kg)

    def estimated_tip(self, j: Joints, sag: float | None = None) -> Pose:
        """Tip pose estimate: the rigid boom rotated by the predicted sag (eq. 10 + root)."""
        d = self.sag(j) if sag is None else sag
        return self.kin.fk(Joints(j.theta1, j.theta2 + d, j.l3, j.theta5))

    def step(
        self,
        t_s: float,
        frame: SensorFrame,
        cmd: OperatorCommand,
        command_age_s: float = 0.0,
        stop: Fault | None = None,
    ) -> ValveDemands:
        """One tick at time ``t_s``. ``command_age_s``: the command's age on the loop's clock;
        ``stop``: a fault of the loop that stops motion this tick (held until re-armed)."""
        kin = self.kin
        t1, l_ab, stroke, t5 = frame.theta1_rad[0], frame.l_ab_m[0], frame.tele_stroke_m[0], frame.theta5_rad[0]
        b0, b1, b2, b3, b4, b5, b6, b7 = self._reading_box
        if b0 <= t1 <= b1 and b2 <= l_ab <= b3 and b4 <= stroke <= b5 and b6 <= t5 <= b7:
            self._good = (t1, l_ab, stroke, t5)
        else:  # NaN, infinite or far outside the travel: latched, the tick computed on the last good values
            t1, l_ab, stroke, t5 = self._out_of_range((t1, l_ab, stroke, t5))
        l3 = self._l3_0 + self._tele_ratio * stroke  # kin.l3_from_stroke written out
        y_a = _new(Actuators, (t1, l_ab, l3, t5))  # measured() written out
        measure = self._measure
        if measure is not None:  # motion_kernel.measure: theta2 and the sag in one compiled call
            theta2, sag = measure(self._arena, l_ab, l3, self.payload_kg, self.sdc)
            if theta2 != theta2 or sag != sag:  # the Python functions raise their errors
                theta2 = kin.theta2_from_l_ab(l_ab)
                sag = self._sag(l3, theta2, self.payload_kg)
        else:
            theta2 = kin.theta2_from_l_ab(l_ab)
            # eq. 10 + root term at the measured l3, theta2 (used twice below; sag() written out)
            sag = self._sag(l3, theta2, self.payload_kg) if self.sdc else 0.0
        j_a = _new(Joints, (t1, theta2, l3, t5))
        h1, h2, h3, h4 = self._stale_t
        stale_spns: tuple[int, ...] = ()
        if (
            t_s - frame.theta1_rad[1] > h1
            or t_s - frame.l_ab_m[1] > h2
            or t_s - frame.tele_stroke_m[1] > h3
            or t_s - frame.theta5_rad[1] > h4
        ):
            sa = self._stale_after
            for name, r in frame.readings().items():
                if t_s - r.t_s > sa[name]:
                    self._latch(Fault(SPN_READING[name], FMI_STALE, f"stale sensor {name}"))
                    stale_spns += (SPN_READING[name],)
        mon = self.plausibility
        new = mon.check(t_s, frame, self._sent)
        if new:
            for f in new:
                if f.spn not in stale_spns:  # a held (stale) value's "motion" is its staleness, reported above
                    self._latch(f)
        if stop is None and mon.fail_safe is not None:
            stop = mon.fail_safe  # a valve went neutral on its own: hold until it and a neutral command agree
        load = frame.load_kg
        alarms: list[str] | tuple[()] = ()  # a list once there is one
        alarm_codes: list[Fault] | tuple[()] = ()
        if load is not None:
            lv = load[0]
            lo, hi = self._load_range
            if not lo <= lv <= hi:
                self._latch(Fault(SPN_LOAD, FMI_ERRATIC, f"load cell failed: reading {lv:.0f} kg out of range"))
            else:
                if self._use_load_cell and t_s - load[1] <= self._load_stale_s:
                    x = 0.0 if 0.0 > lv else lv  # max(lv, 0.0)
                    filt = self._load_filt
                    if filt is None:
                        filt = x
                    else:
                        filt += (x - filt) * self._load_alpha
                    self._load_filt = filt
                    self.payload_kg = filt
                if lv > self._overload_kg:
                    if self._overload_since is None:
                        self._overload_since = t_s
                    if t_s - self._overload_since >= self._overload_hold_s:
                        alarms = [
                            f"overload: basket load {lv:.0f} kg > "
                            f"{self._overload_kg:.0f} kg ({self.machine.rated_payload_kg:.0f} kg rated)"
                        ]
                        alarm_codes = [Fault(SPN_LOAD, 0, alarms[0])]
                else:
                    self._overload_since = None
        tilt = frame.tilt_deg
        if tilt is not None and not abs(tilt.value) <= self._tilt_limit_deg:  # NaN included
            tv = tilt.value
            text = (
                f"tilt: chassis at {abs(tv):.1f} deg > {self._tilt_limit_deg:.1f} deg"
                if tv == tv
                else f"tilt sensor failed: reading {tv!r} deg is not a number"
            )
            alarms = [*alarms, text]
            alarm_codes = [*alarm_codes, Fault(SPN_TILT, 0, text)]
        if cmd.estop:
            self._estop_latched = True
        if cmd.mode != self._mode:
            self._mode = cmd.mode
            self._x_d = None  # re-engage from the measured pose
        enable = cmd.enable
        if stop is not None:
            self._hold = stop
            enable = False
        elif enable and command_age_s > self._deadman_s:
            self._hold = Fault(SPN_COMMAND, FMI_STALE, "command stale")
            enable = False
        elif self._hold is not None:
            s = cmd.sticks
            if not enable or (cmd.target is None and not (s[0] or s[1] or s[2] or s[3])):
                self._hold = None  # a neutral command re-arms motion
            else:
                enable = False
        motion = enable and not self._estop_latched and not self._faults and not alarms

        clamped = False
        self._notes = ()
        slew_s, lift_s = self._slew_shaper, self._lift_shaper
        stage = self._output
        # the compiled output stage runs unless e-stop bypasses it or a kind switch is pending
        compiled_stage = (
            stage is not None and not self._estop_latched and slew_s._pending is None and lift_s._pending is None
        )
        staged: int | None = None  # the output stage's code, when the Cartesian kernel ran it
        if self._estop_latched:
            target = _ZERO4
        elif not motion:
            target = _ZERO4
            self._x_d = None
            for a in self.axes:
                a.reset()
        elif cmd.mode == "open_loop":
            target = self._open_loop(cmd)
            self._x_d = None
        else:
            target, clamped, staged = self._cartesian(cmd, y_a, j_a, sag, l3, theta2, compiled_stage)

        # rate limit U (bumpless mode switches, ramped stops), then shape lift and slew
        if compiled_stage:
            m = self.payload_kg  # eq. 14 scheduled on l3 and the payload estimate (load cell)
            if staged is not None:
                code = staged
            else:
                code = stage(
                    self._arena,
                    _STAGE,
                    slew_s._A,
                    slew_s._n_g,
                    lift_s._A,
                    lift_s._n_g,
                    target[0],
                    target[1],
                    target[2],
                    target[3],
                    l3,
                    m,
                    theta2,
                )
            if code != sk.OK:  # the Python path's error, as AxisShaper.step raises it
                if code == sk.SLEW_NOT_FINITE:
                    slew_s.step(self._u[0], l3, m, theta2)
                if code == sk.LIFT_NOT_FINITE:
                    lift_s.step(self._u[1], l3, m, theta2)
                raise (slew_s if code == sk.SLEW_NO_L3 else lift_s).no_l3(l3)
            o = self._output_out.tolist()
            u_t = (o[0], o[1], o[2], o[3])
            u_s = (o[4], o[5], o[2], o[3])
            shaping = (o[6], o[9], o[7], o[10], o[8], o[11])
        else:
            u_t, u_s, shaping = self._output_python(target, l3, theta2)
        self._sent = u_s
        if motion:
            reason = ""
            active = self._fault_codes
        else:
            active = self._fault_codes
            hold = self._hold
            if hold is not None:
                active = active + (hold,)
            if alarms:
                active = active + tuple(alarm_codes)
            reason = (
                "e-stop"
                if self._estop_latched
                else self._faults[0]
                if self._faults
                else alarms[0]
                if alarms
                else hold.text
                if hold is not None
                else "enable released"
                if not cmd.enable
                else "stopped"
            )
        self.status = _new(
            ControllerStatus,
            (
                t_s,
                self._mode,
                motion,
                j_a,
                y_a,
                sag,
                self._x_d,
                u_t,
                u_s,
                shaping,
                self._shaper_kind,
                self.sdc,
                self.payload_kg,
                self._estop_latched,
                clamped,
                tuple(alarms) if alarms else (),
                self._faults_t,
                self.kin,
                reason,
                active,
                self._notes,
            ),
        )
        return _new(ValveDemands, (u_s[0], u_s[1], u_s[2], u_s[3], t_s))

    def _output_python(
        self, target: _T4, l3: float, theta2: float
    ) -> tuple[_T4, tuple[float, float, float, float], tuple[float, float, float, float, float, float]]:
        """The output stage as Python (shaper_kernel.output_stage's reference): ramp U toward ``target``,
        then shape the slew and lift flows; (U, U_s, the shapers' (omega, zeta, delay))."""
        u = self._u
        r0, r1, r2, r3 = self._ramp_step
        du = target[0] - u[0]
        u[0] += r0 if du > r0 else -r0 if du < -r0 else du
        du = target[1] - u[1]
        u[1] += r1 if du > r1 else -r1 if du < -r1 else du
        du = target[2] - u[2]
        u[2] += r2 if du > r2 else -r2 if du < -r2 else du
        du = target[3] - u[3]
        u[3] += r3 if du > r3 else -r3 if du < -r3 else du
        slew_s, lift_s = self._slew_shaper, self._lift_shaper
        if self._estop_latched:  # e-stop bypasses the shaper and the ramp
            u[0] = u[1] = u[2] = u[3] = 0.0
            u_s = (slew_s.bypass(0.0), lift_s.bypass(0.0), 0.0, 0.0)
        else:
            m = self.payload_kg  # eq. 14 scheduled on l3 and the payload estimate (load cell)
            u_s = (slew_s.step(u[0], l3, m, theta2), lift_s.step(u[1], l3, m, theta2), float(u[2]), float(u[3]))
        ws, zs, ds = slew_s.shown()
        wl, zl, dl = lift_s.shown()
        return (float(u[0]), float(u[1]), float(u[2]), float(u[3])), u_s, (ws, wl, zs, zl, ds, dl)

    def _open_loop(self, cmd: OperatorCommand) -> tuple[float, float, float, float]:
        db = self._open_db
        out = []
        for stick, qmax in zip(cmd.sticks, self._max_flow):
            mag = abs(stick)
            frac = 0.0 if mag <= db else (mag - db) / (1.0 - db)
            out.append(math.copysign(frac * cmd.speed * qmax, stick) if frac else 0.0)
        return out[0], out[1], out[2], out[3]

    def _cartesian(
        self, cmd: OperatorCommand, y_a: Actuators, j_a: Joints, sag: float, l3: float, theta2: float, fuse: bool
    ) -> tuple[tuple[float, float, float, float], bool, int | None]:
        """(the four axes' flows, clamped, the output stage's code when the compiled path ran it
        too: with ``fuse``, at the measured ``l3`` and ``theta2``; else None)."""
        kin, dt = self.kin, self.dt_s
        if self._x_d is None:  # engage: X_d from the measured (deflected) tip, as in the paper
            self._x_d = self.estimated_tip(j_a, sag)
            self._j_d = None
            for a in self.axes:
                a.reset()
        x = self._x_d
        motion = self._motion
        if motion is not None and cmd.target is None:  # the compiled path (motion_kernel)
            k = cmd.speed
            vm = self._v_max
            s = cmd.sticks
            jd = self._j_d
            has_jd = jd is not None
            j = jd if jd is not None else _ZERO4
            sl, li = self._slew_shaper, self._lift_shaper
            code = motion(
                self._arena,
                sl._A,
                sl._n_g,
                li._A,
                li._n_g,
                fuse,
                x[0],
                x[1],
                x[2],
                x[3],
                has_jd,
                j[0],
                j[1],
                j[2],
                j[3],
                j_a[0],
                s[0] * vm[0] * k,
                s[1] * vm[1] * k,
                s[2] * vm[2] * k,
                s[3] * vm[3] * k,
                bool(s[0] or s[1] or s[2] or s[3]),
                sag,
                y_a[0],
                y_a[1],
                y_a[2],
                y_a[3],
                l3,
                self.payload_kg,
                theta2,
            )
            if code != mk.FALLBACK:
                o = self._motion_out.tolist()
                self._x_d = _new(Pose, (o[0], o[1], o[2], o[3]))
                self._j_d = _new(Joints, (o[4], o[5], o[6], o[7]))
                return (o[8], o[9], o[10], o[11]), False, code if fuse else None
            # the envelope clamps X_d: the Python path below (the kernel changed nothing)
        jr: _T4 | None = None  # joint rates of the stick rate, when _limit_rate has them
        rate: _T4  # the tick's X_d rate: a Pose or its plain tuple (x, y, z, phi)
        if cmd.target is not None:
            x_new, rate = cmd.target.pose, cmd.target.rate
        else:
            k = cmd.speed
            vm = self._v_max
            s = cmd.sticks
            rate = (s[0] * vm[0] * k, s[1] * vm[1] * k, s[2] * vm[2] * k, s[3] * vm[3] * k)
            if s[0] or s[1] or s[2] or s[3]:
                rate, jr = self._limit_rate(self._j_d or kin.ik_clamped(x, j_a.theta1)[0], rate)
            x_new = _new(Pose, (x[0] + rate[0] * dt, x[1] + rate[1] * dt, x[2] + rate[2] * dt, x[3] + rate[3] * dt))
        j_d, clamped = kin.ik_clamped(x_new, j_a.theta1)  # Theta_d (eq. 8)
        if clamped:  # hold X_d at the reachable pose: stop at the envelope, never jump
            x_new = kin.fk(j_d)
            rate = _ZERO4
            jr = None
        self._x_d = x_new
        self._j_d = j_d
        if sag:  # Theta'_d = Theta_d - delta Theta (Fig. 2), eq. 10 at the measured l3, theta2
            j_d = _new(Joints, (j_d[0], j_d[1] - sag, j_d[2], j_d[3]))
        y_d, lever = kin.to_actuators_lever(j_d)  # Y_d (eqs. 11-12) and dL_AB/dtheta2 at Theta'_d
        if jr is None:  # actuator_rates(j_d, rate), its lever shared with Y_d
            jr = kin.joint_rates(j_d, rate)
        # else: the Jacobian of the previous X_d (one tick, <= 5 mm away): feedforward only
        ydot = (jr[0], lever * jr[1], jr[2], jr[3])  # Y_d's rate (an Actuators' fields)
        if cmd.target is not None:  # a scripted path: say if it was slowed or asks too much
            ydot_a = _new(Actuators, ydot)
            need, axis = overspeed(ydot_a, self._top)
            note = cmd.target.note
            if need > 1.0:
                note = (
                    (note + "; " if note else "")
                    + "target faster than the actuators: "
                    + describe_overspeed(ydot_a, self._top, axis)
                )
            if note:
                self._notes = (note,)
        ax = self.axes
        q = (
            ax[0].step(y_d[0], ydot[0], y_a[0]),
            ax[1].step(y_d[1], ydot[1], y_a[1]),
            ax[2].step(y_d[2], ydot[2], y_a[2]),
            ax[3].step(y_d[3], ydot[3], y_a[3]),
        )
        return q, clamped, None

    def _limit_rate(self, j: Joints, rate: _T4) -> tuple[_T4, _T4]:
        """Scale the operator's Cartesian rate down (direction kept, so the path stays straight):
        - so that no actuator needs more than ``_FLOW_MARGIN`` of its valve's flow (coordinated
          motion: the slowest axis sets the pace instead of saturating and bending the path);
        - so that X_d can stop before a joint limit (linear braking zone of one ``stop_ramp_s``
          of travel) instead of hitting it at full speed.
        ``j``: the rigid joints of the current X_d. Returns the rate and its joint rates (plain
        4-tuples: Pose's and Joints' fields)."""
        jr, lever = self.kin.joint_rates_lever(j, rate)
        # actuator speeds: the lift's joint rate becomes the cylinder's (eq. 11)
        speeds = (jr[0], lever * jr[1], jr[2], jr[3])
        scale = 1.0
        # flow needed / flow allowed per axis, with the area of the direction of motion
        for v, (p, n, m) in zip(speeds, self._flow_caps):
            r = (v * p if v >= 0.0 else -v * n) / m
            if r * scale > 1.0:
                scale = 1.0 / r
        # braking zones, the four joints in turn: X_d stops within one stop ramp of a limit
        brake = scale * self._brake_s
        for v, q, (lo, hi) in zip(jr, j, self._joint_ranges):
            if v > 0.0:
                travel, dist = v * brake, hi - q
            else:
                travel, dist = -v * brake, q - lo
            if travel > 1e-12 and dist < travel:
                f = (0.0 if dist < 0.0 else dist) / travel  # max(dist, 0.0), -0.0 and NaN included
                scale *= f
                brake *= f
        if scale >= 1.0:
            return rate, jr
        return (
            (rate[0] * scale, rate[1] * scale, rate[2] * scale, rate[3] * scale),
            (jr[0] * scale, jr[1] * scale, jr[2] * scale, jr[3] * scale),
        )


__all__ = [
    "AXES",
    "CartesianTarget",
    "Controller",
    "ControllerStatus",
    "FMI_STALE",
    "MODES",
    "NEUTRAL_COMMAND",
    "OperatorCommand",
    "SHAPER_KINDS",
    "SPN_COMMAND",
    "SPN_LOAD",
    "SPN_LOOP",
]
