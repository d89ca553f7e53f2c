"""The live mode tracker: omega and zeta identified after every stop, beside the shaper table's.

After each stop (the valve flows of the slew or the lift section were not zero and now all four
are) the tracker records the tip accelerometer's free decay: from ``settle_s`` after the flows
reached zero (the spools closed) for ``record_s``. It then identifies omega and zeta of each
plane that moved from that record alone, with the calibration's own code
(:func:`awp_console.control.identify.fit_damped` on the plane's signal, gravity removed by
:func:`awp_console.control.accel.tip_accel_world_array` with the measured basket yaw), and
looks the shaper table up at the pose and payload estimate of the stop
(:func:`awp_console.control.shaper_table.design_for_l3`). A drift of the identified omega from
the table's by more than ``drift_limit`` (5 %) raises the "recalibrate" notice.

A record cut short by a new move (any flow not zero) is fitted only if it holds ``min_record_s``;
a fit whose decay amplitude is not ``min_snr`` times its residual (the sensor noise) is not
reported (a well-shaped stop may leave too little vibration to identify: that is no drift).

Threads: :meth:`ModeTracker.feed` is cheap (the loop thread calls it every tick, no numpy);
:meth:`ModeTracker.process` makes the fits (tens of ms) and belongs to another thread (the
console's display thread) or to a script between ticks.

:class:`CalibrationScript` is the calibrate routine a console or a script drives through the
:class:`~awp_console.runtime.MachineLoop` (twin or CAN link alike): per plane a full-stick open
loop move for ``move_s``, then neutral for the ring-down; the tracker identifies each one.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

from awp_console.control.accel import AccelXyz

# scipy.signal and .optimize take ~1.4 s to import: at import time here, not on the display
# thread at the first stop after the console started (a frozen view for that long)
from awp_console.control.identify import dominant_component, fit_damped
from awp_console.control.shaper_table import HALF_PI, design_for_l3
from awp_console.errors import InputError

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike

    from awp_console.config.awp import AwpMachine, ShaperTable
    from awp_console.control.controller import ControllerStatus
    from awp_console.control.identify import ModalFit
    from awp_console.signals import SensorFrame, ValveDemands


class SnapshotLike(Protocol):
    """What :meth:`ModeTracker.feed_snapshot` reads of a :class:`~awp_console.runtime.Snapshot`
    (a Protocol: control does not import the runtime above it)."""

    @property
    def t_s(self) -> float: ...
    @property
    def frame(self) -> SensorFrame | None: ...
    @property
    def status(self) -> ControllerStatus | None: ...
    @property
    def demands(self) -> ValveDemands: ...


class _TimedAccel(AccelXyz, Protocol):
    """One accelerometer sample with its time (the link's ``AccelSample``)."""

    @property
    def t_s(self) -> float: ...


PLANES = ("slew", "lift")  # the shaped planes, in the flow order (slew = index 0, lift = 1)
FLOW_ZERO_FRAC = 1e-3  # a flow below this share of the valve's maximum counts as zero


@dataclass(frozen=True)
class TrackerSettings:
    settle_s: float = 0.3  # after the flows reached zero (as experiment calibrate)
    record_s: float = 4.0  # free decay fitted
    min_record_s: float = 2.0  # a record cut short by a new move is fitted if this long
    drift_limit: float = 0.05  # |omega_id / omega_table - 1| above this: recalibrate
    min_snr: float = 4.0  # decay amplitude / fit residual below this: not identifiable

    def __post_init__(self) -> None:
        for name in ("settle_s", "record_s", "min_record_s", "drift_limit", "min_snr"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise InputError(f"mode tracker: {name} {v!r} must be a finite number > 0")
        if self.min_record_s > self.record_s:
            raise InputError(
                f"mode tracker: min_record_s {self.min_record_s:g} s must not exceed record_s {self.record_s:g} s"
            )


@dataclass(frozen=True)
class ModeEstimate:
    """One plane identified after one stop, with the table's values at the same pose."""

    plane: str
    t_stop_s: float  # the flows reached zero
    omega_id_rad_s: float
    zeta_id: float
    omega_table_rad_s: float
    zeta_table: float
    l3_m: float
    elevation_deg: float
    payload_kg: float
    amplitude_mps2: float
    residual_mps2: float
    record_s: float
    drift_limit: float = 0.05

    @property
    def drift(self) -> float:
        """omega_id / omega_table - 1."""
        return self.omega_id_rad_s / self.omega_table_rad_s - 1.0

    @property
    def recalibrate(self) -> bool:
        return abs(self.drift) > self.drift_limit

    def describe(self) -> str:
        return (
            f"{self.plane}: omega {self.omega_id_rad_s:.2f} rad/s (table {self.omega_table_rad_s:.2f}, "
            f"{100.0 * self.drift:+.1f} %), zeta {self.zeta_id:.3f} (table {self.zeta_table:.3f}) "
            f"at l3 {self.l3_m:.1f} m, {self.elevation_deg:.0f} deg, {self.payload_kg:.0f} kg"
        )


@dataclass
class _Window:
    planes: tuple[str, ...]
    t_stop_s: float
    l3_m: float
    theta2_rad: float
    payload_kg: float
    t: list[float] = field(default_factory=list)
    acc: list[tuple[float, float, float]] = field(default_factory=list)
    theta5: list[float] = field(default_factory=list)


class ModeTracker:
    """Stop detection and ring-down identification; see the module doc.

    ``tables``: {"slew": ShaperTable, "lift": ShaperTable} (the controller's calibration);
    ``max_flow_m3s``: the four valve sections' maximum flows, AXES order (what "zero" means)."""

    def __init__(
        self,
        tables: Mapping[str, ShaperTable],
        max_flow_m3s: Sequence[float],
        settings: TrackerSettings | None = None,
        history: int = 20,
    ) -> None:
        missing = [p for p in PLANES if p not in tables]
        if missing:
            raise InputError(f"mode tracker: no shaper table for {', '.join(missing)}")
        if len(max_flow_m3s) != 4 or not all(math.isfinite(q) and q > 0.0 for q in max_flow_m3s):
            raise InputError(f"mode tracker: max_flow_m3s must be 4 flows > 0, got {max_flow_m3s!r}")
        self.tables = dict(tables)
        self.settings = settings or TrackerSettings()
        self._eps = tuple(FLOW_ZERO_FRAC * q for q in max_flow_m3s)
        self._moved: set[str] = set()
        self._window: _Window | None = None
        self._queue: deque[_Window] = deque()
        self._lock = threading.Lock()
        self.estimates: deque[ModeEstimate] = deque(maxlen=history)
        self.latest: dict[str, ModeEstimate] = {}
        self.skipped: deque[str] = deque(maxlen=history)  # why a stop gave no estimate

    @classmethod
    def for_machine(cls, machine: AwpMachine, settings: TrackerSettings | None = None) -> ModeTracker:
        v = machine.hardware.valves
        sh = machine.controller.shaper
        flows = (v.slew.max_flow_m3s, v.lift.max_flow_m3s, v.tele.max_flow_m3s, v.yaw.max_flow_m3s)
        return cls({"slew": sh.slew, "lift": sh.lift}, flows, settings)

    # -- the loop thread --------------------------------------------------------------------
    def feed(
        self,
        t_s: float,
        flows: Sequence[float],
        accel: Iterable[_TimedAccel],
        theta2_rad: float,
        l3_m: float,
        theta5_rad: float,
        payload_kg: float,
    ) -> None:
        """One tick: ``flows`` the four valve demands sent (m^3/s, AXES order), ``accel`` the
        tick's accelerometer samples (``AccelSample``: basket frame, specific force), the measured
        theta2, l3, theta5 and the payload estimate the shaper uses."""
        eps = self._eps
        moving = False
        for i in range(4):
            if abs(flows[i]) > eps[i]:
                moving = True
                if i < 2:
                    self._moved.add(PLANES[i])
        w = self._window
        if moving:
            if w is not None:  # a new move cuts the record short
                self._window = None
                self._close(w)
            return
        s = self.settings
        if w is None:
            if not self._moved:
                return
            planes = tuple(p for p in PLANES if p in self._moved)
            self._moved = set()
            w = self._window = _Window(planes, t_s, l3_m, theta2_rad, payload_kg)
        t_from = w.t_stop_s + s.settle_s
        for a in accel:
            if a.t_s >= t_from:
                w.t.append(a.t_s)
                w.acc.append((a.ax_mps2, a.ay_mps2, a.az_mps2))
                w.theta5.append(theta5_rad)
        if t_s >= t_from + s.record_s:
            self._window = None
            self._close(w)

    def feed_snapshot(self, snap: SnapshotLike) -> None:
        """:meth:`feed` from a :class:`~awp_console.runtime.Snapshot` (the loop's listener)."""
        st, frame = snap.status, snap.frame
        if st is None or frame is None:
            return
        d = snap.demands
        j = st.joints
        self.feed(
            snap.t_s,
            (d.slew_m3s, d.lift_m3s, d.tele_m3s, d.yaw_m3s),
            frame.accel,
            j.theta2,
            j.l3,
            frame.theta5_rad.value,
            st.payload_kg,
        )

    def _close(self, w: _Window) -> None:
        span = w.t[-1] - w.t[0] if len(w.t) > 1 else 0.0
        if span + 1e-9 < self.settings.min_record_s:
            self.skipped.append(f"stop at {w.t_stop_s:.1f} s: record {span:.1f} s cut short by a new move")
            return
        with self._lock:
            self._queue.append(w)

    # -- another thread ---------------------------------------------------------------------
    @property
    def pending(self) -> int:
        """Records waiting for :meth:`process`."""
        return len(self._queue)

    def process(self) -> list[ModeEstimate]:
        """Fit every completed record; returns the new estimates (also in :attr:`latest`)."""
        out = []
        while True:
            with self._lock:
                if not self._queue:
                    break
                w = self._queue.popleft()
            for plane in w.planes:
                try:
                    est = self._identify(w, plane)
                except InputError as e:
                    self.skipped.append(f"{plane} stop at {w.t_stop_s:.1f} s: {e}")
                    continue
                if est is not None:
                    out.append(est)
                    self.estimates.append(est)
                    self.latest[plane] = est
        return out

    def _identify(self, w: _Window, plane: str) -> ModeEstimate | None:
        import numpy as np

        t = np.asarray(w.t)
        fit = fit_plane(t, np.asarray(w.acc), np.asarray(w.theta5), plane)
        s = self.settings
        if not fit.amplitude >= s.min_snr * fit.residual_rms:
            self.skipped.append(
                f"{plane} stop at {w.t_stop_s:.1f} s: ring-down {fit.amplitude:.3f} m/s^2 too small "
                f"to identify (noise {fit.residual_rms:.3f})"
            )
            return None
        elevation = w.theta2_rad + HALF_PI
        omega_t, zeta_t = design_for_l3(self.tables[plane], w.l3_m, w.payload_kg, elevation)
        return ModeEstimate(
            plane,
            w.t_stop_s,
            fit.omega_rad_s,
            fit.zeta,
            omega_t,
            zeta_t,
            w.l3_m,
            math.degrees(elevation),
            w.payload_kg,
            fit.amplitude,
            fit.residual_rms,
            float(t[-1] - t[0]),
            s.drift_limit,
        )

    # -- what the console shows -------------------------------------------------------------
    def notice(self) -> str:
        """The "recalibrate" notice ("" while every plane's latest estimate is within the limit)."""
        bad = [e for e in (self.latest.get(p) for p in PLANES) if e is not None and e.recalibrate]
        if not bad:
            return ""
        parts = ", ".join(
            f"{e.plane} mode {e.omega_id_rad_s:.2f} rad/s vs table {e.omega_table_rad_s:.2f} ({100 * e.drift:+.1f} %)"
            for e in bad
        )
        return f"recalibrate: {parts} (drift > {100 * self.settings.drift_limit:.0f} %)"

    def describe(self) -> str:
        """Markdown lines: the latest estimate per plane, or what the tracker is waiting for."""
        lines = [self.latest[p].describe() for p in PLANES if p in self.latest]
        if self._window is not None:
            lines.append(f"recording the ring-down after the stop at {self._window.t_stop_s:.1f} s")
        if not lines:
            lines.append("no stop identified yet")
        if self.skipped and not self.latest:
            lines.append(self.skipped[-1])
        return "  \n".join(lines)


def fit_plane(t: Sequence[float] | np.ndarray, acc: ArrayLike, theta5_rad: ArrayLike, plane: str) -> ModalFit:
    """omega and zeta of ``plane`` from an accelerometer record (``acc`` (n, 3), basket frame,
    gravity in; ``theta5_rad`` the measured basket yaw per sample): the lift plane on the
    dominant direction of the turntable frame's x-z motion, the slew plane on y."""
    from awp_console.control.accel import tip_accel_world_array

    if plane not in PLANES:
        raise InputError(f"mode tracker: plane {plane!r} is not one of {', '.join(PLANES)}")
    if len(t) < 50:
        raise InputError(f"ring-down of {len(t)} samples: need >= 50")
    motion = tip_accel_world_array(acc, 0.0, theta5_rad)  # turntable frame, gravity removed
    sig = dominant_component(motion[:, [0, 2]]) if plane == "lift" else motion[:, 1] - motion[:, 1].mean()
    return fit_damped(t, sig)


@dataclass
class CalibrationScript:
    """The calibrate routine at the current pose, as operator sticks (open loop): per plane in
    ``planes`` full stick (``direction``) for ``move_s``, then neutral for ``wait_s`` (the
    tracker's settle and record plus a margin). Drive it with :meth:`sticks` each tick (time
    starts at the first call); the controller's shaper should be "none" meanwhile (a shaped
    stop leaves little to identify) and ``enable`` held by the operator."""

    planes: tuple[str, ...] = ("lift", "slew")
    move_s: float = 0.5
    wait_s: float = 4.6
    direction: dict[str, float] = field(default_factory=lambda: {"lift": 1.0, "slew": 1.0})
    t0: float = math.nan

    def __post_init__(self) -> None:
        bad = [p for p in self.planes if p not in PLANES]
        if bad or not self.planes:
            raise InputError(f"calibration: planes {self.planes!r} must be among {', '.join(PLANES)}")
        if not (self.move_s > 0.0 and self.wait_s > 0.0):
            raise InputError(f"calibration: move_s {self.move_s!r} and wait_s {self.wait_s!r} must be > 0")

    @property
    def duration_s(self) -> float:
        return len(self.planes) * (self.move_s + self.wait_s)

    def sticks(self, t_s: float) -> tuple[float, float, float, float]:
        if self.t0 != self.t0:
            self.t0 = t_s
        dt = t_s - self.t0
        k = int(dt // (self.move_s + self.wait_s))
        if k >= len(self.planes) or dt - k * (self.move_s + self.wait_s) >= self.move_s:
            return (0.0, 0.0, 0.0, 0.0)
        plane = self.planes[k]
        v = self.direction.get(plane, 1.0)
        return (v, 0.0, 0.0, 0.0) if plane == "slew" else (0.0, v, 0.0, 0.0)

    def done(self, t_s: float) -> bool:
        return self.t0 == self.t0 and t_s - self.t0 >= self.duration_s


__all__ = [
    "CalibrationScript",
    "FLOW_ZERO_FRAC",
    "ModeEstimate",
    "ModeTracker",
    "PLANES",
    "TrackerSettings",
    "fit_plane",
]
