"""The control loop: link + controller at the controller's rate, batch or paced to real time.

Each tick: pull the operator command from the command source, read the sensors, run the
controller, send its demands, report the active faults (``link.report_faults``, DM1 on CAN),
advance the link, call the listeners.

The command path (docs/interfaces.md, "Control loop"):

- ``MachineLoop(machine, link, controller=None, *, source=None, clock=time.monotonic)``.
- The loop **pulls** the command every tick from its source, a callable returning a
  :class:`StampedCommand` (or a bare :class:`OperatorCommand`, which counts as made just now, or
  None: no operator, neutral). ``set_source(fn)`` replaces it; ``set_source(None)`` goes back to
  the default source, the ``set_command`` slot.
- ``set_command(cmd)`` (scripts, tests) stores ``stamp(cmd)``; ``stamp(cmd)`` stamps a command
  with both the loop's clock (``clock()``, monotonic) and link time, at arrival.
- A command's age counts on the loop's clock while paced (:meth:`start`) and in link time in
  batch (:meth:`step`, :meth:`run`), so batch runs stay independent of the CPU's speed.
  ``run(seconds, command)`` holds ``command`` for those seconds (re-stamped every tick);
  ``run(seconds)`` lets the current command age. The controller treats a command older than
  ``safety.deadman_timeout_s`` as neutral (reason "command stale").
- An exception in the source (or in checking its result) makes this tick's command neutral at
  once, is logged with its traceback (logger ``awp_console.runtime``, once per onset) and stops
  motion until a neutral command re-arms it; the snapshot's ``faults`` show it.

Only the pacer (and a paced command's age) reads the clock; :meth:`step` and :meth:`run` use
link time, so scripts and tests run as fast as the CPU allows. In the paced loop a tick that
starts later than ``safety.loop_overrun_s`` is an overrun: it is counted (``overruns``), motion
stops (reason "loop overrun X s", the stop ramp runs on for the time lost: after a gap of a whole
``stop_ramp_s`` the first tick sends zero flow), the pacer resyncs instead of running catch-up
ticks, and motion resumes only after a neutral command.

Group mode (many loops, one thread: the classroom): :class:`LoopGroup` paces every member loop
from one thread. ``group.add(loop)`` puts a loop in the group; its :meth:`start` then joins the
group's pacer and :meth:`stop` leaves it (the API stays the same). Each control period the pacer
ticks every member in turn, each with its own safety behaviour: its command ages on the clock and
expires, a group tick that starts late is an overrun for every member (a member whose own tick
starts late, behind the others, overruns alone), and an exception escaping one member's tick
stops that member only (neutral valves at once, the fault shown in its snapshot, motion held
until a neutral command) while the others keep their pace.

Faults never leave a valve commanding flow: an exception in the controller or the link is
recorded in the snapshot's ``faults``, logged with its traceback, and the loop sends neutral
demands (if it may send).
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
import weakref
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

from awp_console import collector, realtime
from awp_console.control.controller import (
    FMI_STALE,
    NEUTRAL_COMMAND,
    SPN_COMMAND,
    SPN_LOOP,
    Controller,
    ControllerStatus,
    OperatorCommand,
)
from awp_console.errors import AwpError
from awp_console.link.base import MachineLink
from awp_console.signals import NEUTRAL, Fault, SensorFrame, ValveDemands

#: loops running paced in their own thread (a test session stops what a test module left running)
PACED: weakref.WeakSet[MachineLoop] = weakref.WeakSet()
log = logging.getLogger("awp_console.runtime")

FMI_ERRATIC = 2  # the command source failed
FMI_SOFTWARE = 12  # an exception in the controller, the link or a listener


class StampedCommand(NamedTuple):
    """An operator command and its arrival time on both clocks."""

    command: OperatorCommand
    mono_s: float  # the loop's clock (time.monotonic unless injected)
    link_s: float  # link time


CommandSource = Callable[[], StampedCommand | OperatorCommand | None]


@dataclass(frozen=True, slots=True)
class Snapshot:
    """One tick's outcome, for the console and experiments."""

    t_s: float
    frame: SensorFrame | None
    status: ControllerStatus | None
    demands: ValveDemands
    command: OperatorCommand
    truth: Any = None  # the twin's ground truth, or None on a real machine
    faults: tuple[str, ...] = ()  # the loop's faults this tick (exceptions, failed source, held stop)
    fault_codes: tuple[Fault, ...] = ()  # every active fault as SPN/FMI (what report_faults got)
    command_age_s: float = 0.0  # age of the command used, on the loop's clock
    overruns: int = 0  # paced ticks that started too late, since the loop was made
    late_s: float = 0.0  # how late this tick started behind its deadline (paced; 0 in batch)


