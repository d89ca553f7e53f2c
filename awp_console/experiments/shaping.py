"""Input shaping on the twin (paper section IV, Fig. 7): an abrupt full-speed move and a stop.

At each boom length (default l3 = 9.5, 15, 19 m), boom elevation (``--elevation-deg``, default
about horizontal) and basket load the operator pushes one stick (lift or slew, open loop) fully
for ``--move-s`` and lets it go; the controller's ramp
(``safety.stop_ramp_s``) and the shaper under test stop the axis. Shapers: none, the paper's fixed
ZV (``controller.fixed_zv``), the time-varying ZV on the controller's calibration table (tvzv),
ZVD and EI. ``--extend`` adds the case where the telescope extends at full speed during the move
(tvzv's delay must follow l3 without a glitch in the shaped flow). The elevation is the boom's
during the move: a lift move starts half its sweep below it, a slew move at it.

Cases are independent (a fresh twin each, seeded): they run in worker processes, one per CPU
(:func:`awp_console.experiments.pool.pool_map`), with results identical to a serial run.

Metrics, from the twin's true tip (noise free, its total acceleration = second difference of
its position):
- residual RMS and peak over the ``--window-s`` (5 s) after the stop, counted from the moment the
  axis's valve delivers no more flow (the motion has ended: residual vibration in the
  Singer-Seering sense); ``stop_rms`` is the RMS over the 5 s from the stop command itself, which
  also holds the deceleration and the boom's forced response to it (no shaper removes that);
- settle: from the stop command until the envelope sqrt(|a|^2 + |a'|^2/omega^2) stays below
  0.05 m/s^2 (simulated up to ``--max-settle-s``; None if not settled by then);
- stop delay: stop command until the shaped flow demand U_s of the axis is zero; shaper delay:
  from the unshaped U reaching zero to U_s reaching zero (the shaper's own share).
Also reported: the RMS of the real accelerometer (with its noise) over the same window.
"""

from __future__ import annotations

import argparse
import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from awp_console.errors import InputError
from awp_console.experiments.pool import add_jobs_argument, check_jobs, pool_map
from awp_console.experiments.report import Column, Figure, Report, add_output_arguments, finish, positive

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine
    from awp_console.control.kinematics import Kinematics

SHAPERS = ("none", "fixed_zv", "tvzv", "zvd", "ei")
AXIS_INDEX = {"slew": 0, "lift": 1}
SETTLE_MPS2 = 0.05  # issue 5: envelope threshold
DEFAULT_L3 = (9.5, 15.0, 19.0)
REST_S = 0.5  # at rest before the move
LIFT_START_ELEVATION_DEG = -2.5  # a 3 s lift move at full speed then passes the horizontal


def default_elevation(axis: str) -> float:
    """Start elevation, rad: the boom about horizontal (where the calibration is made)."""
    return math.radians(LIFT_START_ELEVATION_DEG if axis == "lift" else 0.0)


@functools.lru_cache(maxsize=4)
def kinematics_of(machine: AwpMachine) -> Kinematics:
    """The machine's :class:`Kinematics` (read-only after its construction, about 1 ms: made
    once per machine, not per case)."""
    from awp_console.control.kinematics import Kinematics

    return Kinematics(machine)


def lift_sweep_rad(machine: AwpMachine, elevation_rad: float, move_s: float) -> float:
    """How far a full-stick lift move of ``move_s`` raises the boom from ``elevation_rad``, rad
    (the piston side at full valve flow through the lift geometry of eq. 11; a step of 0.05 s)."""
    kin = kinematics_of(machine)
    rate_m_s = machine.hardware.valves.lift.max_flow_m3s / machine.hardware.lift_cylinder.area_piston_m2
    th2, n = elevation_rad - 0.5 * math.pi, max(1, round(move_s / 0.05))
    for _ in range(n):
        th2 += rate_m_s * (move_s / n) / kin.dl_ab_dtheta2(th2)
    return th2 + 0.5 * math.pi - elevation_rad


