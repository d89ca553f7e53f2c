"""Control arbitration and the deadman as pure logic with explicit time (docs/design.md section 7).

- Exactly one client holds control; every other one watches and sees who holds it.
- Access: on a loopback host anyone may take control; on any other host control needs
  an operator PIN (``--operator-pin-file`` or ``AWP_OPERATOR_PIN``; without a PIN the console is read-only); monitor mode never controls.
- Enable (deadman) is engaged by holding the ENABLE button (its hold stream, ~20 Hz), by
  dragging a stick with the trigger modifier, or by holding a ground-control jog button
  (hold-to-run: the button is its own deadman). Every hold/drag event from the holder is a
  heartbeat; none for ``timeout_s`` (0.5 s, machine file ``controller.safety``) disengages.
  Engaging needs the sticks centred, so a resumed stream never starts the boom with a jump.
- E-stop may be pressed by any client, latches, and only the holder resets it.
"""

from __future__ import annotations

import hmac
import math
from dataclasses import dataclass

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")


@dataclass(frozen=True)
class Access:
    """Who may control: ``remote`` = bound to a non-loopback host."""

    remote: bool = False
    pin: str | None = None
    monitor: bool = False

    @classmethod
    def for_host(cls, host: str, pin: str | None, monitor: bool) -> Access:
        return cls(remote=host not in LOOPBACK_HOSTS, pin=pin or None, monitor=monitor)

    @property
    def read_only(self) -> bool:
        return self.monitor or (self.remote and self.pin is None)

    def describe(self) -> str:
        if self.monitor:
            return "monitor mode: read-only, nothing is sent to the machine"
        if self.read_only:
            return "remote host without --operator-pin: read-only"
        return "control needs the operator PIN" if self.pin else "local: any browser may take control"


@dataclass(frozen=True)
class EnableState:
    enabled: bool
    reason: str  # why not (or "enabled")


#: the states of a fixed reason, made once (immutable; :meth:`Arbiter.update` runs every tick)
NOBODY = EnableState(False, "nobody holds control")
HEARTBEAT_LOST = EnableState(False, "joystick heartbeat lost: flows ramp to zero")
RELEASED = EnableState(False, "enable released")
CENTRE_TO_ENGAGE = EnableState(False, "centre the sticks to engage")
ENABLED = EnableState(True, "enabled")


