"""What the machine loop buffers for the display after each tick: accelerometer and tracking
rings, tip paths, the laser ray, the mode tracker's and the payload estimate's feed.

The loop thread only queues each tick's snapshot (:meth:`Telemetry.defer`); the display thread
records the queued ticks, in order, at the start of each frame that reads the buffers (a third of
them, ``display.reads_telemetry``, or any frame once :data:`DRAIN_AT` are queued;
:meth:`Telemetry.drain`), before it reads them (issue 15). A tick that runs 10 ms after the last one finds its caches cold
on this VM: recording it there took about 100 us of the loop thread's CPU a tick (10 us when it
follows another), a few ticks in a row in the display thread take a fraction of that. The loop
thread records the ticks itself while a scenario runs (the scenario reads each tick's
acceleration and laser dot as it comes) and when :data:`PENDING_MAX` are queued (a console whose
frames are not built: a classroom station nobody watches).
"""

from __future__ import annotations

import math
import threading
from collections import deque

import numpy as np

from awp_console.console import plots
from awp_console.control.accel import tip_accels_turntable
from awp_console.control.kinematics import Joints, Kinematics
from awp_console.control.mode_tracker import ModeTracker
from awp_console.control.payload_estimate import PayloadEstimator
from awp_console.training.scenarios import building_face, laser_ray

PATH_EVERY = 5  # ticks per tip-path sample (20 Hz)
#: ticks queued at most before the loop thread records them itself
PENDING_MAX = 32
#: ticks queued from which any display frame records them (one that reads no buffer included)
DRAIN_AT = PENDING_MAX // 2


def actual_tip(snap) -> np.ndarray | None:
    """True tip (twin) or the controller's estimate (real machine), O0, m."""
    tr = snap.truth
    if tr is not None:
        tip = getattr(tr, "tip", None)
        if tip is not None:
            return np.array([tip.x, tip.y, tip.z]) if hasattr(tip, "x") else np.asarray(tip[:3], dtype=float)
    st = snap.status
    return None if st is None else np.array([st.tip.x, st.tip.y, st.tip.z])


class Telemetry:
    def __init__(self, machine, building):
        self.m, self.building = machine, building
        self.acc_rate = machine.sensors.tip_accelerometer.rate_hz
        self.accel = plots.Ring(int(plots.WINDOW_S * self.acc_rate) + 16, 3)
        self.ticks = plots.Ring(int(plots.WINDOW_S * 100) + 16, 6)  # err, laser err, U/U_s lift, slew
        self.path_d = plots.Ring(2000, 3)
        self.path_a = plots.Ring(2000, 3)
        self.accel_mag = 0.0
        self._snap = None  # the latest tick's snapshot (with a status)
        self._laser_of: tuple = (None, None)  # (snapshot, its laser ray)
        self.err = float("nan")
        self._tick_n = 0
        self.tracker = ModeTracker.for_machine(machine)  # fed here, fitted by the display thread
        self.payload = (  # the lift pressures' payload estimate, shown beside the load cell
            PayloadEstimator(machine, Kinematics(machine), 1.0 / machine.controller.rate_hz)
            if machine.controller.payload_estimate is not None
            else None
        )
        self.load_cell_kg: float | None = None
        #: the building face (a point, the normal) as floats, for the laser every tick
        self._face = building_face(building)
        self._pending: deque = deque()  # ticks' snapshots queued by the loop thread, oldest first
        #: held while queued ticks are recorded (by one thread at a time, in order)
        self.lock = threading.Lock()

    def clear_paths(self) -> None:
        with self.lock:  # the ticks before the clear first
            self.drain_locked()
            self.path_d.clear()
            self.path_a.clear()

    # -- the queue -----------------------------------------------------------------------------
    def defer(self, snap) -> bool:
        """Queue a tick's snapshot (the loop thread); True when :data:`PENDING_MAX` are queued."""
        pending = self._pending
        pending.append(snap)
        return len(pending) >= PENDING_MAX

    def queued(self) -> int:
        """Ticks queued, not yet recorded."""
        return len(self._pending)

    def drain(self) -> None:
        """Record the queued ticks, oldest first (the display thread, before it reads)."""
        with self.lock:
            self.drain_locked()

    def drain_locked(self) -> None:
        """:meth:`drain` with :attr:`lock` held by the caller."""
        pending = self._pending
        while pending:
            snap = pending.popleft()
            self.record(snap)
            self.record_flows(snap, math.nan)  # no scenario ran: no laser-to-edge error

    def record(self, snap) -> None:
        """Accelerometer samples, tracking error and paths of one tick. The tip (on the twin its
        true pose, the costliest part of a tick here) is computed only on ticks that need it
        (Cartesian mode's tracking error, a path sample); the laser ray when it is read."""
        frame, st = snap.frame, snap.status
        self.tracker.feed_snapshot(snap)
        if frame is not None and st is not None and self.payload is not None:
            self.payload.update(snap.t_s, frame, st.joints.theta2, st.joints.l3)
            self.load_cell_kg = None if frame.load_kg is None else frame.load_kg.value
        if frame is not None and frame.accel:
            # specific force in the basket frame -> motion, gravity removed (plots.accel_motion)
            ring = self.accel
            for a, motion in zip(frame.accel, tip_accels_turntable(frame.accel, frame.theta5_rad.value)):
                ring.append(a.t_s, motion)
            x, y, z = motion
            self.accel_mag = math.sqrt(x * x + y * y + z * z)
        self.err = float("nan")
        if st is None:
            return
        self._snap = snap
        self._tick_n += 1
        path_tick = self._tick_n % PATH_EVERY == 0
        if st.x_d is None and not path_tick:
            return
        tip = actual_tip(snap)
        if st.x_d is not None and tip is not None:
            self.err = math.sqrt((st.x_d.x - tip[0]) ** 2 + (st.x_d.y - tip[1]) ** 2 + (st.x_d.z - tip[2]) ** 2)
        if path_tick:
            if st.x_d is not None:
                self.path_d.append(snap.t_s, (st.x_d.x, st.x_d.y, st.x_d.z))
            if tip is not None:
                self.path_a.append(snap.t_s, tuple(tip))

    @property
    def laser(self):
        """The laser ray of the latest tick recorded (:meth:`laser_of`; the edge scenario's, every
        tick while it runs); None before a tick."""
        snap = self._snap
        return None if snap is None else self.laser_of(snap)

    def laser_of(self, snap):
        """The laser ray of a tick's snapshot with a status (:meth:`laser_ray`), computed when
        first read for it (the display's frame reads its own snapshot's)."""
        seen, ray = self._laser_of
        if seen is not snap:
            ray = self.laser_ray(snap.status.joints, actual_tip(snap))
            self._laser_of = (snap, ray)
        return ray

    def record_flows(self, snap, laser_err: float) -> None:
        st = snap.status
        u, us = (st.u, st.u_s) if st is not None else ((0.0,) * 4, (0.0,) * 4)
        k = plots.M3S_TO_LPM
        self.ticks.append(snap.t_s, (self.err, laser_err, u[1] * k, us[1] * k, u[0] * k, us[0] * k))

    def laser_ray(self, j: Joints, tip: np.ndarray | None):
        """(origin, hit) of the basket's laser on the building face, or None
        (:func:`awp_console.training.scenarios.laser_ray`)."""
        return laser_ray(self.building, self._face, self.m.geometry.base_height_m, j, tip)
