"""Sensor plausibility: is each actuator reading physically possible, and is the machine moving
as it was told to? Pure logic with explicit time; parameters from the machine file
(``controller.safety.plausibility``, the hardware section and the sensors' noise).

Three checks per actuator (axis order slew, lift, tele, yaw; readings theta1_rad, l_ab_m,
tele_stroke_m, theta5_rad):

1. **jump** (FMI 2, data erratic): between two samples a reading may move at most
   ``speed_margin`` x its actuator's top speed (valve max flow over the smallest area, or over
   displacement * gear) x the time between the samples, plus ``noise_sigmas`` sigma of the
   sensor's noise (of a difference of two samples) and two quantization steps.
2. **motion not as commanded** (FMI 7): within each ``motion_window_s`` (windows back to back)
   the reading's travel must match the travel that the valve's measured flow gives (the demand
   sent, when the valve status is not fresh) within ``motion_tol_s`` of travel at top speed. Motion nobody commanded, motion opposite
   to the demand and a drifting sensor all show here.
3. **valve status** (FMI 7): a valve section reporting a fault code != 0, or its measured flow
   differing from the demand (delayed by the valve status latency plus one tick and lagged by
   ``valve_lag_s``) by more than ``flow_tol_frac`` of its max flow for ``flow_window_s``. A
   shortfall near the end of an actuator's travel (an end stop) is not a fault. In monitor mode
   (``demands_applied`` False: someone else drives the valves) only checks 1 and 2 on measured
   flow run. The codes of :data:`VALVE_FAIL_SAFE` (the valve node went neutral because the
   ECU's command was stale or invalid, e.g. at start-up or after a stall of the ECU) are not a
   latched fault: :attr:`PlausibilityMonitor.fail_safe` holds motion while a valve reports one.

:meth:`PlausibilityMonitor.check` returns the new faults of a tick (usually None); the controller
latches them (controlled stop until the e-stop reset). SPNs: docs/interfaces.md, "Faults".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from awp_console.control import motion_jit
from awp_console.control import plausibility_kernel as pk
from awp_console.jit import entry_point
from awp_console.signals import SPN_READING as SPN_READING  # re-exported: the controller's import
from awp_console.signals import SPN_VALVE, Fault, Reading, SensorFrame, ValveStatus

#: proprietary J1939 SPNs (520192+), docs/interfaces.md
FMI_ERRATIC = 2  # data erratic, intermittent or incorrect
FMI_NOT_AS_COMMANDED = 7  # mechanical system not responding or out of adjustment
#: valve node fault bits that mean "I went neutral because of your command" (bit 0 stale, bit 1
#: invalid: assets/can/awp.dbc, ValveStatus Fault, a bit field): a stop until the bits clear and a
#: neutral command re-arms, not a latched valve fault; any other bit is a valve fault
VALVE_FAIL_SAFE_BITS = 0b11
VALVE_FAIL_SAFE = (1, 2, 3)  # the codes made of those bits alone
READINGS = ("theta1_rad", "l_ab_m", "tele_stroke_m", "theta5_rad")
VALVES = ("slew", "lift", "tele", "yaw")
if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine
    from awp_console.control.kinematics import Kinematics

UNITS = ("rad", "m", "m", "rad")
_NO_STATUS = ValveStatus(0.0, 0.0, 0.0)  # stands in when a frame has no valve status


@dataclass(frozen=True, slots=True)
class Channel:
    """One actuator's reading and valve, in the reading's unit (m or rad)."""

    reading: str  # field of SensorFrame
    valve: str  # valve section name
    v_max: float  # top speed of the reading, unit/s (without margin)
    jump_noise: float  # noise allowance of a jump between two samples, unit
    rate_per_flow_pos: float  # reading rate per m^3/s of positive flow
    rate_per_flow_neg: float  # reading rate per m^3/s of negative flow
    max_flow_m3s: float
    lo: float  # the reading at the actuator's end stops
    hi: float


@dataclass(frozen=True, slots=True)
class PlausibilityParams:
    channels: tuple[Channel, Channel, Channel, Channel]
    speed_margin: float
    motion_window_s: float
    motion_tol_s: float
    valve_lag_s: float
    valve_delay_s: float  # valve status latency (the command's tick is added by the monitor)
    valve_stale_s: float  # a valve status older than this is not used
    flow_tol_frac: float
    flow_window_s: float


def params_from_machine(machine: AwpMachine, kin: Kinematics) -> PlausibilityParams:
    """The check parameters of an AWP machine (``kin``: its :class:`Kinematics`)."""
    hw, sen = machine.hardware, machine.sensors
    p = machine.controller.safety.plausibility
    jl = machine.limits.joints
    v = hw.valves
    lift, tele = hw.lift_cylinder, hw.tele_cylinder
    slew_k, yaw_k = hw.slew_drive.flow_per_rad_m3, hw.yaw_drive.flow_per_rad_m3
    l_ab = sorted((kin.l_ab(math.radians(jl.theta2_deg.min)), kin.l_ab(math.radians(jl.theta2_deg.max))))
    stroke = sorted((kin.stroke_from_l3(jl.l3_m.min), kin.stroke_from_l3(jl.l3_m.max)))
    spec = (  # (sensor, valve, area +, area -, range)
        (sen.slew_encoder, v.slew, slew_k, slew_k, (math.radians(jl.theta1_deg.min), math.radians(jl.theta1_deg.max))),
        (sen.lift_laser, v.lift, lift.area_piston_m2, lift.area_annulus_m2, tuple(l_ab)),
        (sen.tele_laser, v.tele, tele.area_piston_m2, tele.area_annulus_m2, tuple(stroke)),
        (sen.yaw_encoder, v.yaw, yaw_k, yaw_k, (math.radians(jl.theta5_deg.min), math.radians(jl.theta5_deg.max))),
    )
    chans = []
    for (s, valve, a_pos, a_neg, (lo, hi)), reading, name in zip(spec, READINGS, VALVES):
        q = valve.max_flow_m3s
        chans.append(
            Channel(
                reading,
                name,
                q / min(a_pos, a_neg),
                p.noise_sigmas * math.sqrt(2.0) * s.noise_std + 2.0 * s.quantization,
                1.0 / a_pos,
                1.0 / a_neg,
                q,
                lo,
                hi,
            )
        )
    vs = sen.valve_status
    c_slew, c_lift, c_tele, c_yaw = chans
    return PlausibilityParams(
        (c_slew, c_lift, c_tele, c_yaw),
        p.speed_margin,
        p.motion_window_s,
        p.motion_tol_s,
        p.valve_lag_s,
        vs.latency_s,
        machine.controller.safety.stale_cycles / vs.rate_hz + vs.latency_s,
        p.flow_tol_frac,
        p.flow_window_s,
    )


class PlausibilityMonitor:
    """The checks' state for one controller. Call :meth:`check` once per tick.

    Cost (the controller tick has a 50 us budget): the jump check runs for every reading every
    tick (a step within one tick's allowance needs no more); the valve model, the motion and the
    valve comparisons take one axis per tick in turn (each axis every 4 ticks), so every tick
    costs about the same. The state and constants are one flat array (``_st``, the slots of
    :mod:`~awp_console.control.plausibility_kernel`): with numba the quiet tick, in which no
    check has anything to say, is compiled (:func:`plausibility_kernel.quiet_tick`, about 1.5 us
    instead of 4.5); any other tick, and every tick without numba, runs the Python check here
    on the same array."""

    __slots__ = (
        "p",
        "dt_s",
        "demands_applied",
        "_jump_rate",
        "_jump_noise",
        "_tol",
        "_end_band",
        "_rate_pos4",
        "_rate_neg4",
        "_n_window",
        "_delay_ticks",
        "_lag_alpha4",
        "_tick_allowance",
        "_flow_tol",
        "_valve_stale_s",
        "_st",
        "_quiet",
        "_tick",
        "_fail_safe",
        "fail_safe",
    )

    def __init__(self, params: PlausibilityParams, dt_s: float):
        self.p = params
        self.dt_s = dt_s
        ch = params.channels
        self._jump_rate = tuple(c.v_max * params.speed_margin for c in ch)
        self._jump_noise = tuple(c.jump_noise for c in ch)
        self._tol = tuple(c.v_max * params.motion_tol_s for c in ch)
        self._end_band = self._tol
        self._n_window = max(1, round(params.motion_window_s / (4 * dt_s)))  # updates of one axis
        # travel per m^3/s over the 4 ticks between two updates of one axis
        self._rate_pos4 = tuple(4 * dt_s * c.rate_per_flow_pos for c in ch)
        self._rate_neg4 = tuple(4 * dt_s * c.rate_per_flow_neg for c in ch)
        self._delay_ticks = 1 + max(0, round(params.valve_delay_s / dt_s))
        # the lag over the 4 ticks between two updates of one axis (the demand held meanwhile)
        self._lag_alpha4 = 1.0 - (params.valve_lag_s / (params.valve_lag_s + dt_s)) ** 4
        # one tick's allowed step: top speed x margin x dt, plus the noise allowance
        self._tick_allowance = tuple(
            x for v, n in zip(self._jump_rate, self._jump_noise) for x in (v * dt_s + n, -(v * dt_s + n))
        )  # (+, -) per reading
        self._flow_tol = tuple(params.flow_tol_frac * c.max_flow_m3s for c in ch)
        self._valve_stale_s = params.valve_stale_s
        self.demands_applied = True
        st: Any = [0.0] * (pk.SENT + 4 * self._delay_ticks)
        st[pk.ALLOW : pk.ALLOW + 8] = self._tick_allowance
        st[pk.RATE_POS4 : pk.RATE_POS4 + 4] = self._rate_pos4
        st[pk.RATE_NEG4 : pk.RATE_NEG4 + 4] = self._rate_neg4
        st[pk.TOL : pk.TOL + 4] = self._tol
        st[pk.FLOW_TOL : pk.FLOW_TOL + 4] = self._flow_tol
        st[pk.LAG_ALPHA4], st[pk.N_WINDOW], st[pk.VALVE_STALE] = self._lag_alpha4, self._n_window, self._valve_stale_s
        quiet = motion_jit.plausibility_kernel()
        self._quiet: Any = None
        if quiet is not None:
            import numpy as np

            st = np.array(st)
            self._quiet = entry_point(quiet, st, *([0.0] * 9), 0, 0, *([0.0] * 7))
        self._st = st
        self.reset()

    def reset(self) -> None:
        """Forget the history (after an e-stop reset or a restart of the machine's time)."""
        st = self._st
        st[: pk.STATE_SLOTS] = [0.0] * pk.STATE_SLOTS
        st[pk.T_PREV] = -math.inf
        st[pk.SINCE : pk.SINCE + 4] = [math.nan] * 4  # no mismatch under way
        st[pk.SENT :] = [0.0] * (len(st) - pk.SENT)  # the demands of the last ticks, a ring
        self._tick = 0
        self._fail_safe: list[Fault | None] = [None, None, None, None]  # FAIL_SAFE's faults
        self.fail_safe: Fault | None = None  # a valve in fail-safe (neutral): motion held

    def check(self, t_s: float, frame: SensorFrame, sent: tuple[float, ...]) -> list[Fault] | None:
        """New faults at time ``t_s`` (None: none); ``sent``: the flows demanded last tick
        (m^3/s, AXES order)."""
        quiet = self._quiet
        valves = frame.valves
        if quiet is not None and self.demands_applied and len(valves) == 4:
            tick = self._tick
            i = tick & 3
            vs = valves[i]
            a, b, c, d = frame.theta1_rad, frame.l_ab_m, frame.tele_stroke_m, frame.theta5_rad
            k = tick % self._delay_ticks
            s0, s1, s2, s3 = sent
            if quiet(self._st, t_s, a[0], a[1], b[0], b[1], c[0], c[1], d[0], d[1], i, k, vs[0], vs[3], vs[4], s0, s1, s2, s3) == pk.QUIET:  # fmt: skip
                self._tick = tick + 1
                return None
        return self._check(t_s, frame, sent)

    def _check(self, t_s: float, frame: SensorFrame, sent: tuple[float, ...]) -> list[Fault] | None:
        """:meth:`check` as Python (plausibility_kernel.quiet_tick's reference)."""
        st = self._st
        if t_s < st[pk.T_PREV]:
            self.reset()  # the machine's clock restarted (twin reset): no history to compare with
        st[pk.T_PREV] = t_s
        readings = (frame.theta1_rad, frame.l_ab_m, frame.tele_stroke_m, frame.theta5_rad)
        if not st[pk.INIT]:
            for j, r in enumerate(readings):
                st[pk.LAST_V + j], st[pk.LAST_T + j] = r[0], r[1]
            st[pk.INIT] = 1.0
        faults = None
        # 1. jumps: against the reading of the previous tick, within one tick's allowance; only a
        # larger step (or a first sample after a gap) is judged on the samples' own times
        allow = self._tick_allowance
        for j, r in enumerate(readings):
            d = r[0] - float(st[pk.LAST_V + j])  # (a float: inf - inf is NaN without numpy's warning)
            if d > allow[2 * j] or d < allow[2 * j + 1]:
                faults = self._jump(j, r, faults)
            st[pk.LAST_V + j], st[pk.LAST_T + j] = r[0], r[1]
        # 2., 3.: one axis per tick
        tick = self._tick
        self._tick = tick + 1
        i = tick & 3
        value = st[pk.LAST_V + i]
        valves = frame.valves
        if len(valves) == 4:
            vs = valves[i]
            fresh = vs[4] >= t_s - self._valve_stale_s
        else:
            vs = _NO_STATUS  # never read: not fresh
            fresh = False
        if self.demands_applied:  # the valve model: the demand, delayed, through the valve's lag
            slot = pk.SENT + 4 * (tick % self._delay_ticks)
            e = st[pk.Q_EXP + i]
            e += (st[slot + i] - e) * self._lag_alpha4
            st[pk.Q_EXP + i] = e
            st[slot : slot + 4] = sent[:4]
            q = vs[0] if fresh else sent[i]
            if fresh:
                tol = self._flow_tol[i]
                since = st[pk.SINCE + i]
                if vs[3] or since == since or self._fail_safe[i] is not None or not -tol <= q - e <= tol:
                    new = self._valve(i, t_s, vs, value)
                    if new is not None:
                        faults = new if faults is None else faults + new
                    if q - q != 0.0:  # a flow reading that is not a number: the demand's travel
                        q = sent[i]
        elif fresh:
            q = vs[0]
            if q - q != 0.0:
                st[pk.LEFT + i] = 0.0
                return [self._valve_not_a_number(i, q)] if faults is None else [*faults, self._valve_not_a_number(i, q)]
        else:  # monitor mode without valve status: nothing to compare the motion with
            st[pk.LEFT + i] = 0.0
            return faults
        # motion vs flow: the flow-derived travel against the reading's travel since the start of
        # the current window (windows of motion_window_s, back to back)
        tr = st[pk.TRAVEL + i] + q * (self._rate_pos4[i] if q >= 0.0 else self._rate_neg4[i])
        st[pk.TRAVEL + i] = tr
        left = st[pk.LEFT + i]
        if left <= 0.0:  # a new window begins
            st[pk.REF_V + i], st[pk.REF_TR + i] = value, tr
            left = self._n_window
        else:
            h = (st[pk.REF_V + i], st[pk.REF_TR + i])
            tol = self._tol[i]
            err = (value - h[0]) - (tr - h[1])
            if err > tol or err < -tol:
                new = self._motion_fault(i, value, h, tr, fresh)
                if new is not None:
                    faults = new if faults is None else faults + new
        st[pk.LEFT + i] = left - 1
        return faults

    @property
    def travel(self) -> tuple[float, float, float, float]:
        """The flow-derived travel of each axis so far (reading units)."""
        t = self._st[pk.TRAVEL : pk.TRAVEL + 4]
        return (float(t[0]), float(t[1]), float(t[2]), float(t[3]))

    def _jump(self, i: int, r: Reading, faults: list[Fault] | None) -> list[Fault] | None:
        """A step beyond one tick's allowance: judge it on the samples' own times."""
        st = self._st
        p = Reading(float(st[pk.LAST_V + i]), float(st[pk.LAST_T + i]))
        if r[1] > p[1]:
            allowed = self._jump_rate[i] * (r[1] - p[1]) + self._jump_noise[i]
            if abs(r[0] - p[0]) > allowed:
                return (faults or []) + [self._jump_fault(i, r, p)]
        return faults  # an older sample (reordered): not judged

    def _jump_fault(self, i: int, r: Reading, p: Reading) -> Fault:
        jump, dt = abs(r[0] - p[0]), r[1] - p[1]
        allowed = self._jump_rate[i] * dt + self._jump_noise[i]
        return Fault(
            SPN_READING[READINGS[i]],
            FMI_ERRATIC,
            f"implausible {READINGS[i]}: data erratic (FMI 2), jump {jump:.3g} {UNITS[i]} in "
            f"{dt:.3g} s (at most {allowed:.3g})",
        )

    def _motion_fault(
        self, i: int, value: float, h: tuple[float, float], travel: float, measured: bool
    ) -> list[Fault] | None:
        c = self.p.channels[i]
        if not measured and min(value - c.lo, c.hi - value) < self._end_band[i]:
            return None  # the demand, not the flow: an end stop may hold the actuator
        moved, flowed = value - h[0], travel - h[1]
        return [
            Fault(
                SPN_READING[READINGS[i]],
                FMI_NOT_AS_COMMANDED,
                f"implausible {READINGS[i]}: moved {moved:+.3g} {UNITS[i]} in "
                f"{self.p.motion_window_s:.2g} s, the valve flow says {flowed:+.3g} (FMI 7)",
            )
        ]

    def _valve_not_a_number(self, i: int, q: float) -> Fault:
        valve = self.p.channels[i].valve
        return Fault(SPN_VALVE[valve], FMI_ERRATIC, f"valve {valve}: flow reading {q!r} m^3/s is not a number (FMI 2)")

    def _valve(self, i: int, t_s: float, vs: ValveStatus, value: float) -> list[Fault] | None:
        c = self.p.channels[i]
        code = vs[3]
        st = self._st
        if code in VALVE_FAIL_SAFE:
            fs = self._fail_safe
            if fs[i] is None:
                what = " and ".join(w for b, w in ((1, "command stale"), (2, "command invalid")) if code & b)
                fs[i] = Fault(
                    SPN_VALVE[c.valve],
                    FMI_NOT_AS_COMMANDED,
                    f"valve {c.valve}: fail-safe, {what} at the valve (code {code})",
                )
                self.fail_safe = fs[i]
                st[pk.FAIL_SAFE + i] = 1.0
            return None
        if self._fail_safe[i] is not None:  # recovered
            fs = self._fail_safe
            fs[i] = None
            st[pk.FAIL_SAFE + i] = 0.0
            self.fail_safe = next((f for f in fs if f is not None), None)
        if code:
            return [Fault(SPN_VALVE[c.valve], FMI_NOT_AS_COMMANDED, f"valve {c.valve}: fault code {code} (FMI 7)")]
        q, e = vs[0], st[pk.Q_EXP + i]
        if q - q != 0.0:  # NaN or infinite: no comparison would ever fail on it
            return [self._valve_not_a_number(i, q)]
        bad = abs(q - e) > self._flow_tol[i]
        if bad and abs(q) < abs(e) and q * e >= 0.0:  # a shortfall: fine at an end stop
            if min(value - c.lo, c.hi - value) < self._end_band[i]:
                bad = False
        start = st[pk.SINCE + i]  # nan: no mismatch under way
        if not bad:
            st[pk.SINCE + i] = math.nan
        elif start != start:
            st[pk.SINCE + i] = t_s
        elif t_s - start >= self.p.flow_window_s:
            return [
                Fault(
                    SPN_VALVE[c.valve],
                    FMI_NOT_AS_COMMANDED,
                    f"valve {c.valve}: flow mismatch, measured {q * 6e4:+.1f} L/min, "
                    f"demand {e * 6e4:+.1f} L/min (FMI 7)",
                )
            ]
        return None
