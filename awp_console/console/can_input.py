"""The CAN basket joystick under the console's arbitration (docs/design.md section 7).

The joystick (:mod:`awp_console.link.can_joystick`) is one more client of the :class:`Arbiter`,
named "can joystick", under the same rules as a browser:

- it asks for control when its deadman is pressed; granted only if nobody holds control (a
  browser holding control keeps it, and the joystick's deadman does nothing). It sits on the
  machine's own bus, so it needs no operator PIN; a read-only (monitor) console refuses it.
- every valid frame with the deadman pressed is a heartbeat (``enable_hold``); released, or
  silent for ``deadman_timeout_s``, the deadman disengages and flows ramp to zero. Engaging
  needs the sticks centred, as for a browser.
- it gives control back after its deadman has been released for :data:`RELEASE_S`, or at once
  when it goes silent (disconnected).
- its e-stop latches like any client's; only a holder resets it.

:meth:`CanJoystickDriver.update` runs under the console lock, once per command; it returns the
joystick's sticks and mode while it holds control, else None (the browser inputs apply).
"""

from __future__ import annotations

import math

from awp_console.console.arbitration import Arbiter
from awp_console.link.can_joystick import CLIENT_ID, NAME, CanJoystick, JoystickInput

#: the joystick gives control back after its deadman was released this long, s
RELEASE_S = 2.0


class CanJoystickDriver:
    def __init__(self, arbiter: Arbiter, joystick: CanJoystick):
        self.arbiter = arbiter
        self.joystick = joystick
        self._released_s = -math.inf
        self._estop = False
        self.latest: JoystickInput | None = None

    @classmethod
    def for_link(cls, arbiter: Arbiter, link) -> CanJoystickDriver | None:
        """A driver if ``link`` carries a CAN joystick, else None."""
        if not CanJoystick.available(link):
            return None
        return cls(arbiter, CanJoystick(link, arbiter.timeout_s))

    def update(self, now_s: float) -> JoystickInput | None:
        a, cid = self.arbiter, CLIENT_ID
        inp = self.latest = self.joystick.poll(now_s)
        if inp is None or not inp.live:
            if cid in a.clients:
                a.disconnect(cid)  # silent: the deadman is lost and control is free again
            return None
        if cid not in a.clients:
            a.connect(cid, NAME)
        if inp.estop and not self._estop:
            a.estop(cid)
        self._estop = inp.estop
        if inp.held:
            self._released_s = math.inf
            if a.holder is None:
                a.request(cid, a.access.pin)  # on the machine's bus: no PIN to type
            if inp.fresh:
                a.enable_hold(cid, now_s)
        else:
            if self._released_s == math.inf or self._released_s == -math.inf:
                self._released_s = now_s
            a.enable_release(cid, now_s)
            if a.holder == cid and now_s - self._released_s >= RELEASE_S:
                a.release(cid)
        return inp if a.holder == cid else None
