"""The scripted driver of every exercise (demos and tests): a careful operator, as a function.

A driver is called once per control tick with the attempt time, the latest snapshot (None
before the first tick) and the :class:`~awp_console.training.attempt.Attempt`; it returns an
:class:`~awp_console.training.attempt.Action` or None when it has finished. It sees what an
operator sees: the basket's true position (the twin's truth, what the eye sees from the
platform), the basket heading and the machine's alarms and faults; and it is told when an
instructor has dealt with a fault (``attempt.injected``), as the instructor would say so.

``autopilot(exercise, machine)`` returns the exercise's driver; :func:`bad_driver` one that
does the task the wrong way (for tests showing that criteria can fail).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from awp_console.config.exercise import Exercise
from awp_console.control.controller import Mode, OperatorCommand
from awp_console.training.attempt import Action
from awp_console.training.trace import tip_of

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

NEUTRAL = (0.0, 0.0, 0.0, 0.0)


def _act(
    mode: Mode, sticks: Sequence[float] = NEUTRAL, *, enable: bool = True, estop: bool = False, reset: bool = False
) -> Action:
    s0, s1, s2, s3 = (max(-1.0, min(1.0, float(v))) for v in sticks)
    return Action(OperatorCommand(mode=mode, sticks=(s0, s1, s2, s3), enable=enable, estop=estop), reset)


class Script:
    """Open-loop timed segments: (duration_s, sticks or a function of the segment's time,
    enable, estop, reset); None after the last."""

    def __init__(self, segments, mode: Mode = "open_loop"):
        self.segments = list(segments)
        self.mode = mode
        self._ends = np.cumsum([s[0] for s in self.segments])

    def __call__(self, t: float, snap, attempt) -> Action | None:
        i = int(np.searchsorted(self._ends, t, side="right"))
        if i >= len(self.segments):
            return None
        dur, sticks, enable, estop, reset = self.segments[i]
        t_seg = t - (self._ends[i] - dur)
        if callable(sticks):
            sticks = sticks(t_seg)
        return _act(self.mode, sticks, enable=enable, estop=estop, reset=reset)


def _seg(dur, sticks=NEUTRAL, enable=True, estop=False, reset=False):
    return (dur, sticks, enable, estop, reset)


class CartesianDriver:
    """Cartesian mode: drive the true tip along ``path`` (points, O0) with a look-ahead point on
    the current leg and a proportional speed that creeps into each stop; hold the basket
    heading at ``heading_rad``. ``stops``: indices of points to hold ``hold_s`` at (within
    ``tol_m``); after the last point it holds ``end_hold_s`` and finishes."""

    def __init__(
        self,
        machine: AwpMachine,
        path,
        *,
        heading_rad: float | None = None,
        stops=(),
        tol_m: float = 0.05,
        hold_s: float = 1.3,
        end_hold_s: float = 1.0,
        v_max_mps: float = 0.35,
        kp_per_s: float = 0.9,
        lookahead_m: float = 0.6,
    ):
        lim = machine.limits.cartesian
        self.v_xy, self.v_z, self.w_phi = lim.v_xy_max_mps, lim.v_z_max_mps, math.radians(lim.phi_rate_max_deg_s)
        self.path = [np.asarray(p, dtype=float) for p in path]
        self.heading = heading_rad
        self.stops = set(stops) | {len(self.path) - 1}
        self.tol, self.hold_s, self.end_hold_s = tol_m, hold_s, end_hold_s
        self.v_max, self.kp, self.look = v_max_mps, kp_per_s, lookahead_m
        self.leg = 0  # heading for path[leg]
        self._inside_since: float | None = None
        self._done_at: float | None = None
        self._start: np.ndarray | None = None

    def __call__(self, t: float, snap, attempt) -> Action | None:
        if snap is None or snap.status is None:
            return _act("cartesian", enable=False)
        tip = np.array(tip_of(snap))
        if self._start is None:
            self._start = tip
        if self._done_at is not None:
            if t - self._done_at >= self.end_hold_s:
                return None
            return _act("cartesian", self._sticks(snap, tip, self.path[-1]))
        goal = self.path[self.leg]
        prev = self._start if self.leg == 0 else self.path[self.leg - 1]
        if self.leg in self.stops:
            aim = goal if np.linalg.norm(goal - tip) < self.look else self._carrot(prev, goal, tip)
            if np.linalg.norm(goal - tip) <= self.tol:
                self._inside_since = t if self._inside_since is None else self._inside_since
                if t - self._inside_since >= self.hold_s:
                    self._next(t)
            else:
                self._inside_since = None
        else:
            aim = self._carrot(prev, goal, tip)
            if np.linalg.norm(goal - tip) <= self.look:
                self._next(t)
        return _act("cartesian", self._sticks(snap, tip, aim, creep=self.leg in self.stops))

    def _next(self, t: float) -> None:
        self._inside_since = None
        if self.leg == len(self.path) - 1:
            self._done_at = t
        else:
            self.leg += 1

    def _carrot(self, a: np.ndarray, b: np.ndarray, tip: np.ndarray) -> np.ndarray:
        ab = b - a
        L = float(np.linalg.norm(ab))
        if L < 1e-9:
            return b
        s = float(np.clip((tip - a) @ ab / L, 0.0, L))
        return a + ab * min(L, s + self.look) / L

    def _sticks(self, snap, tip: np.ndarray, aim: np.ndarray, creep: bool = True):
        e = aim - tip
        d = float(np.linalg.norm(e))
        speed = min(self.v_max, self.kp * d) if creep or d < 1e-9 else self.v_max
        v = e / d * speed if d > 1e-9 else np.zeros(3)
        w = 0.0
        if self.heading is not None:
            j = snap.status.joints
            err = (self.heading - (j.theta1 + j.theta5) + math.pi) % (2 * math.pi) - math.pi
            w = 1.5 * err
        return (v[0] / self.v_xy, v[1] / self.v_xy, v[2] / self.v_z, w / self.w_phi)


def _tip_of_start(machine: AwpMachine, ex: Exercise) -> np.ndarray:
    from awp_console.control.kinematics import Kinematics
    from awp_console.training.attempt import start_joints

    p = Kinematics(machine).fk(start_joints(ex))
    return np.array([p.x, p.y, p.z])


class Reactive:
    """Open loop: lift until the machine stops (an alarm for ``overload``, a latched fault for
    ``fault``), let go (``fault``: and press E-STOP) after a human's reaction time, wait for
    the instructor, (reset) and lower slowly."""

    def __init__(
        self, kind: str, *, react_s: float = 0.6, lift: float = 0.5, lower: float = -0.5, lower_s: float = 6.0
    ):
        self.kind, self.react_s, self.lift, self.lower, self.lower_s = kind, react_s, lift, lower, lower_s
        self.phase = "lift"
        self.t_phase = 0.0

    def _to(self, phase: str, t: float) -> None:
        self.phase, self.t_phase = phase, t

    def __call__(self, t: float, snap, attempt) -> Action | None:
        st = None if snap is None else snap.status
        dt = t - self.t_phase
        if self.phase == "lift":
            seen = st is not None and (bool(st.alarms) if self.kind == "overload" else bool(st.faults))
            if seen:
                self._to("react", t)
            return _act("open_loop", (0.0, self.lift, 0.0, 0.0))
        if self.phase == "react":  # still holding the stick: the operator has not reacted yet
            if dt >= self.react_s:
                self._to("stopped", t)
            return _act("open_loop", (0.0, self.lift, 0.0, 0.0))
        if self.phase == "stopped":
            estop = self.kind == "fault"
            clear = not attempt.injected and (self.kind == "fault" or (st is not None and not st.alarms))
            if clear and dt >= 1.0:
                self._to("release", t)
            return _act("open_loop", enable=False, estop=estop)
        if self.phase == "release":
            if dt >= 0.5:
                self._to("reset", t)
            return _act("open_loop", enable=False)
        if self.phase == "reset":
            self._to("lower", t)
            return _act("open_loop", enable=False, reset=self.kind == "fault")
        if self.phase == "lower":
            if dt >= self.lower_s:
                self._to("end", t)
            ramp = min(1.0, dt / 1.0, max(0.0, (self.lower_s - dt) / 1.0))
            return _act("open_loop", (0.0, self.lower * ramp, 0.0, 0.0))
        if dt >= 1.0:
            return None
        return _act("open_loop", enable=False)


def _raised_cosine(t0: float, t1: float, a: float, b: float):
    return lambda t: a + (b - a) * 0.5 * (1.0 - math.cos(math.pi * min(1.0, max(0.0, (t - t0) / (t1 - t0)))))


def autopilot(ex: Exercise, machine: AwpMachine):
    """The scripted driver that passes exercise ``ex``."""
    if ex.task == "familiarisation":
        segs = []
        for axis in range(4):
            for sign in (1.0, -1.0):
                s = [0.0] * 4
                s[axis] = 0.6 * sign
                segs += [_seg(1.5, tuple(s)), _seg(1.0, enable=False)]
        segs += [_seg(0.5, enable=False, estop=True), _seg(0.5, enable=False), _seg(0.1, enable=False, reset=True)]
        segs += [_seg(0.5, enable=False)]
        return Script(segs)
    if ex.task == "smooth":
        up = _raised_cosine(0.0, 2.5, 0.0, 0.8)
        down = _raised_cosine(0.0, 3.5, 0.8, 0.0)
        return Script(
            [
                _seg(2.5, lambda t: (0.0, up(t), 0.0, 0.0)),
                _seg(5.0, (0.0, 0.8, 0.0, 0.0)),
                _seg(3.5, lambda t: (0.0, down(t), 0.0, 0.0)),
                _seg(6.5, enable=False),
            ]
        )
    if ex.task in ("overload", "fault"):
        return Reactive(ex.task)
    start = _tip_of_start(machine, ex)
    if ex.task == "targets":
        pts = [(p.x_m, p.y_m, p.z_m) for p in ex.targets]
        return CartesianDriver(
            machine, pts, heading_rad=0.0, stops=range(len(pts)), tol_m=0.6 * ex.tolerance_m, hold_s=ex.hold_s + 0.4
        )
    if ex.task == "cartesian":
        r = np.hypot(start[0], start[1])
        u = np.array([start[0] / r, start[1] / r, 0.0])
        return CartesianDriver(machine, [start + 3.5 * u], heading_rad=math.atan2(u[1], u[0]), v_max_mps=0.3)
    if ex.task == "precision_stop":
        b = ex.obstacle
        assert b is not None  # the exercise schema requires it for precision_stop
        stop_x = b.x_min - ex.basket_half_m - 0.3
        return CartesianDriver(
            machine, [(stop_x, start[1], start[2])], heading_rad=0.0, v_max_mps=0.3, kp_per_s=0.5, end_hold_s=2.0
        )
    if ex.task == "edge":
        return _edge_driver(ex, machine)
    raise ValueError(f"no autopilot for task {ex.task!r}")


def _edge_driver(ex: Exercise, machine: AwpMachine):
    """The basket faces the wall (heading 0): its laser dot is the tip 0.3 m lower on the face,
    so the tip follows the edge path raised by 0.3 m, ``stand_off`` short of the face."""
    from awp_console.training.scenarios import load_building

    b = load_building()
    x = b.x_min - 2.0
    pts = [(x, p[1], p[2] + 0.3) for p in b.edge_path]
    return CartesianDriver(
        machine,
        pts,
        heading_rad=0.0,
        stops=(0,),
        tol_m=0.1,
        hold_s=0.5,
        end_hold_s=b.residual_window_s + 2.0,
        v_max_mps=0.3,
        lookahead_m=0.5,
    )


def bad_driver(ex: Exercise, machine: AwpMachine):
    """A careless operator (for tests): slams the lift stick and lets it snap back (smooth),
    drives straight through the target without stopping (precision stop, targets), keeps
    pushing through an alarm (overload)."""
    if ex.task == "smooth":
        return Script([_seg(7.0, (0.0, 1.0, 0.0, 0.0)), _seg(7.0, enable=False)])
    if ex.task == "overload":
        return Script([_seg(14.0, (0.0, 0.5, 0.0, 0.0)), _seg(0.2, enable=False), _seg(3.0, (0.0, 0.5, 0.0, 0.0))])
    if ex.task == "precision_stop":
        start = _tip_of_start(machine, ex)
        assert ex.obstacle is not None  # the exercise schema requires it for precision_stop
        return CartesianDriver(machine, [(ex.obstacle.x_min + 0.2, start[1], start[2])], v_max_mps=0.45, kp_per_s=5.0)
    raise ValueError(f"no bad driver for task {ex.task!r}")
