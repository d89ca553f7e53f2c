"""Sensor plausibility: is each actuator reading physically possible, and is the machine moving
as it was told to? Pure logic with explicit time; parameters from the machine file
(``controller.safety.plausibility``, the hardware section and the sensors' noise).

Three checks per actuator (axis order slew, lift, tele, yaw; readings theta1_rad, l_ab_m,
tele_stroke_m, theta5_rad):

1. **jump** (FMI 2, data erratic): between two samples a reading may move at most
   ``speed_margin`` x its actuator's top speed (valve max flow over the smallest area, or over
   displacement * gear) x the time between the samples, plus ``noise_sigmas`` sigma of the
   sensor's noise (of a difference of two samples) and two quantization steps.
2. **motion not as commanded** (FMI 7): over ``motion_window_s`` the reading's travel must match
   the travel that the valve's measured flow gives (the demand sent, when the valve status is not
   fresh) within ``motion_tol_s`` of travel at top speed. Motion nobody commanded, motion opposite
   to the demand and a drifting sensor all show here.
3. **valve status** (FMI 7): a valve section reporting a fault code != 0, or its measured flow
   differing from the demand (delayed by the valve status latency plus one tick and lagged by
   ``valve_lag_s``) by more than ``flow_tol_frac`` of its max flow for ``flow_window_s``. A
   shortfall near the end of an actuator's travel (an end stop) is not a fault. In monitor mode
   (``demands_applied`` False: someone else drives the valves) only checks 1 and 2 on measured
   flow run.

:meth:`PlausibilityMonitor.check` returns the new faults of a tick (usually none); the controller
latches them (controlled stop until the e-stop reset). SPNs: docs/interfaces.md, "Faults".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from awp_console.link.signals import Fault, SensorFrame

#: proprietary J1939 SPNs (520192+), docs/interfaces.md
SPN_READING = {"theta1_rad": 520192, "l_ab_m": 520193, "tele_stroke_m": 520194, "theta5_rad": 520195}
SPN_VALVE = {"slew": 520196, "lift": 520197, "tele": 520198, "yaw": 520199}
FMI_ERRATIC = 2  # data erratic, intermittent or incorrect
FMI_NOT_AS_COMMANDED = 7  # mechanical system not responding or out of adjustment
READINGS = ("theta1_rad", "l_ab_m", "tele_stroke_m", "theta5_rad")
VALVES = ("slew", "lift", "tele", "yaw")
UNITS = ("rad", "m", "m", "rad")
_COMPARE_EVERY = 5  # ticks between two motion-vs-flow comparisons (the window holds these points)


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


def params_from_machine(machine, kin) -> PlausibilityParams:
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
        chans.append(Channel(reading, name, q / min(a_pos, a_neg),
                             p.noise_sigmas * math.sqrt(2.0) * s.noise_std + 2.0 * s.quantization,
                             1.0 / a_pos, 1.0 / a_neg, q, lo, hi))
    vs = sen.valve_status
    return PlausibilityParams(
        tuple(chans), p.speed_margin, p.motion_window_s, p.motion_tol_s, p.valve_lag_s,
        vs.latency_s, machine.controller.safety.stale_cycles / vs.rate_hz + vs.latency_s,
        p.flow_tol_frac, p.flow_window_s)


class PlausibilityMonitor:
    """The checks' state for one controller. Call :meth:`check` once per tick."""

    def __init__(self, params: PlausibilityParams, dt_s: float):
        self.p = params
        self.dt_s = dt_s
        ch = params.channels
        self._jump_rate = tuple(c.v_max * params.speed_margin for c in ch)
        self._jump_noise = tuple(c.jump_noise for c in ch)
        self._tol = tuple(c.v_max * params.motion_tol_s for c in ch)
        self._n_window = max(1, round(params.motion_window_s / (_COMPARE_EVERY * dt_s)))
        self._delay_ticks = 1 + max(0, round(params.valve_delay_s / dt_s))
        self._lag_alpha = dt_s / (params.valve_lag_s + dt_s)
        self._flow_tol = tuple(params.flow_tol_frac * c.max_flow_m3s for c in ch)
        self._end_band = tuple(t for t in self._tol)
        self.demands_applied = True
        self.reset()

    def reset(self) -> None:
        """Forget the history (after an e-stop reset or a restart of the machine's time)."""
        self._last: list[tuple[float, float] | None] = [None, None, None, None]  # (value, t) per reading
        self._travel = [0.0, 0.0, 0.0, 0.0]  # integral of the flow-derived rate, per axis
        self._hist: list[tuple] = []  # (readings, travel) every _COMPARE_EVERY ticks, oldest first
        self._tick = 0
        self._sent: list[tuple[float, ...]] = [(0.0, 0.0, 0.0, 0.0)] * self._delay_ticks
        self._q_exp = [0.0, 0.0, 0.0, 0.0]
        self._mismatch_since: list[float | None] = [None, None, None, None]
        self._t_prev: float | None = None

    def check(self, t_s: float, frame: SensorFrame, sent: tuple[float, ...]) -> list[Fault]:
        """New faults at time ``t_s``; ``sent``: the flows demanded last tick (m^3/s, AXES order)."""
        if self._t_prev is not None and t_s < self._t_prev:
            self.reset()  # the machine's clock restarted (twin reset): no history to compare with
        self._t_prev = t_s
        faults: list[Fault] = []
        readings = (frame.theta1_rad, frame.l_ab_m, frame.tele_stroke_m, frame.theta5_rad)
        last = self._last
        for i in range(4):  # 1. jumps, on each new sample
            r = readings[i]
            prev = last[i]
            if prev is None or r.t_s != prev[1]:
                if prev is not None and r.t_s > prev[1]:
                    jump = abs(r.value - prev[0])
                    allowed = self._jump_rate[i] * (r.t_s - prev[1]) + self._jump_noise[i]
                    if jump > allowed:
                        faults.append(Fault(SPN_READING[READINGS[i]], FMI_ERRATIC,
                                            f"implausible {READINGS[i]}: data erratic (FMI 2), jump "
                                            f"{jump:.3g} {UNITS[i]} in {r.t_s - prev[1]:.3g} s "
                                            f"(at most {allowed:.3g})"))
                last[i] = (r.value, r.t_s)

        # the flow each actuator gets: measured (fresh valve status) or the demand sent
        valves = frame.valves
        fresh = len(valves) == 4
        if fresh:
            horizon = t_s - self.p.valve_stale_s
            for vs in valves:
                if vs.t_s < horizon:
                    fresh = False
                    break
        if fresh:
            flows = (valves[0].flow_m3s, valves[1].flow_m3s, valves[2].flow_m3s, valves[3].flow_m3s)
        elif self.demands_applied:
            flows = sent
        else:
            flows = None  # monitor mode without valve status: nothing to compare the motion with
        ch = self.p.channels
        dt = self.dt_s
        travel = self._travel
        if flows is not None:
            for i in range(4):
                q = flows[i]
                c = ch[i]
                travel[i] += q * (c.rate_per_flow_pos if q >= 0.0 else c.rate_per_flow_neg) * dt
        self._tick += 1
        if self._tick % _COMPARE_EVERY == 0:  # 2. motion vs flow, over the window
            self._compare_motion(faults, readings, flows is not None, fresh)

        if self.demands_applied:  # 3. valve status vs demand
            sent_hist = self._sent
            sent_hist.append(sent)
            due = sent_hist.pop(0)
            q_exp = self._q_exp
            a = self._lag_alpha
            for i in range(4):
                q_exp[i] += (due[i] - q_exp[i]) * a
            if fresh:
                self._check_valves(faults, t_s, valves, readings)
        return faults

    def _compare_motion(self, faults: list[Fault], readings, have_flow: bool, measured: bool) -> None:
        hist = self._hist
        point = ((readings[0].value, readings[1].value, readings[2].value, readings[3].value),
                 tuple(self._travel)) if have_flow else None
        if point is None:
            hist.clear()
            return
        hist.append(point)
        if len(hist) <= self._n_window:
            return
        (r0, c0) = hist.pop(0)
        (r1, c1) = point
        ch = self.p.channels
        for i in range(4):
            moved = r1[i] - r0[i]
            err = moved - (c1[i] - c0[i])
            if abs(err) > self._tol[i]:
                c = ch[i]
                if not measured and min(r1[i] - c.lo, c.hi - r1[i]) < self._end_band[i]:
                    continue  # the demand, not the flow: an end stop may hold the actuator
                window = self._n_window * _COMPARE_EVERY * self.dt_s
                faults.append(Fault(SPN_READING[READINGS[i]], FMI_NOT_AS_COMMANDED,
                                    f"implausible {READINGS[i]}: moved {moved:+.3g} {UNITS[i]} in "
                                    f"{window:.2g} s, the valve flow says {c1[i] - c0[i]:+.3g} (FMI 7)"))

    def _check_valves(self, faults: list[Fault], t_s: float, valves, readings) -> None:
        ch = self.p.channels
        q_exp = self._q_exp
        since = self._mismatch_since
        for i in range(4):
            vs = valves[i]
            c = ch[i]
            if vs.fault:
                faults.append(Fault(SPN_VALVE[c.valve], FMI_NOT_AS_COMMANDED,
                                    f"valve {c.valve}: fault code {vs.fault} (FMI 7)"))
                continue
            q, e = vs.flow_m3s, q_exp[i]
            bad = abs(q - e) > self._flow_tol[i]
            if bad and abs(q) < abs(e) and q * e >= 0.0:  # a shortfall: fine at an end stop
                r = readings[i].value
                if min(r - c.lo, c.hi - r) < self._end_band[i]:
                    bad = False
            if not bad:
                since[i] = None
            elif since[i] is None:
                since[i] = t_s
            elif t_s - since[i] >= self.p.flow_window_s:
                faults.append(Fault(SPN_VALVE[c.valve], FMI_NOT_AS_COMMANDED,
                                    f"valve {c.valve}: flow mismatch, measured {q * 6e4:+.1f} L/min, "
                                    f"demand {e * 6e4:+.1f} L/min (FMI 7)"))