def start_elevation(machine: AwpMachine, axis: str, elevation_deg: float | None, move_s: float) -> float:
    """The start elevation, rad, of a move ``axis`` made at ``elevation_deg`` (None: the default,
    about horizontal): a lift move is centred on it; one clear error if the move leaves the
    boom's range."""
    if elevation_deg is None:
        return default_elevation(axis)
    lim = machine.limits.joints.theta2_deg
    lo, hi = lim.min + 90.0, lim.max + 90.0
    if not math.isfinite(elevation_deg) or not lo <= elevation_deg <= hi:
        raise InputError(f"--elevation-deg {elevation_deg:g} outside the boom's elevation range {lo:g} .. {hi:g} deg")
    if axis != "lift":
        return math.radians(elevation_deg)
    half = 0.5 * math.degrees(lift_sweep_rad(machine, math.radians(elevation_deg), move_s))
    if not lo + half <= elevation_deg <= hi - half:
        raise InputError(
            f"--elevation-deg {elevation_deg:g}: a {move_s:g} s lift move sweeps {2 * half:.1f} deg "
            f"around it, so it must be within {lo + half:.1f} .. {hi - half:.1f} deg "
            f"(the boom's range {lo:g} .. {hi:g} deg)"
        )
    return math.radians(elevation_deg - half)


@dataclass(frozen=True)
class Move:
    """One scripted stick move and stop (open loop, full stick on one axis)."""

    axis: str  # "lift" | "slew"
    l3_m: float
    elevation_rad: float  # boom elevation at the start (theta2 + 90 deg)
    move_s: float
    payload_kg: float
    shaper: str  # one of SHAPERS ("fixed_zv" = the controller's "zv" kind)
    extend: bool = False  # telescope out at full speed during the move
    after_s: float = 5.0  # recorded after the stop command at least
    max_settle_s: float = 30.0  # keep simulating until settled, at most this long after the stop
    elevation_deg: float | None = None  # the elevation asked for (None: the default, about horizontal)


@dataclass
class Record:
    """Per-tick traces of a move (lists of floats), plus the raw accelerometer samples."""

    t: list = field(default_factory=list)
    u: list = field(default_factory=list)  # unshaped demand U of the axis, m^3/s
    u_s: list = field(default_factory=list)  # shaped demand U_s of the axis
    delay: list = field(default_factory=list)  # shaper's last-impulse delay, s
    l3: list = field(default_factory=list)  # true l3
    q_lift: list = field(default_factory=list)  # true tip deflection, lift plane, m
    q_slew: list = field(default_factory=list)
    w_lift: list = field(default_factory=list)  # true modal frequencies, rad/s
    w_slew: list = field(default_factory=list)
    z_lift: list = field(default_factory=list)
    z_slew: list = field(default_factory=list)
    tip: list = field(default_factory=list)  # true tip (x, y, z), m: flat while recording, (n, 3) compact
    flow: list = field(default_factory=list)  # delivered flow of the axis, m^3/s
    accel: list = field(
        default_factory=list
    )  # (t, ax, ay, az) accelerometer samples (sensor, basket frame): flat, (n, 4)
    theta15: list = field(default_factory=list)  # measured (theta1, theta5) per tick, rad: flat, (n, 2)
    t_stop: float = math.nan  # stop command (stick released)

    def compact(self) -> Record:
        """The traces as numpy arrays (a worker process sends them back many times faster); the
        per-tick tuples, kept flat while recording (a flat list converts several times faster
        than one of tuples), as rows."""
        import numpy as np

        for f in ("t", "u", "u_s", "delay", "l3", "q_lift", "q_slew", "w_lift", "w_slew", "z_lift", "z_slew", "flow"):
            setattr(self, f, np.asarray(getattr(self, f), dtype=float))
        for f, width in TUPLE_WIDTHS.items():
            setattr(self, f, rows(getattr(self, f), width))
        return self


TUPLE_WIDTHS = {"tip": 3, "accel": 4, "theta15": 2}  # the Record fields of one tuple per tick (or sample)


def rows(x, width: int):
    """A Record's tuple field (flat while recording, or already rows) as an (n, width) array."""
    import numpy as np

    return np.asarray(x, dtype=float).reshape(-1, width)


