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


def deflection(start: tuple[float, float], now: tuple[float, float],
               full_scale: float = FULL_SCALE_SCREEN) -> tuple[float, float]:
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

    def drag(self, phase: str, client_id: int, screen_pos: tuple[float, float], t_s: float,
             trigger: bool = False) -> None:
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

    def centre(self) -> None:
        """Spring return."""
        self.value, self.owner, self._start, self.trigger = (0.0, 0.0), None, None, False

    @property
    def active(self) -> bool:
        return self.owner is not None


def stick_axes(left: tuple[float, float], right: tuple[float, float], mode: str,
               deadband: float = 0.0) -> tuple[float, float, float, float]:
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
    return JoystickReading(stick_axes(left.value, right.value, mode, deadband),
                           left.trigger or right.trigger,
                           max(left.last_event_s, right.last_event_s))
