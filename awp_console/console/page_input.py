"""What the page's input script reports, as pure logic with explicit time (no viser, no sockets).

The script served with the page (``static/awp_input.js``) sends one full snapshot of the
operator's hands every 50 ms from a Web Worker, whose timer does not stall when the renderer
is slow: the jog/ENABLE buttons held, the knobs dragged with the mouse, the keys held and the
first gamepad. Each snapshot carries ``stall_ms``, how long ago the page's main thread last
confirmed that state; a snapshot older than :data:`PAGE_STALL_LIMIT_S` is no heartbeat.

Sources and their deadman:

- mouse: dragging a knob (no modifier); the drag is the deadman, releasing the mouse centres it;
- keyboard: WASD = left stick (slew/lift, x/y in cartesian), arrows = right stick (yaw/tele,
  phi/z), at the jog level; the held key is the deadman;
- gamepad (W3C "standard" mapping): axes 0/1 = left stick, axes 2/3 = right stick (y down);
  deadman = right trigger ``buttons[7].value > 0.5`` or a shoulder button ``buttons[4]``/``[5]``;
  a pad whose ``timestamp`` stops advancing for the deadman time is lost, like a release.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from awp_console.errors import InputError

#: a snapshot whose state the page's main thread confirmed longer ago than this is no heartbeat
#: (the worker keeps its steady beat while a slow renderer holds the main thread: measured gaps
#: up to 1.4 s on a loaded 2-core PC; a frozen renderer process stops the worker too)
PAGE_STALL_LIMIT_S = 2.0
#: the worker's send period (the holder's page, and any page while something is held on it)
SEND_PERIOD_S = 0.05
#: a page that does not hold control, with nothing held on it, sends this often (issue 15): its
#: snapshots only carry its main thread's stall, which paces the display while nobody drives,
#: and at 20 a second a watching page cost the server's event loop 20 wakes a second (0.4 % of a
#: core of the console's 10). It is fresh for the pacing (1 s) and the channel (the deadman's 0.5 s)
IDLE_SEND_PERIOD_S = 0.25
#: ... unless its main thread stalls this long: a stalling page reports at the full period
STALL_REPORT_S = 0.1
#: gamepad stick deadband (pads rest a few percent off centre)
PAD_DEADBAND = 0.1
PAD_TRIGGER_THRESHOLD = 0.5
MAX_MESSAGE_BYTES = 4096
STICKS = ("left", "right")
#: key code -> (stick, (x, y)) of a unit deflection
KEYS = {
    "KeyW": ("left", (0.0, 1.0)),
    "KeyS": ("left", (0.0, -1.0)),
    "KeyA": ("left", (-1.0, 0.0)),
    "KeyD": ("left", (1.0, 0.0)),
    "ArrowUp": ("right", (0.0, 1.0)),
    "ArrowDown": ("right", (0.0, -1.0)),
    "ArrowLeft": ("right", (-1.0, 0.0)),
    "ArrowRight": ("right", (1.0, 0.0)),
}


@dataclass(frozen=True)
class Pad:
    axes: tuple[float, float, float, float]
    deadman: bool
    timestamp_ms: float


@dataclass(frozen=True)
class PageInput:
    """One validated snapshot from the page."""

    seq: int
    jog: tuple[str, ...]  # labels of the jog buttons held
    enable: bool  # the ENABLE button held
    mouse: dict  # stick name -> ((u0, v0), (u, v)) drag start and pointer now, canvas fractions
    keys: tuple[str, ...]
    pad: Pad | None
    stall_s: float  # age of the main thread's last confirmation
    sent_s: float | None = None  # the worker's clock when it sent this (only differences count)

    @property
    def live(self) -> bool:
        return self.stall_s <= PAGE_STALL_LIMIT_S


def _num(v, where: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise InputError(f"page input: {where} must be a finite number in [{lo}, {hi}], got {str(v)[:40]!r}")
    return float(v)


def _strings(v, where: str, allowed) -> tuple[str, ...]:
    if not isinstance(v, list) or len(v) > 16:
        raise InputError(f"page input: {where} must be a list of at most 16 names")
    for s in v:
        if not isinstance(s, str) or s not in allowed:
            raise InputError(f"page input: {where}: unknown name {str(s)[:40]!r}")
    return tuple(v)


def _point(v, where: str) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise InputError(f"page input: {where} must be [u, v]")
    return (_num(v[0], where, -10.0, 10.0), _num(v[1], where, -10.0, 10.0))


def parse(msg, labels) -> PageInput:
    """Check one decoded JSON message; ``labels``: the button labels the page may report."""
    if not isinstance(msg, dict):
        raise InputError("page input: expected a JSON object")
    unknown = set(msg) - {"seq", "jog", "enable", "mouse", "keys", "pad", "stall_ms", "sent_ms"}
    if unknown:
        raise InputError(f"page input: unknown key {sorted(unknown)[0][:40]!r}")
    seq = msg.get("seq", 0)
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        raise InputError(f"page input: seq must be a non-negative integer, got {str(seq)[:40]!r}")
    enable = msg.get("enable", False)
    if not isinstance(enable, bool):
        raise InputError("page input: enable must be true or false")
    mouse_in = msg.get("mouse", {})
    if not isinstance(mouse_in, dict):
        raise InputError("page input: mouse must be an object")
    mouse = {}
    for name, drag in mouse_in.items():
        if name not in STICKS or not isinstance(drag, list) or len(drag) != 2:
            raise InputError(f"page input: mouse.{str(name)[:20]} must be [[u0, v0], [u, v]] for left/right")
        mouse[name] = (_point(drag[0], f"mouse.{name} start"), _point(drag[1], f"mouse.{name} now"))
    pad = msg.get("pad")
    if pad is not None:
        if not isinstance(pad, dict) or set(pad) - {"axes", "b4", "b5", "b7", "ts"}:
            raise InputError("page input: pad must be {axes, b4, b5, b7, ts}")
        axes = pad.get("axes")
        if not isinstance(axes, list) or len(axes) < 4:
            raise InputError("page input: pad.axes must list at least 4 axes")
        ax = tuple(_num(a, "pad.axes", -1.0, 1.0) for a in axes[:4])
        b4, b5 = pad.get("b4", False), pad.get("b5", False)
        if not isinstance(b4, bool) or not isinstance(b5, bool):
            raise InputError("page input: pad.b4/b5 must be true or false")
        b7 = _num(pad.get("b7", 0.0), "pad.b7", 0.0, 1.0)
        pad = Pad(ax, b4 or b5 or b7 > PAD_TRIGGER_THRESHOLD, _num(pad.get("ts", 0.0), "pad.ts", 0.0))
    return PageInput(
        seq,
        _strings(msg.get("jog", []), "jog", labels),
        enable,
        mouse,
        _strings(msg.get("keys", []), "keys", KEYS),
        pad,
        _num(msg.get("stall_ms", 0.0), "stall_ms", 0.0) / 1000.0,
        None if msg.get("sent_ms") is None else _num(msg["sent_ms"], "sent_ms", 0.0) / 1000.0,
    )


def _deadband(v: float, band: float) -> float:
    if abs(v) <= band:
        return 0.0
    return math.copysign((abs(v) - band) / (1.0 - band), v)


def pad_sticks(axes: tuple[float, float, float, float]) -> dict[str, tuple[float, float]]:
    """Standard mapping -> stick deflections (x right, y up), deadband applied."""
    a = [_deadband(v, PAD_DEADBAND) for v in axes]
    return {"left": (a[0], -a[1]), "right": (a[2], -a[3])}


class PadWatch:
    """Loss of the gamepad: disconnected, or its timestamp frozen for ``timeout_s``. A lost pad
    stays lost until its deadman is released (a pad that wakes up never restarts the boom)."""

    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s
        self._ts: float | None = None
        self._changed_s = -math.inf
        self._held = False
        self.lost = False

    def update(self, pad: Pad | None, t_s: float) -> bool:
        """True when the pad's deadman counts at ``t_s``."""
        if pad is None:  # disconnected (or never there)
            self.lost = self.lost or self._held
            self._ts, self._held = None, False
            return False
        if pad.timestamp_ms != self._ts:
            self._ts, self._changed_s = pad.timestamp_ms, t_s
        if not pad.deadman:
            self.lost = False
        elif t_s - self._changed_s > self.timeout_s:
            self.lost = True
        self._held = pad.deadman
        return pad.deadman and not self.lost