def twin_loop(
    machine: AwpMachine, joints, payload_kg: float, controller_payload_kg: float | None = None, truth: bool = True
):
    """A fresh twin at rest at ``joints`` with ``payload_kg`` in the basket, and its control loop.
    The controller keeps its own payload estimate unless ``controller_payload_kg`` is given;
    ``truth``: the loop's snapshots carry the twin's truth (MachineLoop's ``truth``)."""
    from awp_console.control.controller import Controller
    from awp_console.link.twin import TwinLink
    from awp_console.runtime import MachineLoop

    link = TwinLink(machine, initial=joints, payload_kg=payload_kg)
    ctrl = Controller(machine, shaper="none")
    if controller_payload_kg is not None:
        ctrl.set_payload(controller_payload_kg)
    return MachineLoop(machine, link, ctrl, truth=truth)


def start_joints(machine: AwpMachine, l3: float, elevation_rad: float):
    from awp_console.control.kinematics import Joints

    lim = machine.limits.joints.l3_m
    if not lim.min <= l3 <= lim.max:
        raise InputError(f"--l3 {l3:g} m outside the telescope's range {lim.min:g} .. {lim.max:g} m")
    return Joints(0.0, elevation_rad - 0.5 * math.pi, l3, 0.0)


def run_move(machine: AwpMachine, mv: Move) -> Record:
    """Script the move on a fresh twin and record it."""
    from awp_console.control.controller import OperatorCommand

    if mv.axis not in AXIS_INDEX:
        raise InputError(f"--axis {mv.axis!r} is not one of {', '.join(AXIS_INDEX)}")
    if mv.shaper not in SHAPERS:
        raise InputError(f"shaper {mv.shaper!r} is not one of {', '.join(SHAPERS)}")
    # the record reads the twin through its TruthProbe: the snapshots need no truth
    loop = twin_loop(machine, start_joints(machine, mv.l3_m, mv.elevation_rad), mv.payload_kg, truth=False)
    loop.controller.set_shaper("zv" if mv.shaper == "fixed_zv" else mv.shaper)
    ax = AXIS_INDEX[mv.axis]
    sticks = [0.0, 0.0, 1.0 if mv.extend else 0.0, 0.0]
    sticks[ax] = 1.0
    s0, s1, s2, s3 = sticks
    go = OperatorCommand(mode="open_loop", sticks=(s0, s1, s2, s3), enable=True)
    stop = OperatorCommand(mode="open_loop", enable=True)
    rec = Record()
    # at rest with enable held first, as an operator would: the shaper sees a flat history
    # (AxisShaper snaps its delay to the design value only on a tick with an unchanged command)
    loop.run_for(REST_S, stop)
    loop.add_listener(RecordLogger(rec, TruthProbe(loop.link.plant, ax), ax))
    loop.run_for(mv.move_s, go)
    rec.t_stop = loop.link.time_s
    loop.run_for(mv.after_s, stop)
    while loop.link.time_s - rec.t_stop < mv.max_settle_s and not _settled_at_end(rec):
        loop.run_for(2.0)
    return rec


class TruthProbe:
    """The twin's ground truth that a shaping record keeps, per tick: l3, the modal deflections,
    frequencies and dampings, the true tip and the axis's delivered flow, from the plant's state
    vector through the functions ``AwpPlant._truth_of`` uses (``tips_of``, ``flow_of``: the
    same values; tests/test_exp_shaping.py compares them with ``truth()`` every tick), without
    building the whole :class:`Truth` (its 20 fields and the lazy copy cost about 40 us a tick,
    most of a record's logging). Read right after a tick, where the loop's truth of that tick
    was taken."""

    def __init__(self, plant, ax: int):
        from awp_console.sim import plant_layout as L

        self.plant, self.ax = plant, ax
        self._ql, self._qs, self._mode = L.QL, L.QS, L.MODE
        # the head of the state vector that tips_of and flow_of read (half of it: tolist() of
        # the rest was a third of a read)
        self._n = 1 + max(L.POS + 3, L.TH2, L.QL, L.QS, L.MODE + 3, L.Y + 3, L.COMP + 7, L.AT_STOP + 3)

    def read(self) -> tuple:
        """(l3, q_lift, q_slew, w_lift, w_slew, z_lift, z_slew, tip, flow of the axis)."""
        p = self.plant
        s = p.S[: self._n]
        if not isinstance(s, list):
            s = s.tolist()
        l3, _, tip = p.tips_of(s)
        m = self._mode
        return l3, s[self._ql], s[self._qs], s[m], s[m + 2], s[m + 1], s[m + 3], tip, p.flow_of(s, self.ax)