_new = tuple.__new__  # a named tuple from a tuple of every field, without its Python-level __new__
_SNAPSHOT_SLOTS = tuple(getattr(Snapshot, f).__set__ for f in Snapshot.__dataclass_fields__)
_object_new = object.__new__


def _snapshot(
    t_s: float,
    frame: SensorFrame | None,
    status: ControllerStatus | None,
    demands: ValveDemands,
    command: OperatorCommand,
    truth: Any,
    faults: tuple[str, ...],
    fault_codes: tuple[Fault, ...],
    command_age_s: float,
    overruns: int,
    late_s: float,
) -> Snapshot:
    """``Snapshot(...)`` of every field, in order, without the frozen dataclass's per-field
    ``object.__setattr__`` (the loop makes one every tick: about half the cost)."""
    s = _object_new(Snapshot)
    s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10 = _SNAPSHOT_SLOTS
    s0(s, t_s)
    s1(s, frame)
    s2(s, status)
    s3(s, demands)
    s4(s, command)
    s5(s, truth)
    s6(s, faults)
    s7(s, fault_codes)
    s8(s, command_age_s)
    s9(s, overruns)
    s10(s, late_s)
    return s


class MachineLoop:
    def __init__(
        self,
        machine: Any,
        link: MachineLink,
        controller: Controller | None = None,
        *,
        source: CommandSource | None = None,
        clock: Callable[[], float] = time.monotonic,
        truth: bool = True,
    ):
        """``truth``: each snapshot carries the twin's ground truth (``link.truth()``; None on a
        real machine); False leaves it None, for a batch that reads the twin itself."""
        self.machine = machine
        self.link = link
        self.controller = controller or Controller(machine)
        mon = getattr(self.controller, "plausibility", None)
        if mon is not None:  # a monitor's demands reach no valve: check measured flows only
            mon.demands_applied = not link.read_only
        self.dt_s = self.controller.dt_s
        self.clock = clock
        self.overrun_limit_s = machine.controller.safety.loop_overrun_s
        self._slot = StampedCommand(NEUTRAL_COMMAND, clock(), link.time_s)
        self._source: CommandSource = source or self._slot_source
        self._command = NEUTRAL_COMMAND  # the command of the latest tick
        self._listeners: list[Callable[[Snapshot], None]] = []
        self._lock = threading.Lock()  # serializes ticks with settings changes from the console
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._paced_now = False  # command ages on the clock (paced) or in link time (batch)
        self._late_s = 0.0  # lateness of the tick about to run (set by the pacer on an overrun)
        self._start_late_s = 0.0  # how late the tick about to run starts (set by the pacer)
        self._logged: set[str] = set()  # fault texts logged and still active
        self._listener_faults: list[str] = []  # listener exceptions, shown with the next tick
        self._ctl_faults: tuple[str, ...] = ()  # the controller's latched faults, last tick
        self.latest: Snapshot | None = None
        self.loop_faults: list[str] = []
        self.overruns = 0
        self._holds_heap = False  # this loop holds the heap frozen (collector.hold) while paced
        self._policy = realtime.NORMAL  # the scheduling policy of its own pacer thread (realtime.py)
        self.max_late_s = 0.0  # the latest start of a paced tick seen, s
        truth_of = getattr(link, "truth", None)  # the twin's ground truth (a real machine has none)
        self._truth: Callable[[], Any] | None = truth_of if truth and callable(truth_of) else None
        self._group: LoopGroup | None = None  # set by LoopGroup.add: paced by the group's thread
        self._in_group = False  # joined the group's pacer (started)
        self._last_start_s: float | None = None  # the group pacer's start of this loop's last tick
        self._tick_stop: Fault | None = None  # a tick that raised: the next tick holds a stop

    # -- inputs -----------------------------------------------------------------------------
    def stamp(self, cmd: OperatorCommand) -> StampedCommand:
        """``cmd`` stamped as arriving now (loop clock and link time)."""
        return _new(StampedCommand, (cmd, self.clock(), self.link.time_s))

    def set_command(self, cmd: OperatorCommand) -> None:
        """Store ``cmd`` (stamped now) in the slot the default source returns."""
        self._slot = self.stamp(cmd)  # atomic reference swap

    def set_source(self, source: CommandSource | None) -> None:
        """Pull the command from ``source()`` every tick (None: the ``set_command`` slot)."""
        self._source = source or self._slot_source

    def _slot_source(self) -> StampedCommand:
        return self._slot

    @property
    def command(self) -> OperatorCommand:
        """The command the latest tick used."""
        return self._command

    def add_listener(self, fn: Callable[[Snapshot], None]) -> None:
        """Call ``fn(snapshot)`` after every tick (keep it cheap: it runs in the loop thread)."""
        self._listeners.append(fn)

    def locked(self) -> threading.Lock:
        """Hold this to change controller or plant settings between ticks."""
        return self._lock

    # -- injected faults (training) -------------------------------------------------------------
    def inject_fault(self, name: str, **params: float) -> None:
        """Break something between ticks (the twin's plant or sensors, or the CAN link's frames:
        sim/faults.py lists them); the machine reacts through its own checks."""
        with self._lock:
            self.link.inject_fault(name, **params)

    def clear_faults(self, name: str | None = None) -> None:
        """End injected fault ``name`` (None: every one)."""
        with self._lock:
            self.link.clear_faults(name)

    @property
    def injected_faults(self) -> tuple[str, ...]:
        return self.link.injected_faults

    # -- the tick ---------------------------------------------------------------------------
    def step(self) -> Snapshot:
        lock = self._lock
        lock.acquire()  # (not ``with``: on this VM a with-block costs a lock twice its 0.3 us)
        try:
            snap = self._tick()
        finally:
            lock.release()
        self.latest = snap
        for fn in self._listeners:
            try:
                fn(snap)
            except Exception as e:  # a listener (plot, recorder) must never stop the loop
                text = "listener: " + self._describe(e)
                self._log_once(text, "listener failed")
                self._listener_faults.append(text)
        return snap

    def _pull(self, t: float) -> tuple[OperatorCommand, float]:
        sc = self._source()
        if sc is None:
            return NEUTRAL_COMMAND, 0.0
        if isinstance(sc, OperatorCommand):
            return sc, 0.0
        cmd = sc.command
        if not isinstance(cmd, OperatorCommand):
            raise TypeError(f"command source returned {type(cmd).__name__}, not an OperatorCommand")
        age = (self.clock() - sc.mono_s) if self._paced_now else (t - sc.link_s)
        return cmd, age

    def _tick(self) -> Snapshot:
        link, ctl = self.link, self.controller
        faults: list[str] = self._listener_faults
        codes: list[Fault]
        if faults:
            self._listener_faults = []
            codes = [Fault(SPN_LOOP, FMI_SOFTWARE, f) for f in faults]
        else:  # (a fresh list: the listeners' list stays theirs)
            faults, codes = [], []
        frame = None
        demands = NEUTRAL
        status = None
        stop = None
        t = link.time_s
        try:
            cmd, age = self._pull(t)
        except Exception as e:  # noqa: BLE001 - a failed input: neutral at once, shown, logged
            text = "command source failed: " + self._describe(e)
            self._log_once(text, "command source failed")
            cmd, age = NEUTRAL_COMMAND, 0.0
            stop = Fault(SPN_COMMAND, FMI_ERRATIC, text)
        if self._tick_stop is not None:  # the previous tick raised: hold motion until neutral
            stop, self._tick_stop = self._tick_stop, None
        late = self._late_s
        if late:
            stop = Fault(SPN_LOOP, FMI_STALE, f"loop overrun {late:.2f} s")
            ctl.brake(late)  # the stop ramp ran on while the loop was away
        self._command = cmd
        try:
            frame = link.read_sensors(timeout_s=0.0)
            demands = ctl.step(t, frame, cmd, age, stop)
            status = ctl.status
        except Exception as e:  # noqa: BLE001 - any failure: neutral valves, report, carry on
            text = self._describe(e)
            self._log_once(text, "control tick failed")
            faults.append(text)
            codes.append(Fault(SPN_LOOP, FMI_SOFTWARE, text))
            demands = ValveDemands(t_s=t)
        if not link.read_only:
            try:
                link.send_demands(demands)
            except Exception as e:  # noqa: BLE001
                text = self._describe(e)
                self._log_once(text, "sending the demands failed")
                faults.append(text)
                codes.append(Fault(SPN_LOOP, FMI_SOFTWARE, text))
        if status is not None and status.faults != self._ctl_faults:
            for f in status.faults:
                if f not in self._ctl_faults:
                    log.warning("controller fault at t=%.3f s: %s (reason: %s)", t, f, status.reason)
            self._ctl_faults = status.faults
        hold = ctl.hold if status is not None else stop
        if hold is not None:
            faults.append(hold.text)
        if status is not None:
            active = tuple(codes) + status.faults_active if codes else status.faults_active
        else:
            active = tuple(codes) + ((stop,) if stop is not None else ())
        try:
            link.report_faults(active)
        except Exception as e:  # noqa: BLE001
            text = self._describe(e)
            self._log_once(text, "reporting the faults failed")
            faults.append(text)
        try:
            link.advance(self.dt_s)
        except Exception as e:  # noqa: BLE001
            text = self._describe(e)
            self._log_once(text, "advancing the link failed")
            faults.append(text)
        for f in faults:
            self._record_fault(f)
        if not faults and self._logged:
            self._logged.clear()  # all clear: a fault that comes back is logged again
        truth = self._truth() if self._truth is not None else None
        started = self._start_late_s
        return _snapshot(t, frame, status, demands, cmd, truth, tuple(faults), active, age, self.overruns, started)

    @staticmethod
    def _describe(e: BaseException) -> str:
        return str(e) if isinstance(e, AwpError) else f"{type(e).__name__}: {e}"

    def _log_once(self, text: str, what: str) -> None:
        """Log the exception being handled with its full traceback, once while it persists."""
        if text not in self._logged:
            self._logged.add(text)
            log.error("%s: %s\n%s", what, text, traceback.format_exc().rstrip())

    def _record_fault(self, text: str) -> None:
        if not self.loop_faults or self.loop_faults[-1] != text:
            self.loop_faults.append(text)
            del self.loop_faults[:-50]

    def run(self, seconds: float, command: OperatorCommand | None = None) -> list[Snapshot]:
        """Batch: ``seconds`` of link time as fast as possible; returns every snapshot.
        With ``command``: hold it for those seconds (set again, freshly stamped, every tick)."""
        return list(self._ticks(seconds, command))

    def run_for(self, seconds: float, command: OperatorCommand | None = None) -> Snapshot | None:
        """:meth:`run` keeping none of the snapshots but the last (None: no tick): for a batch
        that reads them through its listeners. Every tick's snapshot kept alive costs a tick
        about 12 % more (a frame, a status and a truth each, never freed while the run lasts)."""
        last = deque(self._ticks(seconds, command), maxlen=1)
        return last[0] if last else None

    def _ticks(self, seconds: float, command: OperatorCommand | None) -> Iterator[Snapshot]:
        """The batch's ticks, each one's snapshot as it is made (``command`` set before each)."""
        for _ in range(int(round(seconds / self.dt_s))):
            if command is not None:
                self.set_command(command)
            yield self.step()

    # -- real-time pacing -------------------------------------------------------------------
    def start(self) -> None:
        """Run the loop paced to real time: in a background thread, or in its group's pacer."""
        if self.running:
            return
        priority = realtime.wanted_priority()  # a bad AWP_RT_PRIORITY: one line, nothing started
        self._stop.clear()
        self._paced_now = True
        if not self._holds_heap:  # the collector's full passes would stall the pacer (collector.py)
            collector.hold()
            self._holds_heap = True
        if self._group is not None:
            self._last_start_s = None
            self._group._attach(self, priority)
            self._in_group = True
            return
        self._thread = threading.Thread(target=self._paced, args=(priority,), name="machine-loop", daemon=True)
        self._thread.start()
        PACED.add(self)

    def stop(self) -> None:
        self._stop.set()
        if self._in_group and self._group is not None:
            self._group._detach(self)  # returns after the group's tick in progress
            self._in_group = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._paced_now = False
        self._send_neutral()  # leave the valves neutral
        if self._holds_heap:
            self._holds_heap = False
            collector.release()

    def _send_neutral(self) -> None:
        if not self.link.read_only:
            try:
                self.link.send_demands(ValveDemands(t_s=self.link.time_s))
            except Exception:  # noqa: BLE001 - best effort (shutdown, a failed tick)
                pass

    @property
    def pacer_policy(self) -> str:
        """The scheduling policy of the thread that paces this loop (its own or its group's):
        "fifo" (real-time, :mod:`awp_console.realtime`) or "normal"."""
        if self._in_group and self._group is not None:
            return self._group.policy
        return self._policy

    @property
    def running(self) -> bool:
        return self._thread is not None or self._in_group

    def _paced_tick(self, late: float, overrun: bool) -> None:
        """One paced tick, ``late`` s behind its deadline (``overrun``: count it, stop motion)."""
        if late > self.max_late_s:
            self.max_late_s = late
        self._start_late_s = late
        if overrun:
            self.overruns += 1
            self._late_s = late
        try:
            self.step()
        except Exception as e:  # noqa: BLE001 - the pacer must not die; this loop stops motion
            self._tick_failed(e)
        self._late_s = self._start_late_s = 0.0

    def _tick_failed(self, e: Exception) -> None:
        """A tick raised past its own guards: neutral valves now, the fault shown, motion held
        (the next tick's stop) until a neutral command."""
        text = "loop tick failed: " + self._describe(e)
        self._log_once(text, "loop tick failed")
        self._record_fault(text)
        self._send_neutral()
        self._tick_stop = Fault(SPN_LOOP, FMI_SOFTWARE, text)
        last = self.latest
        if last is not None and text not in last.faults:
            self.latest = replace(last, demands=ValveDemands(t_s=last.t_s), faults=last.faults + (text,))

    def _paced(self, priority: int = 0) -> None:
        self._policy = realtime.promote(priority)
        clock, dt, limit = self.clock, self.dt_s, self.overrun_limit_s
        next_t = clock()
        while not self._stop.is_set():
            now = clock()
            late = now - next_t
            overrun = late > limit  # a stall, an overload, a stopped process: stop motion, resync
            if overrun:
                next_t = now
            self._paced_tick(late, overrun)
            next_t += dt
            delay = realtime.pause_s(next_t - clock(), dt, self._policy)
            if delay > 0:
                self._stop.wait(delay)


