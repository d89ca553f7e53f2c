"""One attempt at an exercise: reset the twin to the start pose, inject the exercise's faults on
schedule, record every control tick, stop when the task is done or time is up, score it.

:class:`Attempt` only observes: feed it each :class:`~awp_console.runtime.Snapshot` of the
machine loop (``observe``, e.g. from a loop listener in the console, paced) and read
``finished`` / ``result``. :func:`run_batch` drives a :class:`MachineLoop` on a twin with a
scripted driver (:mod:`.autopilot`) tick by tick, as fast as the CPU allows (batch mode).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from awp_console.config.exercise import Exercise
from awp_console.control.controller import OperatorCommand
from awp_console.control.kinematics import Joints
from awp_console.training import criteria
from awp_console.training.exercise import AttemptResult, evaluate
from awp_console.training.trace import Trace, row

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine
    from awp_console.runtime import MachineLoop, Snapshot

CHECK_EVERY = 25  # ticks between completion checks


def utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


@dataclass(frozen=True, slots=True)
class Action:
    """What a driver does in one tick: the operator command, and whether it resets the e-stop."""

    command: OperatorCommand
    reset: bool = False


def start_joints(ex: Exercise) -> Joints:
    s = ex.start
    return Joints(math.radians(s.theta1_deg), math.radians(s.theta2_deg), s.l3_m, math.radians(s.theta5_deg))


class Attempt:
    """An attempt's bookkeeping; see the module docstring."""

    def __init__(
        self,
        exercise: Exercise,
        machine: AwpMachine,
        trainee: str,
        *,
        building=None,
        autopilot: bool = False,
        clock: Callable[[], str] = utc_now,
    ):
        if not trainee.strip():
            from awp_console.errors import InputError

            raise InputError("trainee: a name is needed (got an empty one)")
        self.exercise = exercise
        self.machine = machine
        self.trainee = trainee.strip()
        self.autopilot = autopilot
        self._clock = clock
        if building is None and exercise.task == "edge":
            from awp_console.training.scenarios import load_building

            building = load_building()
        self.building = building
        self._laser = None
        self._edge = None
        if exercise.task == "edge":
            from awp_console.training.scenarios import EdgeFollow, building_face, laser_ray

            face, base_m = building_face(building), machine.geometry.base_height_m
            self._laser = lambda j, tip, b=building: laser_ray(b, face, base_m, j, tip)
            self._edge = EdgeFollow(building)
        self.trace = Trace()
        self.loop: MachineLoop | None = None
        self.t0_s = 0.0
        self.time_s = 0.0
        self.finished = False
        self.ended_by = ""
        self.result: AttemptResult | None = None
        self.started_at = ""
        self._schedule: list = []  # (at_s, "inject"|"clear", FaultEvent)
        self.fault_log: list[dict] = []

    # -- set-up -----------------------------------------------------------------------------
    def start(self, loop: MachineLoop) -> None:
        """Reset ``loop``'s twin to the start pose (rested, faults cleared, e-stop reset) and the
        controller to the exercise's shaper; the attempt's clock starts now."""
        ex = self.exercise
        link = loop.link
        with loop.locked():
            reset_twin = getattr(link, "reset", None)  # the twin's; a real machine has none
            if not callable(reset_twin):
                from awp_console.errors import InputError

                raise InputError("an exercise needs the twin (its start pose resets the machine)")
            payload = ex.start.payload_kg if ex.start.payload_kg is not None else self.machine.rated_payload_kg
            reset_twin(start_joints(ex), payload)
            ctl = loop.controller
            ctl.reset()
            ctl.set_shaper(ex.shaper)
            ctl.set_payload(payload)
        loop.set_command(OperatorCommand(mode=ex.mode))
        self.loop = loop
        self.t0_s = link.time_s
        self.started_at = self._clock()
        self._schedule = sorted(
            [(f.at_s, 0, f) for f in ex.faults]
            + [(f.at_s + f.clear_after_s, 1, f) for f in ex.faults if f.clear_after_s is not None],
            key=lambda e: (e[0], e[1]),
        )

    @property
    def injected(self) -> bool:
        """An exercise fault is active now."""
        return any(e.get("cleared_s") is None for e in self.fault_log)

    def _faults_due(self, t: float) -> None:
        while self._schedule and self._schedule[0][0] <= t + 1e-9:
            _, kind, f = self._schedule.pop(0)
            assert self.loop is not None  # start() sets the loop and the schedule together
            if kind == 0:
                self.loop.inject_fault(f.fault, **f.params)
                self.fault_log.append(
                    {"fault": f.fault, "params": dict(f.params), "at_s": round(t, 3), "cleared_s": None}
                )
            else:
                self.loop.clear_faults(f.fault)
                for e in self.fault_log:
                    if e["fault"] == f.fault and e["cleared_s"] is None:
                        e["cleared_s"] = round(t, 3)

    # -- each tick --------------------------------------------------------------------------
    def observe(self, snap: Snapshot, *, reset: bool = False) -> None:
        """Record one tick's snapshot (``reset``: the operator reset the e-stop this tick)."""
        if self.finished:
            return
        t = snap.t_s - self.t0_s
        self.time_s = t
        dot = None
        if self._laser is not None and self._edge is not None and snap.status is not None:
            import numpy as np

            from awp_console.training.trace import tip_of

            ray = self._laser(snap.status.joints, np.asarray(tip_of(snap)))
            dot = None if ray is None else ray[1]
            self._edge.update(t, dot, 0.0)
        self.trace.append(row(snap, t, reset=reset, injected=self.injected, dot=dot))
        self._faults_due(t + self.loop.dt_s if self.loop is not None else t)
        n = len(self.trace)
        if n % CHECK_EVERY == 0 and self._complete():
            self.finish("done")
        elif t >= self.exercise.time_limit_s:
            self.finish("time limit")

    def _complete(self) -> bool:
        if self._edge is not None:
            return self._edge.state == "done"
        return criteria.complete(self.exercise, self.trace, self.building)

    def finish(self, ended_by: str = "trainee") -> AttemptResult:
        """End the attempt now and score it (once; later calls return the same result)."""
        if self.result is not None:
            return self.result
        self.finished = True
        self.ended_by = ended_by
        if self.loop is not None and self.fault_log:
            self.loop.clear_faults()
        ex = self.exercise
        m = criteria.metrics(ex, self.trace, self.building)
        results, passed, score = evaluate(ex, m)
        self.result = AttemptResult(
            ex,
            self.trainee,
            self.started_at,
            self._clock(),
            round(self.time_s, 3),
            m,
            results,
            passed,
            score,
            self.trace,
            ended_by,
            self.autopilot,
            self.fault_log,
        )
        return self.result


Driver = Callable[[float, object, Attempt], "Action | None"]


def run_batch(
    ex: Exercise, machine, driver: Driver, trainee: str, *, seed: int | None = None, loop=None
) -> AttemptResult:
    """Run ``driver`` on a fresh twin (or ``loop``) tick by tick, as fast as possible."""
    if loop is None:
        from awp_console.link.twin import TwinLink
        from awp_console.runtime import MachineLoop

        loop = MachineLoop(machine, TwinLink(machine, seed=seed))
    att = Attempt(ex, machine, trainee, autopilot=True)
    att.start(loop)
    snap = None
    while not att.finished:
        act = driver(att.time_s, snap, att)
        if act is None:
            return att.finish("driver")
        if act.reset:
            with loop.locked():
                loop.controller.reset_estop()
        loop.set_command(act.command)
        snap = loop.step()
        att.observe(snap, reset=act.reset)
    assert att.result is not None
    return att.result