class RecordLogger:
    """A loop listener appending each tick's snapshot and the twin's truth to a :class:`Record`
    (its lists' appends bound once: a tick's logging is some 20 appends)."""

    def __init__(self, rec: Record, probe: TruthProbe, ax: int):
        self.probe, self.ax = probe, ax
        self.shaping_delay = 4 if ax == 0 else 5  # ControllerStatus.shaping: (..., delay slew, delay lift)
        r = rec
        self._appends = tuple(
            x.append for x in (r.l3, r.q_lift, r.q_slew, r.w_lift, r.w_slew, r.z_lift, r.z_slew, r.flow)
        )
        self._t, self._u, self._u_s, self._delay = r.t.append, r.u.append, r.u_s.append, r.delay.append
        self._tip, self._theta15, self._accel = r.tip.extend, r.theta15.extend, r.accel.extend  # flat

    def __call__(self, s) -> None:
        st, ax = s.status, self.ax
        self._t(s.t_s)
        self._u(st.u[ax])
        self._u_s(st.u_s[ax])
        self._delay(st.shaping[self.shaping_delay])
        l3, q_lift, q_slew, w_lift, w_slew, z_lift, z_slew, tip, flow = self.probe.read()
        a0, a1, a2, a3, a4, a5, a6, a7 = self._appends
        a0(l3)
        a1(q_lift)
        a2(q_slew)
        a3(w_lift)
        a4(w_slew)
        a5(z_lift)
        a6(z_slew)
        a7(flow)
        self._tip(tip)
        j = st.joints
        self._theta15((j.theta1, j.theta5))
        accel = self._accel
        for a in s.frame.accel:
            accel((a.t_s, a.ax_mps2, a.ay_mps2, a.az_mps2))


def vibration(rec: Record):
    """(t, a_lift, a_slew, envelope) on the tick grid: a_lift, a_slew are the second derivatives
    of the tip deflection per plane (for the plots); the envelope is that of the true tip's total
    acceleration, sqrt(|a|^2 + |a'|^2 / omega^2) with the lower of the two modal frequencies."""
    import numpy as np

    t = np.asarray(rec.t)
    dt = t[1] - t[0]
    out = []
    for q in (rec.q_lift, rec.q_slew):
        out.append(_second_difference(np.asarray(q), dt))
    a = total_accel(rec)
    da = np.gradient(a, dt, axis=0)
    w = np.minimum(np.asarray(rec.w_lift), np.asarray(rec.w_slew))
    env = np.sqrt(np.sum(a * a, axis=1) + np.sum(da * da, axis=1) / (w * w))
    return t, out[0], out[1], env


def total_accel(rec: Record):
    """The true tip's acceleration (n, 3), m/s^2: second difference of its position."""
    import numpy as np

    t = np.asarray(rec.t)
    return _second_difference(rows(rec.tip, 3), t[1] - t[0])