class Arbiter:
    """Control ownership, deadman and e-stop latch. All times are explicit (seconds)."""

    def __init__(self, access: Access, timeout_s: float):
        if not timeout_s > 0:
            raise ValueError(f"deadman timeout must be > 0 s, got {timeout_s}")
        self.access = access
        self.timeout_s = timeout_s
        self.clients: dict[int, str] = {}
        self.holder: int | None = None
        self.estop_latched = False
        self.estop_by: str | None = None
        self._hold_s = -math.inf  # last ENABLE hold event from the holder
        self._hold_released = True
        self._trigger_s = -math.inf  # last trigger-drag event from the holder
        self._trigger = False
        self._jog_s = -math.inf  # last jog-button hold event from the holder
        self._jog = False
        self._engaged = False
        self._need_release = False  # after an input fault: ENABLE must be released first

    # -- clients ------------------------------------------------------------------------
    def connect(self, client_id: int, name: str | None = None) -> None:
        self.clients[client_id] = name or f"browser {client_id}"

    def disconnect(self, client_id: int) -> None:
        self.clients.pop(client_id, None)
        if self.holder == client_id:
            self._drop_holder()

    def holder_name(self) -> str | None:
        return None if self.holder is None else self.clients.get(self.holder, f"browser {self.holder}")

    # -- control ------------------------------------------------------------------------
    def request(self, client_id: int, pin: str | None = None) -> tuple[bool, str]:
        """Ask for control. Returns (granted, message for that client)."""
        if client_id not in self.clients:
            return False, "unknown client"
        if self.access.read_only:
            return False, self.access.describe()
        if self.holder == client_id:
            return True, "you hold control"
        if self.holder is not None:
            return False, f"{self.holder_name()} holds control"
        if self.access.pin is not None and not _pin_matches(pin, self.access.pin):
            return False, "wrong PIN"
        self.holder = client_id
        self._reset_enable()
        return True, "you hold control"

    def release(self, client_id: int) -> None:
        if self.holder == client_id:
            self._drop_holder()

    def _drop_holder(self) -> None:
        self.holder = None
        self._reset_enable()

    def _reset_enable(self) -> None:
        self._need_release = False
        self._hold_s, self._hold_released = -math.inf, True
        self._trigger_s, self._trigger = -math.inf, False
        self._jog_s, self._jog = -math.inf, False
        self._engaged = False

    def fault_stop(self) -> None:
        """An input fault: disengage now; ENABLE counts again only after a release."""
        self._engaged = False
        self._hold_released = True
        self._trigger = False
        self._jog = False
        self._need_release = True

    # -- heartbeat events (only the holder's count) --------------------------------------
    def enable_hold(self, client_id: int, t_s: float) -> None:
        if client_id == self.holder and not self._need_release:
            self._hold_s, self._hold_released = t_s, False

    def enable_release(self, client_id: int, t_s: float) -> None:
        if client_id == self.holder:
            self._hold_released = True
            self._need_release = False

    def stick_event(self, client_id: int, t_s: float, trigger: bool, sticks_neutral: bool = False) -> None:
        """A drag event; ``sticks_neutral`` at a drag start engages at once (events outrun ticks)."""
        if client_id == self.holder:
            self._trigger_s, self._trigger = t_s, trigger
            if trigger and sticks_neutral and not self.estop_latched and not self.access.read_only:
                self._engaged = True

    def jog_hold(self, client_id: int, t_s: float, fresh: bool = False, others_neutral: bool = False) -> None:
        """A jog button's hold event. A fresh press with every other input neutral engages at once."""
        if client_id == self.holder:
            self._jog_s, self._jog = t_s, True
            if fresh and others_neutral and not self.estop_latched and not self.access.read_only:
                self._engaged = True

    def jog_release(self, client_id: int, t_s: float, any_left: bool = False) -> None:
        """A jog button released; ``any_left``: another jog button is still held."""
        if client_id == self.holder and not any_left:
            self._jog = False

    # -- e-stop -------------------------------------------------------------------------
    def estop(self, client_id: int) -> None:
        """Anyone may stop the machine."""
        self.estop_latched = True
        self.estop_by = self.clients.get(client_id, f"browser {client_id}")
        self._engaged = False

    def reset(self, client_id: int) -> tuple[bool, str]:
        if client_id != self.holder:
            return False, "only the browser holding control can reset"
        self.estop_latched, self.estop_by = False, None
        self._engaged = False
        return True, "reset"

    # -- the deadman --------------------------------------------------------------------
    def update(self, t_s: float, sticks_neutral: bool) -> EnableState:
        """Evaluate the enable at time ``t_s``; call once per control tick."""
        if self.access.read_only:
            self._engaged = False
            return EnableState(False, self.access.describe())
        if self.holder is None:
            self._engaged = False
            return NOBODY
        if self.estop_latched:
            self._engaged = False
            return EnableState(False, f"e-stop latched ({self.estop_by}): reset to continue")
        held = not self._hold_released and t_s - self._hold_s <= self.timeout_s
        triggered = self._trigger and t_s - self._trigger_s <= self.timeout_s
        jogging = self._jog and t_s - self._jog_s <= self.timeout_s
        if not (held or triggered or jogging):
            self._engaged = False
            if not self._hold_released or self._trigger or self._jog:  # a stream stopped unreleased
                return HEARTBEAT_LOST
            return RELEASED
        if not self._engaged:
            if not sticks_neutral:
                return CENTRE_TO_ENGAGE
            self._engaged = True
        return ENABLED


def _pin_matches(pin: object, expected: str) -> bool:
    """Constant-time comparison on UTF-8 bytes; any input (non-text, non-ASCII, huge) is safe."""
    if not isinstance(pin, str):
        return False
    return hmac.compare_digest(pin.encode("utf-8", "surrogatepass")[:4096], expected.encode("utf-8"))
