"""The scenarios on the AWP page: which one runs, what it says, and the vibration test's
scripted sticks. Pure glue between :mod:`scenarios` and the console (no viser here)."""

from __future__ import annotations

import math

from awp_console.control.mode_tracker import CalibrationScript
from awp_console.training.scenarios import EdgeFollow, VibrationTest, results_table

NEUTRAL = (0.0, 0.0, 0.0, 0.0)


class ScenarioRun:
    def __init__(self, building):
        self.building = building
        self.active: EdgeFollow | VibrationTest | CalibrationScript | None = None
        self.vib_results: list[tuple[str, dict[str, float]]] = []
        self.last_move_t0: float | None = None  # the last finished test's move start (twin time)
        self.last_stop_after_s = 0.0  # its residual window starts this long after the move start
        self.note = ""  # why the last test ended early

    def start(self, kind: str, shaper: str) -> str | None:
        """Start ``kind`` ("edge", "vibration", "calibrate", anything else: free); returns the mode
        it needs."""
        if kind == "edge":
            self.active = EdgeFollow(self.building)
            return "cartesian"
        self.note = ""
        if kind == "vibration":
            self.active = VibrationTest(shaper)
            return "open_loop"
        if kind == "calibrate":  # the mode tracker's ring-downs at the current pose
            self.active = CalibrationScript()
            return "open_loop"
        self.active = None
        return None

    def estop(self) -> None:
        if isinstance(self.active, (VibrationTest, CalibrationScript)):
            self.active = None

    @property
    def scripted(self) -> bool:
        """The scenario drives the sticks itself (the operator only holds ENABLE)."""
        return isinstance(self.active, (VibrationTest, CalibrationScript))

    def edge_error(self, t_s: float, laser_of, accel_mag: float) -> float:
        """The laser dot's distance from the edge (the edge scenario), nan otherwise;
        ``laser_of()`` gives the laser ray, read only while the scenario runs."""
        sc = self.active
        if not isinstance(sc, EdgeFollow):
            return float("nan")
        laser = laser_of()
        e = sc.update(t_s, None if laser is None else laser[1], accel_mag)
        return float("nan") if e is None else e

    def sticks(self, t_s: float, enabled: bool, operator: tuple) -> tuple:
        """The sticks the controller gets: the operator's, or the scripted move while enabled."""
        sc = self.active
        if not isinstance(sc, (VibrationTest, CalibrationScript)):
            return operator
        return sc.sticks(t_s) if enabled else NEUTRAL

    def tick(self, t_s: float, enabled: bool, accel_mag: float) -> None:
        """Once per control tick, after :meth:`sticks`."""
        sc = self.active
        if isinstance(sc, CalibrationScript):  # ends on its own clock (ENABLE released: neutral sticks)
            if sc.done(t_s):
                self.active = None
            return
        if not isinstance(sc, VibrationTest):
            return
        if not enabled:
            if not math.isnan(sc.t0):  # the deadman let go mid-run: the run is void
                self.note = f"vibration test aborted: ENABLE released {t_s - sc.t0:.1f} s into the run; start it again"
                self.active = None
            return
        if sc.update(t_s, accel_mag):
            self.vib_results.append((sc.shaper, sc.result))
            self.last_move_t0, self.last_stop_after_s = sc.t0, sc.move_s + 0.5
            self.active = None

    def text(self) -> str:
        sc = self.active
        if isinstance(sc, EdgeFollow):
            return sc.describe()
        if isinstance(sc, CalibrationScript):
            return f"calibrating ({', '.join(sc.planes)}): hold ENABLE; {sc.duration_s:.0f} s of moves and ring-downs"
        if isinstance(sc, VibrationTest):
            return (
                f"vibration test ({sc.shaper}): **hold ENABLE until the result shows** (about "
                f"{sc.move_s + sc.settle_s:.0f} s): full lift for {sc.move_s:.0f} s, then stop; releasing it aborts"
            )
        note = f"**{self.note}**  \n" if self.note else ""
        return note + "free operation  \n" + (results_table(self.vib_results) if self.vib_results else "")
