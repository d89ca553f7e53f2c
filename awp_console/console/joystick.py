"""Virtual joystick as pure logic: two spring-return sticks, explicit time, no viser.

A stick is dragged in screen space (viser's drag events report normalised screen positions,
0..1, y down). Deflection is the pointer's travel from where the drag started, divided by
:data:`FULL_SCALE_SCREEN`, clamped to the unit disc; "end" returns it to centre (spring return).

Mapping (operator's view from behind the chassis, x forward, y left, z up):

=========  ===================================  ==========================================
stick      open loop (flow fractions)           closed-loop Cartesian (rate fractions)
=========  ===================================  ==========================================
left  x    slew: right = turn right (theta1 -)  tip vy: right = move right (-y)
left  y    lift: up = raise (lift cylinder +)   tip vx: up = forward (+x)
right x    yaw: right = basket right (theta5 -) phi rate: right = turn right (-)
right y    tele: up = extend (l3 +)             tip vz: up = up (+z)
=========  ===================================  ==========================================

The result is the controller's ``sticks`` tuple in axis order (slew, lift, tele, yaw) or
(vx, vy, vz, phi_rate), see docs/interfaces.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from awp_console.errors import InputError

#: pointer travel (fraction of the viewport) for full deflection
FULL_SCALE_SCREEN = 0.08
#: speed ranges offered to the operator: fraction of the axis limits (OperatorCommand.speed)
SPEED_RANGES = {"creep": 0.25, "normal": 1.0}
MODES = ("open_loop", "cartesian")
#: a centred stick, and the controller's four axes all at zero (every zero positive)
CENTRE = (0.0, 0.0)
ZERO = (0.0, 0.0, 0.0, 0.0)


def deflection(
    start: tuple[float, float], now: tuple[float, float], full_scale: float = FULL_SCALE_SCREEN
) -> tuple[float, float]:
    """Stick deflection (x right, y up) in the unit disc from screen positions (y down)."""
    for name, p in (("start", start), ("now", now)):
        if len(p) != 2 or not all(math.isfinite(v) for v in p):
            raise InputError(f"joystick: {name} screen position must be two finite numbers, got {p!r}")
    x = (now[0] - start[0]) / full_scale
    y = -(now[1] - start[1]) / full_scale
    r = math.hypot(x, y)
    if r > 1.0:
        x, y = x / r, y / r
    return (x, y)


class Stick:
    """One spring-return stick fed by drag phases; remembers who drags it and when."""

    __slots__ = ("name", "value", "owner", "_start", "last_event_s", "trigger")

    def __init__(self, name: str):
        self.name = name
        self.value: tuple[float, float] = (0.0, 0.0)
        self.owner: int | None = None  # client id of the drag in progress
        self._start: tuple[float, float] | None = None
        self.last_event_s = -math.inf
        self.trigger = False  # drag made with the enable modifier held (trigger on the handle)

    def drag(
        self, phase: str, client_id: int, screen_pos: tuple[float, float], t_s: float, trigger: bool = False
    ) -> None:
        if phase == "start":
            self.owner, self._start, self.value = client_id, tuple(screen_pos), (0.0, 0.0)
            self.trigger = trigger
        elif phase == "update":
            if self.owner != client_id or self._start is None:
                return  # another client's drag, or an update without a start
            self.value = deflection(self._start, screen_pos)
            self.trigger = trigger
        elif phase == "end":
            if self.owner not in (None, client_id):
                return
            self.centre()
        else:
            raise InputError(f"joystick: unknown drag phase {phase!r} (start, update, end)")
        self.last_event_s = t_s

    def hold(self, client_id: int, value: tuple[float, float], t_s: float, trigger: bool = True) -> None:
        """Set the deflection directly (the page's input channel: mouse, gamepad)."""
        if len(value) != 2 or not all(math.isfinite(v) for v in value) or math.hypot(*value) > 1.0 + 1e-9:
            raise InputError(f"joystick: deflection must be two finite numbers in the unit disc, got {value!r}")
        self.owner, self._start, self.value = client_id, None, (float(value[0]), float(value[1]))
        self.trigger, self.last_event_s = trigger, t_s

    def centre(self) -> None:
        """Spring return."""
        self.value, self.owner, self._start, self.trigger = (0.0, 0.0), None, None, False

    @property
    def active(self) -> bool:
        return self.owner is not None


def stick_axes(
    left: tuple[float, float], right: tuple[float, float], mode: str, deadband: float = 0.0
) -> tuple[float, float, float, float]:
    """The controller's 4-tuple from two deflections (table in the module docstring)."""
    if mode not in MODES:
        raise InputError(f"joystick: unknown mode {mode!r}, expected one of {', '.join(MODES)}")
    lx, ly = (_deadband(v, deadband) for v in left)
    rx, ry = (_deadband(v, deadband) for v in right)
    if mode == "open_loop":
        return (-lx, ly, ry, -rx)  # slew, lift, tele, yaw
    return (ly, -lx, ry, -rx)  # vx, vy, vz, phi_rate


def _deadband(v: float, band: float) -> float:
    """Zero inside the band, rescaled so full deflection stays 1 (no jump at the edge)."""
    if abs(v) <= band:
        return 0.0
    return math.copysign((abs(v) - band) / (1.0 - band), v)


@dataclass(frozen=True)
class JoystickReading:
    sticks: tuple[float, float, float, float]
    trigger: bool  # a stick is dragged with the enable modifier
    last_event_s: float


def read(left: Stick, right: Stick, mode: str, deadband: float = 0.0) -> JoystickReading:
    return JoystickReading(
        stick_axes(left.value, right.value, mode, deadband),
        left.trigger or right.trigger,
        max(left.last_event_s, right.last_event_s),
    )


# -- the ground-control jog panel -------------------------------------------------------------
#: jog buttons per mode, in the controller's axis order: (label for -1, label for +1) per axis
JOG_LABELS = {
    "open_loop": (
        ("slew right", "slew left"),
        ("lift down", "lift up"),
        ("tele in", "tele out"),
        ("basket yaw right", "basket yaw left"),
    ),
    "cartesian": (
        ("-x back", "+x forward"),
        ("-y right", "+y left"),
        ("-z down", "+z up"),
        ("-phi turn right", "+phi turn left"),
    ),
}


def jog_label(mode: str, axis: int, sign: int) -> str:
    if mode not in JOG_LABELS:
        raise InputError(f"jog: unknown mode {mode!r}, expected one of {', '.join(MODES)}")
    return JOG_LABELS[mode][axis][1 if sign > 0 else 0]


class Jog:
    """Hold-to-run jog buttons (a ground-control box) as pure logic with explicit time.

    Each button is (axis, sign) in the controller's axis order. A button runs while its hold
    stream (viser ``on_hold``, ~10-20 Hz) keeps coming; its release (``on_click``) stops it. A
    gap longer than ``timeout_s`` between hold events marks the press *lost*: it stays at zero
    even if the stream resumes (a frozen browser that wakes up never restarts the boom) until
    the button is released and pressed again.

    :meth:`hold` returns ``"fresh"`` (a new press), ``"held"`` (the stream goes on) or
    ``"lost"``; only fresh and held events are heartbeats for the arbiter.
    """

    def __init__(self, timeout_s: float, level: float = 1.0):
        if not timeout_s > 0:
            raise ValueError(f"jog timeout must be > 0 s, got {timeout_s}")
        self.timeout_s = timeout_s
        self.level = level
        self._press: dict[tuple[int, int], list] = {}  # (axis, sign) -> [client, last_s, lost]

    @staticmethod
    def _key(axis: int, sign: int) -> tuple[int, int]:
        if axis not in (0, 1, 2, 3) or sign not in (-1, 1):
            raise InputError(f"jog: button (axis {axis!r}, sign {sign!r}) outside axes 0..3, sign +-1")
        return axis, sign

    def hold(self, client_id: int, axis: int, sign: int, t_s: float) -> str:
        key = self._key(axis, sign)
        p = self._press.get(key)
        if p is None or p[0] != client_id:
            self._press[key] = [client_id, t_s, False]
            return "fresh"
        if p[2] or t_s - p[1] > self.timeout_s:
            p[1], p[2] = t_s, True
            return "lost"
        p[1] = t_s
        return "held"

    def release(self, client_id: int, axis: int, sign: int) -> None:
        key = self._key(axis, sign)
        p = self._press.get(key)
        if p is not None and p[0] == client_id:
            del self._press[key]

    def clear(self) -> None:
        self._press.clear()

    def invalidate(self) -> None:
        """Stop every press until it is released (the buttons changed meaning: mode switch)."""
        for p in self._press.values():
            p[2] = True

    def running(self, t_s: float) -> list[tuple[int, int]]:
        """Buttons that run at ``t_s``: pressed, not lost, last hold within the timeout."""
        return [k for k, (_, last, lost) in self._press.items() if not lost and t_s - last <= self.timeout_s]

    def pressed(self) -> bool:
        """Any button down (running or lost)."""
        return bool(self._press)

    def lost(self) -> bool:
        return any(p[2] for p in self._press.values())

    def sticks(self, t_s: float) -> tuple[float, float, float, float]:
        if not self._press:  # nothing pressed (most ticks): what the sum below gives then
            return ZERO
        out = [0.0, 0.0, 0.0, 0.0]
        for axis, sign in self.running(t_s):
            out[axis] += sign * self.level
        return tuple(max(-1.0, min(1.0, v)) for v in out)


def combine(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    """Knob sticks plus jog buttons, clamped to [-1, 1] per axis."""
    return tuple(max(-1.0, min(1.0, x + y)) for x, y in zip(a, b))


def command_sticks(left: Stick, right: Stick, mode: str, jog: tuple[float, ...]) -> tuple[float, float, float, float]:
    """``combine(read(left, right, mode).sticks, jog)``: the controller's sticks from the knobs
    and the jog buttons' sum. Centred knobs and no jog (most ticks) give :data:`ZERO` without the
    arithmetic (it gives the same: -0.0 + 0.0 is 0.0); an unknown mode raises as ``read`` does."""
    lv, rv = left.value, right.value
    if lv == CENTRE and rv == CENTRE and jog == ZERO and mode in MODES:
        return ZERO
    return combine(stick_axes(lv, rv, mode), jog)
