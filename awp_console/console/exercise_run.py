"""The glue between an exercise :class:`~awp_console.training.attempt.Attempt`, the console's paced
:class:`~awp_console.runtime.MachineLoop` and the trainee records (no viser here).

- :meth:`ExerciseRun.sign_in` checks a trainee's name (one line on bad input).
- :meth:`ExerciseRun.start` resets the twin to the exercise's start pose (between ticks, inside
  ``Attempt.start``) and observes every tick through :meth:`on_tick` (a loop listener). The
  trainee drives through the console as usual; a scripted driver (``driver_factory``, e.g.
  :func:`awp_console.training.autopilot.autopilot`, for demos and tests) may drive instead:
  its command is set on the loop after each tick and :meth:`command` returns it to the console,
  except that the console's E-STOP always wins.
- A finished attempt is stored in the records file (SQLite) by a short worker thread (the
  loop thread never waits on the disk); ``record_id`` or ``save_error`` says how it went.
- :meth:`start_replay` plays a stored attempt's trace back at real time: :meth:`replay_row`
  gives the trace row for the display; :meth:`command` is neutral while it replays, so the
  machine does not move.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from awp_console.control.controller import OperatorCommand
from awp_console.errors import InputError
from awp_console.training.trace import COLUMNS, INDEX, Trace

NAME_MAX_CHARS = 40
#: rows converted to numpy per call: ``np.array`` of nested lists holds the GIL throughout
#: (15-30 ms per 1000 rows on a busy 2-core box), and the machine loop must never wait for it
#: anywhere near its overrun limit (0.1 s)
CHUNK_ROWS = 500


def rows_to_array(rows: list, chunk: int = CHUNK_ROWS) -> np.ndarray:
    """``rows`` (lists of floats) as one array, converted a chunk at a time (other threads run
    between chunks)."""
    parts = [np.array(rows[i : i + chunk], dtype=float).reshape(-1, len(COLUMNS)) for i in range(0, len(rows), chunk)]
    return np.concatenate(parts) if parts else np.zeros((0, len(COLUMNS)))


class ArrayTrace(Trace):
    """A trace over a ready numpy array (no per-row lists)."""

    def __init__(self, array: np.ndarray):
        super().__init__()
        self._array = array

    def __len__(self) -> int:
        return len(self._array)

    @property
    def array(self) -> np.ndarray:
        return self._array


def check_trainee_name(text) -> str:
    """The trainee's name, stripped; InputError (one line) when empty, too long or unprintable."""
    if not isinstance(text, str):
        raise InputError(f"trainee name: expected text, got {type(text).__name__}")
    name = text.strip()
    if not name:
        raise InputError("trainee name: empty; type your name, then press sign in")
    if len(name) > NAME_MAX_CHARS:
        raise InputError(f"trainee name: {len(name)} characters, at most {NAME_MAX_CHARS}")
    bad = next((ch for ch in name if not ch.isprintable() or ch in "<>&"), None)
    if bad is not None:
        raise InputError(f"trainee name: character {bad!r} not allowed (printable characters without <>&)")
    return name


@dataclass
class Replay:
    """A stored trace played back from ``started_s`` (monotonic clock)."""

    trace: Trace
    attempt_id: int
    started_s: float

    @property
    def duration_s(self) -> float:
        t = self.trace.col("t_s")
        return float(t[-1]) if len(t) else 0.0

    def index_at(self, t_s: float) -> int:
        t = self.trace.col("t_s")
        return max(0, min(len(t) - 1, int(np.searchsorted(t, t_s, side="right")) - 1))


@dataclass(frozen=True)
class LiveCriterion:
    """One criterion as the page shows it during an attempt."""

    label: str
    measured: float  # NaN: not measured yet
    op: str
    threshold: float
    unit: str
    passed: bool


