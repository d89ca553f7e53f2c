"""Turns the holder's page snapshots (:mod:`page_input`) into the console's input state: the
two sticks, the jog presses and the arbiter's heartbeats. Pure logic with explicit time.

Every live snapshot is a heartbeat for what it holds, so a steady page keeps a held function
running for as long as it is held; a silent page (frozen renderer, closed socket) stops within
the deadman time because nothing refreshes the holds. Keys act as hold-to-run buttons (a fresh
press engages like a jog button); mouse drags and the gamepad deadman act as the stick trigger
(engaging needs the sticks centred).
"""

from __future__ import annotations

import math
from collections import deque

from awp_console.console.joystick import JOG_LABELS, MODES, deflection, stick_axes
from awp_console.console.page_input import KEYS, STICKS, PadWatch, PageInput, pad_sticks


def label_key(mode: str, label: str) -> tuple[int, int] | None:
    """(axis, sign) of the jog button labelled ``label`` in ``mode``; None if no such button."""
    for axis, (neg, pos) in enumerate(JOG_LABELS[mode]):
        if label == pos:
            return axis, 1
        if label == neg:
            return axis, -1
    return None


def key_press(mode: str, code: str) -> tuple[int, int]:
    """(axis, sign) a keyboard key drives in ``mode`` (the stick direction it stands for)."""
    name, xy = KEYS[code]
    left, right = (xy, (0.0, 0.0)) if name == "left" else ((0.0, 0.0), xy)
    axes = stick_axes(left, right, mode)
    axis = next(i for i, v in enumerate(axes) if v != 0.0)
    return axis, 1 if axes[axis] > 0 else -1


def _unit_disc(x: float, y: float) -> tuple[float, float]:
    r = math.hypot(x, y)
    return (x / r, y / r) if r > 1.0 else (x, y)


class _ClientState:
    __slots__ = ("jog", "enable", "trigger", "last_s", "pad")

    def __init__(self, timeout_s: float):
        self.jog: set[tuple[int, int]] = set()
        self.enable = False
        self.trigger = False
        self.last_s = -math.inf
        self.pad = PadWatch(timeout_s)


class PageDriver:
    def __init__(self, arbiter, jog, sticks: dict, timeout_s: float):
        self.arbiter, self.jog, self.sticks, self.timeout_s = arbiter, jog, sticks, timeout_s
        self._clients: dict[int, _ClientState] = {}
        self.released: deque = deque(maxlen=32)  # (t_s, client, why): recent releases, for diagnosis

    def live(self, client_id: int, t_s: float) -> bool:
        """The client's page channel delivers: its GUI hold/drag events are then ignored."""
        c = self._clients.get(client_id)
        return c is not None and t_s - c.last_s <= self.timeout_s

    def pad_lost(self, client_id: int) -> bool:
        c = self._clients.get(client_id)
        return c is not None and c.pad.lost

    def apply(self, client_id: int, inp: PageInput, mode: str, t_s: float) -> None:
        """One snapshot from ``client_id`` (call for the holder only, under the console lock)."""
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}")
        c = self._clients.setdefault(client_id, _ClientState(self.timeout_s))
        pad_ok = c.pad.update(inp.pad, t_s)
        if not inp.live:
            return  # the main thread has not confirmed this state lately: no heartbeat
        c.last_s = t_s
        arb, cid = self.arbiter, client_id
        # sticks: mouse drags + gamepad (deadman held) + nothing from keys (they jog)
        values = {n: [0.0, 0.0] for n in STICKS}
        for name, (start, now) in inp.mouse.items():
            x, y = deflection(start, now)
            values[name][0] += x
            values[name][1] += y
        if pad_ok:
            for name, (x, y) in pad_sticks(inp.pad.axes).items():
                values[name][0] += x
                values[name][1] += y
        trigger = bool(inp.mouse) or pad_ok
        for name in STICKS:
            s = self.sticks[name]
            if trigger:
                s.hold(cid, _unit_disc(*values[name]), t_s, trigger=True)
            elif s.owner in (None, cid):
                s.centre()
        neutral = all(s.value == (0.0, 0.0) for s in self.sticks.values())
        if trigger:
            arb.stick_event(cid, t_s, True, neutral and not c.trigger)
        elif c.trigger:
            arb.stick_event(cid, t_s, False)
        c.trigger = trigger
        # hold-to-run: jog buttons and keys
        held = {k for k in (label_key(mode, lb) for lb in inp.jog) if k is not None}
        held |= {key_press(mode, code) for code in inp.keys}
        for key in c.jog - held:
            self.released.append((t_s, cid, f"page: {key} no longer held"))
            self.jog.release(cid, *key)
            arb.jog_release(cid, t_s, any_left=self.jog.pressed())
        for key in sorted(held):
            res = self.jog.hold(cid, key[0], key[1], t_s)
            if res == "lost":
                continue
            others = neutral and self.jog.running(t_s) == [key]
            arb.jog_hold(cid, t_s, fresh=res == "fresh", others_neutral=others)
        c.jog = held
        # ENABLE
        if inp.enable:
            arb.enable_hold(cid, t_s)
        elif c.enable:
            arb.enable_release(cid, t_s)
        c.enable = inp.enable

    def drop(self, client_id: int, t_s: float) -> None:
        """The client's channel closed: everything it held is released."""
        c = self._clients.pop(client_id, None)
        if c is None:
            return
        self.released.append((t_s, client_id, "page channel dropped"))
        for key in c.jog:
            self.jog.release(client_id, *key)
        if c.jog:
            self.arbiter.jog_release(client_id, t_s, any_left=self.jog.pressed())
        if c.enable:
            self.arbiter.enable_release(client_id, t_s)
        for s in self.sticks.values():
            if s.owner == client_id:
                s.centre()
        if c.trigger:
            self.arbiter.stick_event(client_id, t_s, False)