def _second_difference(x, dt):
    import numpy as np

    a = np.zeros_like(x)
    a[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / (dt * dt)
    a[-1] = a[-2]
    a[0] = a[1]
    return a


def _settled_at_end(rec: Record, hold_s: float = 1.0) -> bool:
    import numpy as np

    if len(rec.t) < 10:
        return False
    dt = rec.t[1] - rec.t[0]
    n = min(len(rec.t), int(round(hold_s / dt)) + 4)  # the tail only (the envelope is local)
    tail = Record(
        t=rec.t[-n:],
        tip=rec.tip[-3 * n :],
        w_lift=rec.w_lift[-n:],
        w_slew=rec.w_slew[-n:],
        q_lift=rec.q_lift[-n:],
        q_slew=rec.q_slew[-n:],
    )
    t, _, _, env = vibration(tail)
    keep = t >= t[-1] - hold_s
    return bool(np.all(env[keep][1:-1] < SETTLE_MPS2))


@dataclass(frozen=True)
class MoveMetrics:
    residual_rms_mps2: float
    residual_peak_mps2: float
    stop_rms_mps2: float  # the same over the window_s after the stop command (incl. the stop itself)
    settle_s: float | None  # None: not settled within max_settle_s
    stop_delay_s: float
    shaper_delay_s: float
    sensor_rms_mps2: float  # accelerometer (with noise; gravity removed by control.accel) over the window
    max_du_s_jump: float  # largest tick-to-tick change of U_s, in units of the ramp's step
    delay_jump_s: float  # largest tick-to-tick change of the shaper delay
    omega_true: float  # the twin's mode of the axis's plane at the stop
    zeta_true: float


def metrics(rec: Record, mv: Move, window_s: float, ramp_step_m3s: float) -> MoveMetrics:
    import numpy as np

    t, a_l, a_s, env = vibration(rec)
    ts = rec.t_stop
    u, us = np.asarray(rec.u), np.asarray(rec.u_s)
    after = t >= ts
    tol = 1e-9 * max(np.max(np.abs(u)), 1e-12)
    # zero for good: the valve-deadband treatment sends a stop's tail as pulses with zeros between
    zero_s = _zero_from(t, after, np.abs(us) <= tol)
    zero_u = _zero_from(t, after, np.abs(u) <= tol)
    a = total_accel(rec)
    a2 = np.sum(a * a, axis=1)
    still = _first(t, (t >= zero_s) & (np.abs(np.asarray(rec.flow)) <= tol))  # valve closed: no rigid motion
    win = (t >= still) & (t <= still + window_s)  # residual: after the motion ended
    if not win.any():
        raise InputError(
            f"shaping: the {mv.axis} move's record ends before its motion does "
            f"({mv.shaper}, l3 {mv.l3_m:g} m): record longer after the stop (--window-s)"
        )
    stop_win = (t >= ts) & (t <= ts + window_s)
    above = np.nonzero((env >= SETTLE_MPS2) & after)[0]
    if len(above) == 0:
        settle = 0.0
    elif above[-1] >= len(t) - 3:
        settle = None
    else:
        settle = float(t[above[-1] + 1] - ts)
    acc = rows(rec.accel, 4)
    sw = (acc[:, 0] >= still) & (acc[:, 0] <= still + window_s)
    sensor_rms = math.nan
    if sw.any():
        from awp_console.control.accel import tip_accel_world_array

        th = rows(rec.theta15, 2)[np.minimum(np.searchsorted(t, acc[sw, 0]), len(t) - 1)]
        a_w = tip_accel_world_array(acc[sw, 1:], th[:, 0], th[:, 1])
        sensor_rms = float(np.sqrt(np.mean(np.sum(a_w**2, axis=1))))
    i_stop = int(np.searchsorted(t, ts))
    plane_w, plane_z = (rec.w_lift, rec.z_lift) if mv.axis == "lift" else (rec.w_slew, rec.z_slew)
    return MoveMetrics(
        residual_rms_mps2=float(np.sqrt(np.mean(a2[win]))),
        residual_peak_mps2=float(np.sqrt(np.max(a2[win]))),
        stop_rms_mps2=float(np.sqrt(np.mean(a2[stop_win]))),
        settle_s=settle,
        stop_delay_s=zero_s - ts,
        shaper_delay_s=zero_s - zero_u,
        sensor_rms_mps2=sensor_rms,
        max_du_s_jump=float(np.max(np.abs(np.diff(us)))) / ramp_step_m3s,
        delay_jump_s=float(np.max(np.abs(np.diff(rec.delay)))),
        omega_true=float(plane_w[i_stop]),
        zeta_true=float(plane_z[i_stop]),
    )


def _zero_from(t, after, zero) -> float:
    """The first time after which (within ``after``) ``zero`` holds at every later sample."""
    import numpy as np

    live = np.nonzero(after & ~zero)[0]
    start = np.nonzero(after)[0]
    if len(start) == 0:
        return math.nan
    i = live[-1] + 1 if len(live) else start[0]
    return float(t[i]) if i < len(t) else math.nan


def _first(t, mask) -> float:
    import numpy as np

    idx = np.nonzero(mask)[0]
    return float(t[idx[0]]) if len(idx) else math.nan


# -- the experiment ----------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--machine", default="awp24", help="machine name or YAML path (default awp24)")
    p.add_argument(
        "--l3", type=float, nargs="+", default=list(DEFAULT_L3), metavar="M", help="boom lengths, m (default 9.5 15 19)"
    )
    p.add_argument(
        "--payload-kg",
        type=float,
        nargs="+",
        default=None,
        metavar="KG",
        help="basket loads, kg (default: the controller's assumed payload)",
    )
    p.add_argument("--axis", choices=("lift", "slew", "both"), default="lift", help="stick moved (default lift)")
    p.add_argument(
        "--shapers",
        nargs="+",
        default=list(SHAPERS),
        choices=SHAPERS,
        metavar="KIND",
        help="shapers to compare (default: all of " + ", ".join(SHAPERS) + ")",
    )
    p.add_argument(
        "--extend", action="store_true", help="add the cases where the telescope extends at full speed during the move"
    )
    p.add_argument("--move-s", type=float, default=3.0, help="full-stick time before the stop, s (default 3)")
    p.add_argument("--window-s", type=float, default=5.0, help="residual window after the stop, s (default 5)")
    p.add_argument("--max-settle-s", type=float, default=30.0, help="longest simulated settling, s (default 30)")
    p.add_argument(
        "--elevation-deg",
        type=float,
        nargs="+",
        default=None,
        metavar="A",
        help="the boom's elevation during the move, deg (theta2 + 90; a lift move is centred "
        "on it); several give one case each (default: about horizontal, a lift move "
        "starting at -2.5 deg)",
    )
    add_jobs_argument(p)
    add_output_arguments(p)


def plan(args, machine: AwpMachine) -> list[Move]:
    for name in ("move_s", "window_s", "max_settle_s"):
        positive("--" + name.replace("_", "-"), getattr(args, name))
    payloads = args.payload_kg if args.payload_kg is not None else [machine.controller.payload_kg]
    for kg in payloads:
        if not 0.0 <= kg <= 1.2 * machine.rated_payload_kg:
            raise InputError(f"--payload-kg {kg:g} outside 0 .. {1.2 * machine.rated_payload_kg:g} kg")
    check_jobs(args.jobs)
    axes = ("lift", "slew") if args.axis == "both" else (args.axis,)
    elevations = args.elevation_deg if args.elevation_deg is not None else [None]
    moves = []
    for axis in axes:
        for el_deg in elevations:
            el = start_elevation(machine, axis, el_deg, args.move_s)  # check before any run
            for kg in payloads:
                for extend in (False, True) if args.extend else (False,):
                    for l3 in args.l3:
                        start_joints(machine, l3, el)
                        for sh in args.shapers:
                            moves.append(
                                Move(
                                    axis,
                                    l3,
                                    el,
                                    args.move_s,
                                    kg,
                                    sh,
                                    extend,
                                    after_s=max(args.window_s, 1.0),
                                    max_settle_s=args.max_settle_s,
                                    elevation_deg=el_deg,
                                )
                            )
    return moves


def _one(job):
    machine, mv, window_s = job
    rec = run_move(machine, mv)
    c = machine.controller
    ramp_step = (
        machine.hardware.valves.lift.max_flow_m3s if mv.axis == "lift" else machine.hardware.valves.slew.max_flow_m3s
    )
    ramp_step *= 1.0 / (c.rate_hz * c.safety.stop_ramp_s)
    return rec.compact(), metrics(rec, mv, window_s, ramp_step)


def run_all(machine: AwpMachine, moves: list[Move], window_s: float, jobs: int | None = None):
    """(Record, MoveMetrics) per move, in order; ``jobs`` > 1 runs them in worker processes."""
    return pool_map(_one, [(machine, mv, window_s) for mv in moves], machine, jobs)


def case_dict(mv: Move, m: MoveMetrics, rec: Record) -> dict:
    el = mv.elevation_deg
    return {
        "l3_m": mv.l3_m,
        "axis": mv.axis,
        "shaper": mv.shaper,
        "payload_kg": mv.payload_kg,
        "extend": mv.extend,
        "l3_at_stop_m": float(rec.l3[_index(rec)]),
        "elevation_deg": el if el is not None else round(math.degrees(mv.elevation_rad), 6),
        "elevation_start_deg": math.degrees(mv.elevation_rad),
        "residual_rms_mps2": m.residual_rms_mps2,
        "residual_peak_mps2": m.residual_peak_mps2,
        "stop_rms_mps2": m.stop_rms_mps2,
        "settle_s": m.settle_s,
        "stop_delay_s": m.stop_delay_s,
        "shaper_delay_s": m.shaper_delay_s,
        "sensor_rms_mps2": m.sensor_rms_mps2,
        "max_du_s_jump": m.max_du_s_jump,
        "delay_jump_s": m.delay_jump_s,
        "omega_true_rad_s": m.omega_true,
        "zeta_true": m.zeta_true,
    }


def _index(rec: Record) -> int:
    import bisect

    return min(bisect.bisect_left(rec.t, rec.t_stop), len(rec.t) - 1)


def add_reductions(cases: list[dict]) -> None:
    """``rms_cut_pct`` of each case against the unshaped case of the same condition."""
    base = {_cond(c): c["residual_rms_mps2"] for c in cases if c["shaper"] == "none"}
    for c in cases:
        b = base.get(_cond(c))
        c["rms_cut_pct"] = None if b is None or b == 0 else 100.0 * (1.0 - c["residual_rms_mps2"] / b)


def _cond(c: dict) -> tuple:
    return (c["axis"], c["l3_m"], c["elevation_deg"], c["payload_kg"], c["extend"])


def check_targets(cases: list[dict], machine: AwpMachine) -> dict:
    """The issue's claims, each True/False with the numbers behind it."""
    tv = [c for c in cases if c["shaper"] == "tvzv" and c["rms_cut_pct"] is not None]
    out: dict = {}
    if tv:
        worst = min(tv, key=lambda c: c["rms_cut_pct"])
        out["tvzv_min_rms_cut_pct"] = worst["rms_cut_pct"]
        out["tvzv_cuts_80pct_everywhere"] = worst["rms_cut_pct"] >= 80.0
        out["tvzv_cuts_90pct_everywhere"] = worst["rms_cut_pct"] >= 90.0
        out["tvzv_worst_case"] = _label(worst)
        out["tvzv_rms_cut_pct_by_plane"] = cut_table(tv, "axis")
        out["tvzv_rms_cut_pct_by_elevation"] = cut_table(tv, "elevation_deg")
        out["tvzv_min_rms_cut_pct_by_payload"] = {
            f"{kg:g}": min(c["rms_cut_pct"] for c in tv if c["payload_kg"] == kg)
            for kg in sorted({c["payload_kg"] for c in tv})
        }
        fixed = {_cond(c): c for c in cases if c["shaper"] == "fixed_zv"}
        versus = [(c, fixed[_cond(c)]) for c in tv if _cond(c) in fixed]
        if versus:  # the time-varying ZV against the paper's fixed ZV, condition by condition
            out["tvzv_beats_fixed_zv_everywhere"] = all(
                c["residual_rms_mps2"] < f["residual_rms_mps2"] for c, f in versus
            )
            out["tvzv_loses_to_fixed_zv"] = [
                _label(c) for c, f in versus if not c["residual_rms_mps2"] < f["residual_rms_mps2"]
            ]
    fz = {(_cond(c)): c for c in cases if c["shaper"] == "fixed_zv"}
    zvd = {(_cond(c)): c for c in cases if c["shaper"] == "zvd"}
    ratios = []
    for key, c in fz.items():
        if key in zvd and zvd[key]["shaper_delay_s"] > 0:
            ratios.append(c["shaper_delay_s"] / zvd[key]["shaper_delay_s"])
    if ratios:
        out["fixed_zv_delay_over_zvd"] = max(ratios, key=lambda r: abs(r - 0.5))
    f = machine.controller.fixed_zv
    out["fixed_zv_half_period_s"] = math.pi / (f.omega_rad_s * math.sqrt(1 - f.zeta**2))
    return out


def _label(c: dict) -> str:
    return (
        f"{c['axis']} {c['l3_m']:g} m {c['elevation_deg']:g} deg {c['payload_kg']:g} kg"
        f"{' extending' if c['extend'] else ''}"
    )


def cut_table(cases: list[dict], key: str) -> dict:
    """{value of ``key``: {"min", "median", "n"}} of ``rms_cut_pct`` over ``cases``."""
    import statistics

    out = {}
    for v in sorted({c[key] for c in cases}):
        cuts = [c["rms_cut_pct"] for c in cases if c[key] == v]
        out[f"{v:g}" if isinstance(v, float) else str(v)] = {
            "min": min(cuts),
            "median": statistics.median(cuts),
            "n": len(cuts),
        }
    return out


COLUMNS = [
    Column("axis", "axis"),
    Column("l3_m", "l3 m", ".2f"),
    Column("elevation_deg", "elev deg", ".0f"),
    Column("payload_kg", "load kg", ".0f"),
    Column("extend", "ext"),
    Column("shaper", "shaper"),
    Column("residual_rms_mps2", "rms m/s2", ".4f"),
    Column("residual_peak_mps2", "peak m/s2", ".4f"),
    Column("rms_cut_pct", "cut %", ".1f"),
    Column("stop_rms_mps2", "rms@stop", ".4f"),
    Column("settle_s", "settle s", ".2f"),
    Column("stop_delay_s", "stop s", ".3f"),
    Column("shaper_delay_s", "shaper s", ".3f"),
    Column("sensor_rms_mps2", "sensor rms", ".4f"),
    Column("max_du_s_jump", "dU_s max", ".2f"),
]


def run(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine

    machine = load_machine(args.machine)
    moves = plan(args, machine)
    results = run_all(machine, moves, args.window_s, args.jobs)
    cases = [case_dict(mv, m, rec) for mv, (rec, m) in zip(moves, results)]
    add_reductions(cases)
    summary = check_targets(cases, machine)
    rep = Report(
        "shaping",
        "Input shaping on the twin (paper Fig. 7): residual vibration after a full-speed stop",
        cases,
        COLUMNS,
        summary=summary,
        notes=_notes(args),
        figures=[_figure(moves, results, cond) for cond in _conditions(moves)],
    )
    return finish(args, rep)


def _notes(args) -> list[str]:
    return [
        f"Each run: full stick for {args.move_s:g} s, then the stick released (enable held). "
        "Vibration = second derivative of the twin's true tip deflection (lift and slew planes); "
        f"rms/peak over the {args.window_s:g} s after the shaped flow reached zero (rms@stop: over the "
        f"{args.window_s:g} s after the stop command, incl. the deceleration); settle = envelope below "
        f"{SETTLE_MPS2} m/s^2 for good; stop = stop command to zero shaped flow; shaper = extra "
        "delay after the unshaped ramp reached zero; sensor rms = the accelerometer with its noise; "
        "dU_s max = largest tick-to-tick step of the shaped flow in units of the ramp's step."
    ]


def _conditions(moves: list[Move]) -> list[tuple]:
    seen = []
    for mv in moves:
        key = _move_cond(mv)
        if key not in seen:
            seen.append(key)
    return seen


def _move_cond(mv: Move) -> tuple:
    el = mv.elevation_deg if mv.elevation_deg is not None else round(math.degrees(mv.elevation_rad), 6)
    return mv.axis, mv.l3_m, el, mv.payload_kg, mv.extend


def _figure(moves, results, cond) -> Figure:
    axis, l3, el, kg, extend = cond
    runs = [(mv, rec) for mv, (rec, _) in zip(moves, results) if _move_cond(mv) == cond]

    def draw(fig):
        import numpy as np

        top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
        for mv, rec in runs:
            t, a_l, a_s, _ = vibration(rec)
            a = a_l if axis == "lift" else a_s
            top.plot(t - rec.t_stop, a, lw=0.9, label=mv.shaper)
            bottom.plot(t - rec.t_stop, np.asarray(rec.u_s) * 6e4, lw=0.9, label=mv.shaper)
        top.axhspan(-SETTLE_MPS2, SETTLE_MPS2, color="0.85", zorder=0)
        top.set_ylabel(f"tip vibration, {axis} plane (m/s$^2$)")
        bottom.set_ylabel("shaped flow U$_s$ (L/min)")
        bottom.set_xlabel("time after the stop command (s)")
        top.set_xlim(-mv.move_s, 8.0)
        top.legend(ncol=5, fontsize=8)
        top.set_title(f"{axis}, l3 = {l3:g} m, elevation {el:g} deg{' extending' if extend else ''}, load {kg:g} kg")

    name = f"{axis}_l3_{l3:g}_el_{el:g}_load_{kg:g}{'_extend' if extend else ''}".replace(".", "p").replace("-", "m")
    return Figure(
        name, f"Tip vibration: {axis}, l3 = {l3:g} m, {el:g} deg, {kg:g} kg{', extending' if extend else ''}", draw
    )