class ExerciseRun:
    """One station's exercises: see the module docstring. Thread use: :meth:`on_tick` in the loop
    thread; the rest from viser's event loop or the display thread."""

    def __init__(
        self,
        machine,
        loop,
        records_path=None,
        *,
        building=None,
        clock: Callable[[], float] = time.monotonic,
        estop_latched: Callable[[], bool] = lambda: False,
    ):
        self.machine, self.loop = machine, loop
        self.estop_latched = estop_latched  # the console's E-STOP (it beats a scripted driver)
        self.records_path = records_path
        self.building = building
        self.clock = clock
        self.trainee: str | None = None
        self.attempt = None
        self.driver = None
        self.driver_factory = None  # (exercise, machine) -> driver; None: the trainee drives
        self.replay: Replay | None = None
        self.record_id: int | None = None  # the last attempt stored
        self.save_error: str | None = None
        self.saved = threading.Event()
        self._action = None
        self._reset_pending = False
        self._was_latched = False
        self._lock = threading.Lock()
        self._live: tuple = (None, np.zeros((0, len(COLUMNS))))  # (attempt, its rows so far as an array)

    # -- trainee and exercise ---------------------------------------------------------------
    def sign_in(self, text) -> str:
        self.trainee = check_trainee_name(text)
        return self.trainee

    @property
    def running(self) -> bool:
        att = self.attempt
        return att is not None and not att.finished

    def start(self, exercise_id: str, trainee: str | None = None):
        """Start exercise ``exercise_id`` for ``trainee`` (default: who signed in); returns the
        :class:`Exercise`. The twin is reset to its start pose."""
        from awp_console.config.exercise import load_exercise
        from awp_console.training.attempt import Attempt

        name = check_trainee_name(trainee if trainee is not None else (self.trainee or ""))
        ex = load_exercise(exercise_id)
        with self._lock:
            if self.running:
                self.attempt.finish("trainee")  # a new start ends the old attempt (not stored)
            self.replay = None
            factory = self.driver_factory
            att = Attempt(ex, self.machine, name, building=self.building, autopilot=factory is not None)
            driver = factory(ex, self.machine) if factory is not None else None
            self.saved.clear()
            self.record_id, self.save_error = None, None
            self.driver, self._action, self._reset_pending, self._was_latched = None, None, False, False
            att.start(self.loop)
            self.attempt = att
            if driver is not None:
                self.driver = driver
                self._drive(driver(0.0, None, att))
        return ex

    def stop(self) -> None:
        """The trainee ends the attempt early (it is scored and stored)."""
        with self._lock:
            att = self.attempt
            if att is None or att.finished:
                return
            att.finish("trainee")
            self._finished(att)

    # -- the loop thread --------------------------------------------------------------------
    def on_tick(self, snap) -> None:
        att = self.attempt
        if att is None or att.finished:
            return
        with self._lock:
            if att is not self.attempt or att.finished:
                return
            # the e-stop reset, the driver's or the page's (the controller's latch let go this tick)
            latched = bool(snap.status is not None and snap.status.estop_latched)
            reset = self._reset_pending or (self._was_latched and not latched)
            self._was_latched, self._reset_pending = latched, False
            att.observe(snap, reset=reset)
            if not att.finished and self.driver is not None:
                act = self.driver(att.time_s, snap, att)
                if act is None:
                    att.finish("driver")
                else:
                    self._drive(act)
            if att.finished:
                self._finished(att)

    def _drive(self, act) -> None:
        if act is None:
            return
        if act.reset:
            with self.loop.locked():
                self.loop.controller.reset_estop()
            self._reset_pending = True
        self._action = act  # the loop's next pull takes it (:meth:`command`)

    def _finished(self, att) -> None:
        self.driver, self._action = None, None
        result = att.result
        threading.Thread(target=self._save, args=(result,), name="exercise-save", daemon=True).start()

    def _save(self, result) -> None:
        from awp_console.training.records import Records

        try:
            with Records(self.records_path) as rec:
                self.record_id = rec.save(result, rate_hz=1.0 / self.loop.dt_s)
        except InputError as e:
            self.save_error = str(e)
        except Exception as e:  # noqa: BLE001 - shown as one line on the page, never a traceback
            self.save_error = f"records file {self.records_path or 'default'}: {type(e).__name__}: {e}"
        finally:
            self.saved.set()

    # -- the console's command --------------------------------------------------------------
    def command(self, cmd: OperatorCommand, estop_latched: bool | None = None) -> OperatorCommand:
        """The command the machine gets, given the console's own ``cmd``: neutral while a replay
        runs, the scripted driver's while it drives; the console's E-STOP always wins."""
        if self.replay is not None:
            return OperatorCommand(mode=cmd.mode, estop=cmd.estop)
        act = self._action
        if act is None:
            return cmd
        if self.estop_latched() if estop_latched is None else estop_latched:
            return OperatorCommand(mode=act.command.mode, estop=True)
        return act.command

    # -- replay -----------------------------------------------------------------------------
    def start_replay(self, attempt_id: int | None = None) -> Replay:
        """Play back attempt ``attempt_id`` (default: the last one stored here)."""
        from awp_console.training.records import Records

        if self.running:
            raise InputError("replay: an attempt is running; stop it first")
        aid = self.record_id if attempt_id is None else attempt_id
        if aid is None:
            raise InputError("replay: no attempt stored yet on this station")
        with Records(self.records_path, create=False) as rec:
            trace = ArrayTrace(rows_to_array(rec.trace(aid)._rows))
        if len(trace) < 2:
            raise InputError(f"replay: attempt {aid} has an empty trace")
        self.replay = Replay(trace, aid, self.clock())
        return self.replay

    def stop_replay(self) -> None:
        self.replay = None

    def replay_row(self) -> tuple[float, np.ndarray] | None:
        """(replay time s, the trace row now) while replaying; None otherwise (a finished
        replay ends here)."""
        rp = self.replay
        if rp is None:
            return None
        t = self.clock() - rp.started_s
        if t > rp.duration_s:
            self.replay = None
            return None
        return t, rp.trace.array[rp.index_at(t)]

    # -- what the page shows ----------------------------------------------------------------
    def time_left_s(self) -> float:
        att = self.attempt
        return 0.0 if att is None else max(0.0, att.exercise.time_limit_s - att.time_s)

    def live_criteria(self) -> list[LiveCriterion]:
        """Each criterion measured on the trace so far (the final verdict once finished)."""
        from awp_console.training import criteria

        att = self.attempt
        if att is None:
            return []
        if att.result is not None:
            return [
                LiveCriterion(r.label or r.metric, r.value, r.op, r.threshold, r.unit, r.passed)
                for r in att.result.criteria
            ]
        part = self._rows_so_far(att)
        m: dict[str, float] = {}
        if len(part) >= 2:
            try:
                m = criteria.metrics(att.exercise, part, att.building)
            except (ValueError, IndexError, ZeroDivisionError, FloatingPointError):
                m = {}  # not measurable on this part of the trace yet
        out = []
        for c in att.exercise.criteria:
            v = float(m.get(c.metric, math.nan))
            out.append(LiveCriterion(c.label or c.metric, v, c.op, c.threshold, c.unit, c.passes(v)))
        return out

    def _rows_so_far(self, att) -> ArrayTrace:
        """The attempt's trace so far; only the rows new since the last call are converted."""
        seen, arr = self._live
        if seen is not att:
            arr = np.zeros((0, len(COLUMNS)))
        rows = att.trace._rows  # the loop thread appends meanwhile: read up to a length
        new = rows[len(arr) : len(rows)]
        if new:
            arr = np.concatenate([arr, rows_to_array(new)])
        self._live = (att, arr)
        return ArrayTrace(arr)


def row_value(row: np.ndarray, name: str) -> float:
    return float(row[INDEX[name]])
