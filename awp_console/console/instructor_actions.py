"""What the instructor does to one trainee station (a :class:`~awp_console.console.app.Console`),
and what the instructor sees of it. No viser here: the instructor page calls these.

The instructor holds control as the station's *ground control* (:data:`INSTRUCTOR_ID`, an id no
browser has): taking over drops the trainee's hold (their inputs stop counting, motion ramps
down), handing back frees control for the trainee to take again. Faults go through the twin's
fault injector (``MachineLoop.inject_fault(name, **params)`` / ``clear_faults()``); what the
trainee's page then shows is what the machine shows (the controller's alarms), never the
instructor's action.
"""

from __future__ import annotations

import math
import time

from awp_console.errors import InputError

INSTRUCTOR_ID = -1
INSTRUCTOR_NAME = "ground control"


def fault_names() -> tuple[str, ...]:
    """The faults an instructor injects: the twin's fault injector's own list."""
    from awp_console.sim.faults import FAULTS

    return tuple(FAULTS)


def exercise_ids() -> tuple[str, ...]:
    """The exercises in ``assets/exercises/*.yaml`` (file stems), sorted; () if none."""
    from awp_console.resources import asset_path

    folder = asset_path("exercises")
    return tuple(sorted(p.stem for p in folder.glob("*.yaml"))) if folder.is_dir() else ()


# -- control -----------------------------------------------------------------------------
def take_over(c) -> str:
    """The instructor holds the station's control; the trainee's hold ends now."""
    with c.lock:
        arb = c.arbiter
        if arb.access.read_only:
            raise InputError(f"station {c.station.index}: {arb.access.describe()}")
        arb.connect(INSTRUCTOR_ID, INSTRUCTOR_NAME)
        if arb.holder == INSTRUCTOR_ID:
            return "you already hold control"
        if arb.holder is not None:
            arb.release(arb.holder)
            c._drop_inputs()
        ok, msg = arb.request(INSTRUCTOR_ID, arb.access.pin)
    c._refresh_roles()
    if not ok:
        raise InputError(f"station {c.station.index}: {msg}")
    return "ground control holds the station"


def hand_back(c) -> str:
    with c.lock:
        held = c.arbiter.holder == INSTRUCTOR_ID
        c.arbiter.release(INSTRUCTOR_ID)
        c._drop_inputs()
        c.arbiter.disconnect(INSTRUCTOR_ID)
    c._refresh_roles()
    return "control handed back: the trainee may take it" if held else "you did not hold control"


def holds(c) -> bool:
    return c.arbiter.holder == INSTRUCTOR_ID


def pause(c) -> str:
    """Freeze the twin (its loop stops ticking; the page keeps its last frame)."""
    if not c.loop.running:
        return "already paused"
    c.loop.stop()
    c.paused = True
    return "paused"


def resume(c) -> str:
    if c.loop.running:
        return "running"
    c.loop.start()  # its first tick pulls a fresh command (no stale one waits in a slot)
    c.paused = False
    return "running"


def reset_twin(c, joints=None) -> str:
    """Back to the start pose (or ``joints``) at rest; controller, scenario and paths cleared."""
    reset = getattr(c.loop.link, "reset", None)
    if not callable(reset):
        raise InputError(f"station {c.station.index}: this link cannot be reset (not a twin)")
    with c.between_ticks():
        reset(joints)
        c.loop.controller.reset()
        c.scenarios.start("free", c.loop.controller.shaper_kind)
        c.telemetry.clear_paths()
        c._drop_inputs()
    return "twin reset to the start pose"


def set_exercise(c, exercise_id: str | None) -> str:
    """The exercise this station runs next (the exercise engine picks it up)."""
    ids = exercise_ids()
    if exercise_id is not None and exercise_id not in ids:
        raise InputError(f"exercise {exercise_id!r}: not in assets/exercises ({', '.join(ids) or 'none'})")
    c.exercise_id = exercise_id
    if exercise_id is not None:
        c.start_exercise(exercise_id)
    return f"exercise: {exercise_id or 'none'}"


def inject(c, name: str, **params) -> str:
    if name not in fault_names():
        raise InputError(f"fault {name!r}: expected one of {', '.join(fault_names())}")
    c.loop.inject_fault(name, **params)
    return f"{name} injected"


def clear_faults(c) -> str:
    c.loop.clear_faults()
    return "injected faults cleared"


def estop(c) -> str:
    """The station's E-STOP, latched as ground control's (the holder resets it)."""
    with c.lock:
        c.arbiter.estop(INSTRUCTOR_ID)
        c.scenarios.estop()  # the station's next tick pulls the latch
    return "e-stop latched (the holder resets it)"


#: what an instructor does to a station, by name (a station in another process gets the name)
ACTIONS = ("take_over", "hand_back", "pause", "resume", "reset_twin", "set_exercise", "inject", "clear_faults", "estop")


def run_action(c, action: str, *args, **kw) -> str:
    """Instructor action ``action`` (one of :data:`ACTIONS`) on console ``c``."""
    if action not in ACTIONS:
        raise InputError(f"instructor action {action!r}: expected one of {', '.join(ACTIONS)}")
    return globals()[action](c, *args, **kw)


# -- what the instructor sees --------------------------------------------------------------
def _f(v: float, fmt: str) -> str:
    return f"{v:{fmt}}" if isinstance(v, (int, float)) and math.isfinite(v) else "-"


def live_text(c) -> str:
    """The station's inputs and machine state, as markdown (a few lines)."""
    cmd = c.loop.command
    holder = c.arbiter.holder_name() or "nobody"
    now = time.monotonic()
    with c.lock:
        jog = c.jog.running(now)
        reason = c.enable_state.reason
    sticks = ", ".join(_f(v, "+.2f") for v in cmd.sticks)
    lines = [
        f"control: **{holder}**; {'ENABLED' if cmd.enable else 'not enabled'} ({reason})"
        + ("; **E-STOP**" if cmd.estop else ""),
        f"mode {cmd.mode}, speed x{_f(cmd.speed, '.2f')}, sticks [{sticks}]"
        + (f", jog {', '.join(f'{a}{s:+d}' for a, s in jog)}" if jog else ""),
    ]
    snap = c.loop.latest
    st = None if snap is None else snap.status
    if st is not None:
        j = st.joints
        lines.append(
            f"t {snap.t_s:.1f} s: slew {_f(math.degrees(j.theta1), '.1f')} deg, elevation "
            f"{_f(math.degrees(j.theta2) + 90, '.1f')} deg, l3 {_f(j.l3, '.2f')} m, payload {_f(st.payload_kg, '.0f')} kg"
        )
        alarms = tuple(st.alarms) + tuple(st.faults) + tuple(snap.faults)
        if alarms:
            lines.append("machine shows: " + "; ".join(alarms[:4]))
    if c.paused:
        lines.append("**twin paused**")
    ex = c.exercise_id
    if ex:
        lines.append(f"exercise: {ex}")
    return "  \n".join(lines)