class LoopGroup:
    """One pacer thread for many machine loops of the same control period (module docstring,
    "Group mode"). ``add`` a loop, then its ``start``/``stop`` join and leave this pacer."""

    def __init__(self, *, clock: Callable[[], float] = time.monotonic, name: str = "machine-loops"):
        self.clock = clock
        self.name = name
        self.dt_s: float | None = None
        self._members: tuple[MachineLoop, ...] = ()
        self._tick_lock = threading.RLock()  # held for a whole group tick; membership changes wait
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.overruns = 0  # group ticks in which a member overran (started too late)
        self.max_late_s = 0.0
        self.ticks = 0
        self.busy_s = 0.0  # time spent ticking members, s (for the benchmark's busy share)
        self.cpu_s = 0.0  # the pacer thread's CPU time spent ticking members, s
        self.member_ticks = 0  # member loop ticks run
        self._peak_late_s = 0.0  # the latest member tick start since take_peak_late()
        #: set after every group tick (the display works in the pacer's slack: wait_tick)
        self.ticked = threading.Event()
        self.next_tick_s = 0.0  # when the next group tick is due, on ``clock``
        self.priority = 0  # the real-time priority its pacer thread asks for (the first member's)
        self.policy = realtime.NORMAL  # the scheduling policy its pacer thread got (realtime.py)

    @property
    def members(self) -> tuple[MachineLoop, ...]:
        return self._members

    def add(self, loop: MachineLoop) -> MachineLoop:
        """Pace ``loop`` here from its next :meth:`MachineLoop.start` on."""
        if loop.running:
            raise RuntimeError("LoopGroup.add: the loop runs already; add it before start()")
        if self.dt_s is None:
            self.dt_s = loop.dt_s
        elif abs(loop.dt_s - self.dt_s) > 1e-12:
            raise ValueError(f"LoopGroup.add: control period {loop.dt_s} s differs from the group's {self.dt_s} s")
        loop._group = self
        return loop

    def _attach(self, loop: MachineLoop, priority: int = 0) -> None:
        with self._tick_lock:
            if loop not in self._members:
                self._members = self._members + (loop,)
            if self._thread is None:
                self.priority = priority
                self._stop.clear()
                self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
                self._thread.start()
        self._wake.set()

    def _detach(self, loop: MachineLoop) -> None:
        with self._tick_lock:
            self._members = tuple(m for m in self._members if m is not loop)

    def wait_tick(self, timeout_s: float) -> bool:
        """Wait until the pacer ends its next group tick (or ``timeout_s``); True if it did.
        Another thread (the classroom display) then has until ``next_tick_s`` without
        taking the interpreter from the pacer."""
        ok = self.ticked.wait(timeout_s)
        self.ticked.clear()
        return ok

    def slack_s(self) -> float:
        """Time until the next group tick is due, s (<= 0: due or running)."""
        return self.next_tick_s - self.clock()

    def take_peak_late(self) -> float:
        """How late the latest member tick started since the last call, s (the display's load signal)."""
        peak, self._peak_late_s = self._peak_late_s, 0.0
        return peak

    def close(self) -> None:
        """Stop the pacer thread (the members' ``stop`` leaves each one's valves neutral)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None

    def _run(self) -> None:
        self.policy = realtime.promote(self.priority)
        clock, dt = self.clock, self.dt_s
        assert dt is not None, "a group paces only after its first member joined"
        next_t = clock()
        while not self._stop.is_set():
            if not self._members:
                self._wake.clear()
                if not self._members:
                    self._wake.wait()
                next_t = clock()
                continue
            t0, c0 = clock(), time.thread_time()
            with self._tick_lock:
                members = self._members
                if not members:  # the last one left meanwhile
                    continue
                late = t0 - next_t
                if late > self.max_late_s:
                    self.max_late_s = late
                limit = min(lp.overrun_limit_s for lp in members)
                group_overrun = late > limit
                if group_overrun:
                    next_t = t0
                overran = group_overrun
                for lp in members:
                    if lp._stop.is_set():  # stopped during this tick (from a listener)
                        continue
                    now = clock()
                    own = now - next_t  # behind its deadline (and the members ticked before it)
                    if lp._last_start_s is not None:  # or its own gap since its last tick
                        own = max(own, now - lp._last_start_s - dt)
                    lp._last_start_s = now
                    if own > self._peak_late_s:
                        self._peak_late_s = own
                    over = group_overrun or own > lp.overrun_limit_s
                    overran |= over
                    lp._paced_tick(own, over)
                if overran:
                    self.overruns += 1
            t1 = clock()
            self.busy_s += t1 - t0
            self.cpu_s += time.thread_time() - c0
            self.ticks += 1
            self.member_ticks += len(members)
            if t1 - next_t > limit:
                next_t = t1  # resync: no burst of catch-up ticks (each member's gap counts)
            next_t += dt
            self.next_tick_s = next_t
            self.ticked.set()
            delay = realtime.pause_s(next_t - clock(), dt, self.policy)
            if delay > 0:
                self._stop.wait(delay)
