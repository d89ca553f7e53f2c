"""The basket joystick on the CAN bus as an input source: decoded frames -> operator input.

The joystick node (address 0x93 in the shipped mappings) sends its axes, deadman (``Enable``),
e-stop and, optionally, a mode select (``joystick.*`` quantities of the CAN mapping; the shipped
DBCs carry them in the proprietary ``BasketJoystick`` message, PGN 0xFF40, E2E-protected). The CAN
link decodes them (:attr:`CanLink.joystick`); :class:`CanJoystick` turns what arrived into a
:class:`JoystickInput` on the caller's clock: ``live`` while frames keep arriving (none for
``timeout_s``: silent), ``held`` while the deadman is pressed in a valid frame, ``fresh`` when a
frame arrived since the last poll (the deadman's heartbeat). A frame with an axis or the deadman
sent as "not available" or "error" is invalid: it counts as the deadman released, sticks centred.

Arbitration is the console's (:mod:`awp_console.console.can_input`): the joystick is one more
client, named :data:`NAME`, under the same rules as a browser.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

#: the arbiter's client id and name of the CAN basket joystick
CLIENT_ID = -0x93
NAME = "can joystick"


@dataclass(frozen=True, slots=True)
class JoystickInput:
    """What the joystick asks for now: OperatorCommand-like (sticks, enable, estop, mode)."""

    sticks: tuple[float, float, float, float]
    held: bool  # deadman pressed (valid frame)
    estop: bool
    mode: str | None  # "open_loop" / "cartesian", None: keep the console's mode
    fresh: bool  # a frame arrived since the previous poll
    live: bool  # frames arrive (not silent for timeout_s)

    @property
    def neutral(self) -> bool:
        return all(v == 0.0 for v in self.sticks)


class CanJoystick:
    """Polls a CAN link's decoded joystick. ``link`` needs ``joystick`` and ``sensors.joystick_frames``."""

    def __init__(self, link: Any, timeout_s: float):
        if not timeout_s > 0:
            raise ValueError(f"joystick timeout must be > 0 s, got {timeout_s}")
        self.link = link
        self.timeout_s = timeout_s
        self._frames = 0
        self._last_s = -math.inf

    @staticmethod
    def available(link: Any) -> bool:
        """The link carries a joystick (a CAN link whose mapping has ``joystick.*`` quantities)."""
        codec = getattr(link, "codec", None)
        return codec is not None and codec.has("joystick.axis1") and not link.read_only

    def poll(self, now_s: float) -> JoystickInput | None:
        """The input at ``now_s`` (caller's clock); None before the first frame."""
        sensors = self.link.sensors
        n = sensors.joystick_frames
        fresh = n != self._frames
        if fresh:
            self._frames, self._last_s = n, now_s
        j = self.link.joystick
        if j is None:
            return None
        live = now_s - self._last_s <= self.timeout_s
        ok = live and j.valid
        return JoystickInput(
            j.sticks if ok else (0.0, 0.0, 0.0, 0.0),
            ok and j.enable,
            j.estop,
            j.mode,
            fresh,
            live,
        )
