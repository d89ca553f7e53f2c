"""One node on the bus: transmit with alive counters, receive, decode, check, count, report.

Shared by the ECU side (:class:`awp_console.link.can_link.CanLink`) and the vehicle node
(:mod:`awp_console.link.vehicle_node`). Receiving is either polled (``poll()``, deterministic: used when nodes run in
lockstep on a ``virtual`` bus) or a python-can :class:`can.Notifier` thread, whose silent death
(docs/design.md section 5) the :meth:`CanEndpoint.check` watchdog detects, reports and repairs.

A frame of another node (not a mapped PGN and source address, :mod:`awp_console.link.codec`) is
counted as ``other_nodes`` and ignored: normal traffic, never reported. A frame of ours that fails
a check (malformed, CRC, out of range, sequence counter: see :mod:`awp_console.link.e2e`) is
counted in :attr:`CanEndpoint.stats`, reported through ``on_event`` (and :attr:`events`), and ignored; it never moves the counter reference. Too many bad
frames of one message make that signal invalid (:meth:`CanEndpoint.signal_valid`).
Raw listeners (a recorder, a console feed) see every frame before the checks.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import can

from awp_console.errors import LinkError
from awp_console.link.can_bus import BusKeeper
from awp_console.link.codec import ALIVE_MODULO, CanCodec, FrameError
from awp_console.link.e2e import COUNTER_MODULO, MAX_DELTA, E2eReceiver

log = logging.getLogger(__name__)

#: wall-clock origin of node time in this process: nodes in lockstep stamp frames consistently
EPOCH_S = time.time()

STAT_KEYS = (
    "rx",
    "tx",
    "tx_dropped",
    "unknown",
    "malformed",
    "checksum",
    "out_of_range",
    "alive",
    "bus_errors",
    "reconnects",
    "notifier_restarts",
    "other_nodes",
)
#: FrameError kinds that are normal traffic, not faults: counted under this stat, never reported
QUIET_KINDS = {"other_node": "other_nodes"}


class CanEndpoint:
    """Bus + codec + receive bookkeeping for one node. ``clock()`` gives the node's time, s."""

    def __init__(
        self,
        cfg: dict[str, Any] | None,
        clock: Callable[[], float],
        *,
        codec: CanCodec | None = None,
        threaded: bool = False,
        read_only: bool = False,
        on_message: Callable[[str, dict[str, float], float], None] | None = None,
        notify: frozenset[str] | None = None,
        raw_listeners: tuple[Callable[[can.Message], None], ...] = (),
        name: str = "node",
        wall_stamps: bool = False,
    ):
        self.name = name
        #: the bus stamps frames with this host's wall clock (socketcand on this host): a frame's
        #: time is its reception time minus the time it spent queued (a backlog is not fresh)
        self.wall_stamps = wall_stamps
        self.codec = codec or CanCodec()
        self.clock = clock
        self.read_only = read_only
        self.on_message = on_message
        self.notify = notify  # the messages on_message is called for (None: every one)
        self.raw_listeners = list(raw_listeners)
        self.stats = dict.fromkeys(STAT_KEYS, 0)
        #: the link is cut (an injected fault, sim/faults.py): every frame is dropped both ways
        self.cut = False
        self.cut_dropped = 0
        self.events: deque[tuple[float, str]] = deque(maxlen=200)
        self.latest: dict[str, tuple[dict[str, float], float]] = {}
        self.e2e = {name: E2eReceiver(self.codec.cycle_s(name) or 1.0) for name in self.codec.messages}
        self._counters = {name: self.codec.counter(name) for name in self.codec.messages}
        #: handle_all's fast path: frame id -> (message, generated decoder, its receiver, counter)
        self._fast: dict[int, tuple[str, Callable[[bytearray], dict[str, float] | None], E2eReceiver, str]] = {}
        for fid, (name, dec) in self.codec.decoders().items():
            counter = self._counters[name]
            if counter is not None:
                self._fast[fid] = (name, dec, self.e2e[name], counter)
        self._alive_tx: dict[str, int] = {}
        self._had_bad = False  # a receiver of e2e recorded a bad frame (clean()'s short cut)
        self._lock = threading.Lock()
        self.keeper = BusKeeper(cfg, self.report) if cfg is not None else None  # None: no bus (replay)
        self.threaded = threaded
        self._notifier: can.Notifier | None = None
        self._generation = 0
        if threaded and self.keeper is not None:
            self._start_notifier()

    # -- reporting ------------------------------------------------------------------------------
    def report(self, text: str) -> None:
        self.events.append((self.clock(), text))
        log.warning("%s: %s", self.name, text)

    def _count(self, kind: str, text: str) -> None:
        self.stats[kind] += 1
        # report the first few of each kind, then every 100th (a flood must not flood the log)
        n = self.stats[kind]
        if n <= 5 or n % 100 == 0:
            self.report(f"{kind} #{n}: {text}")

    # -- transmit -------------------------------------------------------------------------------
    def next_alive(self, message: str) -> int:
        a = self._alive_tx.get(message, -1) + 1
        self._alive_tx[message] = a % ALIVE_MODULO
        return a % ALIVE_MODULO

    def transmit(self, msg: can.Message) -> bool:
        """Send one frame; False (counted, reported) if the bus is down or refused it."""
        return self._transmit(msg, owned=False)

    def _transmit(self, msg: can.Message, owned: bool) -> bool:
        """:meth:`transmit`; ``owned``: nothing else holds ``msg`` (the bus may pass it on as is)."""
        if self.read_only:
            raise LinkError(f"{self.name} is listen-only: refusing to transmit")
        if self.cut:
            self.cut_dropped += 1
            return False
        bus = self.keeper.bus if self.keeper else None
        if bus is None:
            self.stats["tx_dropped"] += 1
            return False
        msg.timestamp = EPOCH_S + self.clock()
        try:
            if owned:
                bus.send_owned(msg)
            else:
                bus.send(msg)
        except Exception as e:  # noqa: BLE001 - any driver/socket error is a bus error
            self.stats["tx_dropped"] += 1
            self._bus_failed(e)
            return False
        self.stats["tx"] += 1
        return True

    def send_built(self, msgs: list[can.Message]) -> None:
        """Transmit frames built with their alive counters (nothing else holds them), in order: in
        one call on the ``virtual`` interface, else one by one (each counted, reported)."""
        if self.read_only:
            raise LinkError(f"{self.name} is listen-only: refusing to transmit")
        bus = self.keeper.bus if self.keeper else None
        if msgs and not self.cut and bus is not None:
            t = EPOCH_S + self.clock()
            for m in msgs:
                m.timestamp = t
            if bus.send_owned_all(msgs):
                self.stats["tx"] += len(msgs)
                return
        for m in msgs:
            self._transmit(m, owned=True)

    def send(self, message: str, build: Callable[[int], can.Message]) -> bool:
        """Encode with the next alive counter of ``message`` (``build(alive)``) and transmit."""
        return self._transmit(build(self.next_alive(message)), owned=True)  # a frame no one else holds

    # -- receive --------------------------------------------------------------------------------
    def handle(self, msg: can.Message, t_s: float | None = None) -> str | None:
        """Check and store one received frame; its message name, or None if rejected (or its signal
        is invalid: E2E, too many bad frames in the window)."""
        if self.cut:
            self.cut_dropped += 1
            return None
        if t_s is not None:
            t = t_s
        elif self.wall_stamps and msg.timestamp:
            t = self.clock() - max(0.0, time.time() - msg.timestamp)
        else:
            t = self.clock()
        for fn in self.raw_listeners:
            fn(msg)
        try:
            name, values = self.codec.decode(msg)
        except FrameError as e:
            quiet = QUIET_KINDS.get(e.kind)
            if quiet is not None:
                self.stats[quiet] += 1
                return None
            known = self.codec.name_of(msg)
            if known is not None:  # a bad frame under one of our ids counts against that signal
                with self._lock:
                    self.e2e[known].bad(t)
                    self._had_bad = True
            self._count(e.kind, str(e))
            return None
        return self._accept(name, values, t)

    def _accept(self, name: str, values: dict[str, float], t: float) -> str | None:
        """The E2E check and the store of a decoded frame of ``name`` (:meth:`handle`'s rest)."""
        with self._lock:
            rx = self.e2e[name]
            counter = self._counters[name]
            wrong = rx.accept(int(values[counter]), t) if counter is not None else None
            # while the signal is invalid no frame counts as data (no bad frame in the window: valid)
            stored = wrong is None and (not rx.bad_t or rx.valid(t))
            if wrong is not None:
                self._had_bad = True  # accept() recorded it as a bad frame
            if wrong is None:
                self.stats["rx"] += 1
            if stored:
                self.latest[name] = (values, t)
        if wrong is not None:
            self._count("alive", f"{name}: {wrong}")
            return None
        if not stored:
            return None
        if self.on_message is not None and (self.notify is None or name in self.notify):
            self.on_message(name, values, t)
        return name

    def handle_all(self, frames: list[can.Message]) -> None:
        """:meth:`handle` of each frame, in order. A frame under one of the ids we send with whose
        generated decoder takes it (:meth:`CanCodec.decoders`) and whose counter is the next in
        sequence of a receiver with no bad frame in its window is checked and stored here, inline
        (the receive path of every frame of a lockstep rig); anything else goes through
        :meth:`handle` (or its E2E part, :meth:`_accept`), which then decides as before."""
        if self.cut or self.raw_listeners or self.wall_stamps:
            for msg in frames:
                self.handle(msg)
            return
        fast, clock, lock, latest, stats, on_message = (
            self._fast,
            self.clock,
            self._lock,
            self.latest,
            self.stats,
            self.on_message,
        )
        notify = self.notify
        t = clock()  # frames drained in one call arrive together
        for msg in frames:
            e = fast.get(msg.arbitration_id)
            if e is None or not msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
                self.handle(msg, t)
                continue
            name, dec, rx, counter = e
            values = dec(msg.data)
            if values is None:
                self.handle(msg, t)  # the general decode names what is wrong
                continue
            lock.acquire()
            prev = rx.last_counter
            if prev is None or rx.bad_t:
                lock.release()
                self._accept(name, values, t)
                continue
            c = int(values[counter])
            if not 1 <= (c - prev) % COUNTER_MODULO <= MAX_DELTA:
                lock.release()
                self._accept(name, values, t)
                continue
            rx.last_counter, rx.last_ok_s = c, t  # E2eReceiver.accept's in-sequence case
            if rx._chain is not None:
                rx._chain, rx._chain_len = None, 0
            stats["rx"] += 1
            latest[name] = (values, t)
            lock.release()
            if on_message is not None and (notify is None or name in notify):
                on_message(name, values, t)

    def poll(self, timeout_s: float = 0.0, limit: int = 100000) -> int:
        """Drain the bus (waiting up to ``timeout_s`` for the first frame); frames handled."""
        if self.threaded:
            self.check()
            return 0
        bus = self.keeper.bus if self.keeper else None
        if bus is None:
            return 0
        n = 0
        try:
            frames = None if timeout_s else bus.recv_all(limit)
            if frames is not None:  # drained in one call (the virtual interface), then handled
                self.handle_all(frames)
                return len(frames)
            msg = bus.recv(timeout_s) if timeout_s else bus.recv_now()
            while msg is not None and n < limit:
                self.handle(msg)
                n += 1
                msg = bus.recv_now()
        except can.CanError as e:
            self._bus_failed(e)
        return n

    # -- faults and the watchdog ----------------------------------------------------------------
    def _bus_failed(self, exc: BaseException) -> None:
        self.stats["bus_errors"] += 1
        if self.keeper is not None:
            self.keeper.fail(exc)
        self.reset_alive()

    def reset_alive(self) -> None:
        """Forget the receive counters (after a reconnect, or a replay restarting)."""
        with self._lock:
            for r in self.e2e.values():
                r.reset()

    def signal_valid(self, name: str, t_s: float | None = None) -> bool:
        """False while message ``name`` had too many bad frames in its window (E2E)."""
        if not self.e2e[name].bad_t:
            return True  # no bad frame in the window (read without the lock: a deque's length)
        with self._lock:
            return self.e2e[name].valid(self.clock() if t_s is None else t_s)

    def clean(self, names: tuple[str, ...]) -> bool:
        """True when none of the messages ``names`` had a bad frame in its window (each
        :meth:`signal_valid` then, read the same way, without the lock)."""
        if not self._had_bad:
            return True  # no receiver ever recorded a bad frame (handle and _accept say when one does)
        e2e = self.e2e
        for n in names:
            if e2e[n].bad_t:
                return False
        return True

    def last_counter(self, name: str) -> int | None:
        """The counter of the last accepted frame of ``name`` (None: none since start/reset)."""
        return self.e2e[name].last_counter

    def _start_notifier(self) -> None:
        keeper = self.keeper
        bus = keeper.bus if keeper is not None else None
        if keeper is None or bus is None:
            return
        self._notifier = can.Notifier(bus, [self._on_rx], timeout=0.1)
        self._generation = keeper.generation

    def _on_rx(self, msg: can.Message) -> None:
        self.handle(msg)

    def notifier_alive(self) -> bool:
        n = self._notifier
        return (
            n is not None
            and n.exception is None
            and all(r.is_alive() for r in n._readers if isinstance(r, threading.Thread))
        )

    def check(self) -> None:
        """Watchdog (threaded mode): restart a dead Notifier, follow a reopened bus."""
        keeper = self.keeper
        if not self.threaded or keeper is None:  # no bus (replay): no notifier to watch
            return
        n = self._notifier
        if n is not None and not self.notifier_alive():
            exc = n.exception
            self.report(f"notifier thread died: {type(exc).__name__}: {exc}" if exc else "notifier thread died")
            self._stop_notifier()
            if isinstance(exc, (can.CanError, OSError)):
                self._bus_failed(exc)
            self.stats["notifier_restarts"] += 1
        elif n is not None and self._generation != keeper.generation:
            self._stop_notifier()
        if self._notifier is None and keeper.bus is not None:
            self._start_notifier()

    def _stop_notifier(self) -> None:
        n, self._notifier = self._notifier, None
        if n is not None:
            n.stop(timeout=0.5)

    @property
    def counts(self) -> dict[str, int]:
        s = dict(self.stats)
        if self.keeper is not None:
            s["reconnects"] = self.keeper.reconnects
        return s

    def close(self) -> None:
        self._stop_notifier()
        if self.keeper is not None:
            self.keeper.close()
