"""The scenarios on the AWP page: which one runs, what it says, and the vibration test's
scripted sticks. Pure glue between :mod:`scenarios` and the console (no viser here)."""

from __future__ import annotations

from awp_console.console.scenarios import EdgeFollow, VibrationTest, results_table
from awp_console.control.mode_tracker import CalibrationScript

NEUTRAL = (0.0, 0.0, 0.0, 0.0)


class ScenarioRun:
    def __init__(self, building):
        self.building = building
        self.active: EdgeFollow | VibrationTest | CalibrationScript | None = None
        self.vib_results: list[tuple[str, dict[str, float]]] = []

    def start(self, kind: str, shaper: str) -> str | None:
        """Start ``kind`` ("edge", "vibration", "calibrate", anything else: free); returns the mode
        it needs."""
        if kind == "edge":
            self.active = EdgeFollow(self.building)
            return "cartesian"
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

    def edge_error(self, t_s: float, laser, accel_mag: float) -> float:
        sc = self.active
        if not isinstance(sc, EdgeFollow):
            return float("nan")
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
        if isinstance(sc, VibrationTest) and enabled and sc.update(t_s, accel_mag):
            self.vib_results.append((sc.shaper, sc.result))
            self.active = None
        elif isinstance(sc, CalibrationScript) and sc.done(t_s):
            self.active = None

    def text(self) -> str:
        sc = self.active
        if isinstance(sc, EdgeFollow):
            return sc.describe()
        if isinstance(sc, CalibrationScript):
            return f"calibrating ({', '.join(sc.planes)}): hold ENABLE; {sc.duration_s:.0f} s of moves and ring-downs"
        if isinstance(sc, VibrationTest):
            return f"vibration test ({sc.shaper}): hold ENABLE; full lift for {sc.move_s:.0f} s, then stop"
        return "free operation  \n" + (results_table(self.vib_results) if self.vib_results else "")