class InputQuality:
    """Spacing of the holder's input snapshots at the server: the page's heartbeat quality."""

    def __init__(self, window_s: float = 5.0, late_s: float = 0.15):
        self.window_s, self.late_s = window_s, late_s
        self._t: deque[float] = deque()
        self._stall: deque[tuple[float, float]] = deque()
        self._sent: deque[tuple[float, float]] = deque()  # (arrival, page-side gap since the last send)
        self._last_sent: float | None = None

    def clear(self) -> None:
        self._t.clear()
        self._stall.clear()
        self._sent.clear()
        self._last_sent = None

    def add(self, t_s: float, stall_s: float = 0.0, sent_s: float | None = None) -> None:
        """A snapshot arrived at ``t_s``; ``sent_s``: when the page sent it (its own clock), so
        that a gap can be told apart: the browser sending late, or the way to the server."""
        self._t.append(t_s)
        self._stall.append((t_s, stall_s))
        if sent_s is not None:
            if self._last_sent is not None and sent_s >= self._last_sent:
                self._sent.append((t_s, sent_s - self._last_sent))
            self._last_sent = sent_s
        for q in (self._stall, self._sent):
            while q and q[0][0] < t_s - self.window_s:
                q.popleft()
        while self._t and self._t[0] < t_s - self.window_s:
            self._t.popleft()

    def stats(self, now_s: float) -> dict[str, float] | None:
        """mean/max spacing (s), late count (spacing > ``late_s``), max page stall (s); None
        without data. The gap since the last snapshot counts as a spacing too (a silent page)."""
        if not self._t:
            return None
        t = list(self._t) + [now_s]
        gaps = [b - a for a, b in zip(t, t[1:])]
        real = gaps[:-1] or gaps
        return {
            "mean_s": sum(real) / len(real),
            "max_s": max(gaps),
            "late": sum(g > self.late_s for g in gaps),
            "stall_max_s": max(s for _, s in self._stall),
            "page_gap_max_s": max((g for _, g in self._sent), default=None),
            "n": len(self._t),
        }

    def recent_stall(self, now_s: float, window_s: float = 1.0) -> float | None:
        """Longest main-thread stall the page reported in the last ``window_s``; None if silent."""
        recent = [s for t, s in self._stall if t >= now_s - window_s]
        return max(recent) if recent else None

    def describe(self, now_s: float) -> str:
        s = self.stats(now_s)
        if s is None:
            return "input: no page input channel (GUI events only)"
        return (
            f"input channel: {s['n']} snapshots in {self.window_s:.0f} s, spacing mean "
            f"{1000 * s['mean_s']:.0f} ms, max {1000 * s['max_s']:.0f} ms, late (>{1000 * self.late_s:.0f} ms) "
            f"{s['late']}; page main thread stall max {1000 * s['stall_max_s']:.0f} ms"
            + ("" if s["page_gap_max_s"] is None else f", page send gap max {1000 * s['page_gap_max_s']:.0f} ms")
        )
