"""The control loop: link + controller at the controller's rate, batch or paced to real time.

Only :meth:`MachineLoop.start` (the pacer thread) reads the wall clock; :meth:`step` and
:meth:`run` use link time, so scripts and tests run as fast as the CPU allows.

Faults never leave a valve commanding flow: an exception in the controller or the link is
recorded in the snapshot's ``faults`` and the loop sends neutral demands (if it may send).
"""

from __future__ import annotations

import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable

from awp_console.control.controller import NEUTRAL_COMMAND, Controller, ControllerStatus, OperatorCommand
from awp_console.errors import AwpError
from awp_console.link.base import MachineLink
from awp_console.link.signals import NEUTRAL, SensorFrame, ValveDemands


@dataclass(frozen=True, slots=True)
class Snapshot:
    """One tick's outcome, for the console and experiments."""

    t_s: float
    frame: SensorFrame | None
    status: ControllerStatus | None
    demands: ValveDemands
    command: OperatorCommand
    truth: Any = None  # the twin's ground truth, or None on a real machine
    faults: tuple[str, ...] = ()


class MachineLoop:
    def __init__(self, machine: Any, link: MachineLink, controller: Controller | None = None):
        self.machine = machine
        self.link = link
        self.controller = controller or Controller(machine)
        self.dt_s = self.controller.dt_s
        self._command = NEUTRAL_COMMAND
        self._listeners: list[Callable[[Snapshot], None]] = []
        self._lock = threading.Lock()  # serializes ticks with settings changes from the console
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.latest: Snapshot | None = None
        self.loop_faults: list[str] = []
        self.overruns = 0
        self._has_truth = callable(getattr(link, "truth", None))

    # -- inputs -----------------------------------------------------------------------------
    def set_command(self, cmd: OperatorCommand) -> None:
        self._command = cmd  # atomic reference swap

    @property
    def command(self) -> OperatorCommand:
        return self._command

    def add_listener(self, fn: Callable[[Snapshot], None]) -> None:
        """Call ``fn(snapshot)`` after every tick (keep it cheap: it runs in the loop thread)."""
        self._listeners.append(fn)

    def locked(self) -> threading.Lock:
        """Hold this to change controller or plant settings between ticks."""
        return self._lock

    # -- the tick ---------------------------------------------------------------------------
    def step(self) -> Snapshot:
        with self._lock:
            snap = self._tick()
        self.latest = snap
        for fn in self._listeners:
            try:
                fn(snap)
            except Exception:  # a listener (plot, recorder) must never stop the loop
                self._record_fault("listener: " + traceback.format_exc(limit=1).strip().splitlines()[-1])
        return snap

    def _tick(self) -> Snapshot:
        link, cmd = self.link, self._command
        faults: list[str] = []
        frame = None
        demands = NEUTRAL
        status = None
        t = link.time_s
        try:
            frame = link.read_sensors(timeout_s=0.0)
            demands = self.controller.step(t, frame, cmd)
            status = self.controller.status
        except Exception as e:  # noqa: BLE001 - any failure: neutral valves, report, carry on
            faults.append(self._describe(e))
            demands = ValveDemands(t_s=t)
        if not link.read_only:
            try:
                link.send_demands(demands)
            except Exception as e:  # noqa: BLE001
                faults.append(self._describe(e))
        try:
            link.advance(self.dt_s)
        except Exception as e:  # noqa: BLE001
            faults.append(self._describe(e))
        for f in faults:
            self._record_fault(f)
        truth = link.truth() if self._has_truth else None
        return Snapshot(t, frame, status, demands, cmd, truth, tuple(faults))

    @staticmethod
    def _describe(e: BaseException) -> str:
        return str(e) if isinstance(e, AwpError) else f"{type(e).__name__}: {e}"

    def _record_fault(self, text: str) -> None:
        if not self.loop_faults or self.loop_faults[-1] != text:
            self.loop_faults.append(text)
            del self.loop_faults[:-50]

    def run(self, seconds: float, command: OperatorCommand | None = None) -> list[Snapshot]:
        """Batch: ``seconds`` of link time as fast as possible; returns every snapshot."""
        if command is not None:
            self.set_command(command)
        n = int(round(seconds / self.dt_s))
        return [self.step() for _ in range(n)]

    # -- real-time pacing -------------------------------------------------------------------
    def start(self) -> None:
        """Run the loop in a background thread paced to real time."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._paced, name="machine-loop", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        # leave the valves neutral
        if not self.link.read_only:
            try:
                self.link.send_demands(ValveDemands(t_s=self.link.time_s))
            except Exception:  # noqa: BLE001 - best effort on shutdown
                pass

    @property
    def running(self) -> bool:
        return self._thread is not None

    def _paced(self) -> None:
        next_t = time.perf_counter()
        while not self._stop.is_set():
            self.step()
            next_t += self.dt_s
            delay = next_t - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
            elif delay < -0.25:  # fell far behind (debugger, overload): resync, count it
                self.overruns += 1
                next_t = time.perf_counter()
