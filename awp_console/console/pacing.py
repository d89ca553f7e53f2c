"""Absolute frame deadlines: a pacer keeps ``start + k * period`` (no drift from late wakes),
skips the slots it missed and never catches up in a burst."""

from __future__ import annotations

import math
import threading
import time


def next_slot(deadline_s: float, period_s: float, now_s: float) -> float:
    """The first deadline after ``deadline_s`` on its grid (``deadline_s + k * period_s``,
    k >= 1) that is still ahead of ``now_s``: the slots already missed are skipped."""
    nxt = deadline_s + period_s
    if nxt <= now_s:
        nxt += (math.floor((now_s - nxt) / period_s) + 1) * period_s
        if nxt <= now_s:  # rounding at a slot's edge
            nxt += period_s
    return nxt


class TickWake:
    """The display frame woken by the machine tick that ends past its slot (issue 15).

    The display thread publishes its next slot (:meth:`wait`); the loop thread's tick listener
    calls :meth:`tick` after each tick, and the first tick at or past the slot wakes the display,
    which builds its frame at once from the tick it just made. That keeps the display's grid
    (``start + k * period``: the frames come 0 to one tick late, none lost) and takes the
    interpreter while the tick's data are still in the caches (a thread woken on its own timer,
    10-33 ms after the last tick, finds them cold). No tick within ``margin_s`` after the slot
    (the loop paused or stopped): the frame comes on the timer alone.
    """

    def __init__(self, clock=None):
        self.clock = clock or time.monotonic
        self._event = threading.Event()
        self._slot_s: float | None = None  # the display's next slot; None: nobody waits
        self.woken = 0  # waits a tick ended
        self.timed_out = 0  # waits that ran out (no tick)

    def tick(self) -> None:
        """After a tick (the loop thread): wake the display if its slot has come. Cheap when not."""
        slot = self._slot_s
        if slot is not None and self.clock() >= slot:
            self._slot_s = None
            self._event.set()

    def wait(self, slot_s: float, margin_s: float) -> None:
        """Until a tick past ``slot_s`` (or ``slot_s + margin_s`` without one; the display thread)."""
        ev = self._event
        self._slot_s = slot_s
        if ev.wait(max(0.0, slot_s + margin_s - self.clock())):
            self.woken += 1
        else:
            self.timed_out += 1
        self._slot_s = None
        ev.clear()

    def release(self) -> None:
        """Wake a waiting display now (stopping)."""
        self._event.set()
