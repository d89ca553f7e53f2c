"""Opening python-can buses, and a guard that detects a dead bus and reopens it.

:class:`GuardedBus` wraps any python-can bus. It turns the socketcand client's silent failure (its
``recv`` returns None at once, forever, when the server has gone: docs/design.md section 5) into a
:class:`BusDead` exception, so a Notifier thread or a polling loop sees a real error.
:class:`BusKeeper` owns the guarded bus, counts errors and reopens it: at once for ``virtual``, in a
background thread otherwise (the socketcand client retries its connect for 10 s, which must not
stall the control loop). While the bus is down, sends are dropped (and counted) and receives
return nothing, so a caller's staleness checks take over.

:func:`resolve_bus_config` fills a bus configuration the way ``can.Bus`` does (python-can's
``~/.canrc`` / ``can.conf``, ``CAN_INTERFACE``, ``CAN_CHANNEL``, ``CAN_BITRATE``, ``CAN_CONFIG``),
what is given winning, and only then the project's defaults (the local hub), so a user's own
python-can set-up works while the link still knows the concrete interface it reopens.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import can
from can.interfaces.virtual import VirtualBus

from awp_console.errors import InputError, LinkError
from awp_console.link.frames import copy_frame

log = logging.getLogger(__name__)

HUB_HOST = "127.0.0.1"
HUB_PORT = 29536  # socketcand's default port
SPIN_LIMIT = 50  # consecutive instant empty receives (with a timeout) that mean a dead client


class BusDead(can.CanOperationError):
    """The underlying bus stopped working (server gone, bus closed)."""


def bus_config(interface: str, channel: str, bitrate: int | None, options: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments for ``can.Bus``; fills socketcand's host/port with the local hub's."""
    cfg: dict[str, Any] = {"interface": interface, "channel": channel, **options}
    if bitrate is not None:
        cfg["bitrate"] = bitrate
    if interface == "socketcand":
        cfg.setdefault("host", HUB_HOST)
        cfg.setdefault("port", HUB_PORT)
        cfg.setdefault("tcp_tune", True)
    if interface == "virtual":
        cfg.setdefault("preserve_timestamps", True)  # logs carry link time, not wall time
    return cfg


DEFAULT_INTERFACE = "socketcand"
DEFAULT_CHANNEL = "awp"


def resolve_bus_config(
    given: dict[str, Any], *, interface: str = DEFAULT_INTERFACE, channel: str = DEFAULT_CHANNEL
) -> dict[str, Any]:
    """``given`` (None values dropped) merged with python-can's configuration sources; then the
    defaults ``interface``/``channel`` for what none of them names. Raises InputError (one line)
    on an unknown interface or a bad value in a python-can config source."""
    given = {k: v for k, v in given.items() if v is not None}
    try:
        sources = (given, can.rc, can.util.load_environment_config(), can.util.load_file_config())
        if not any(src.get("interface") or src.get("bustype") for src in sources):
            given["interface"] = interface
        cfg = dict(can.util.load_config(config=given))
    except (can.CanInterfaceNotImplementedError, ValueError, TypeError) as e:
        raise InputError(f"CAN bus configuration (options, CAN_* environment, ~/.canrc): {e}") from None
    if cfg.get("channel") is None:
        cfg["channel"] = channel
    return cfg


def full_bus_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """A resolved configuration (:func:`resolve_bus_config`) with the project's bus defaults."""
    rest = dict(cfg)
    interface, channel, bitrate = rest.pop("interface"), rest.pop("channel"), rest.pop("bitrate", None)
    return bus_config(interface, channel, bitrate, rest)


def open_bus(cfg: dict[str, Any]) -> can.BusABC:
    if cfg.get("interface") == "socketcand":
        # its client logs a WARNING for every frame split across two TCP reads: normal, not news
        logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
    try:
        return can.Bus(**cfg)
    except (can.CanError, OSError, TimeoutError, ValueError, ImportError) as e:
        where = f"{cfg.get('interface')}:{cfg.get('channel')}"
        if cfg.get("interface") == "socketcand":
            where += f" at {cfg['host']}:{cfg['port']} (is `awp-console can-hub` running?)"
        raise LinkError(f"cannot open CAN bus {where}: {e}") from e


#: what :class:`GuardedBus` uses of python-can's VirtualBus for its fast path
_VIRTUAL_ATTRS = ("channel", "channel_id", "queue", "receive_own_messages", "preserve_timestamps", "_check_if_open")


def _put(q: queue.Queue[can.Message], msg: can.Message, timeout: float | None) -> bool:
    """``q.put(msg, block=True, timeout=timeout)``; False if the queue stayed full. An unbounded
    queue (the virtual channel's default) cannot be full: the frame is appended under the queue's
    lock and a receiver waits to be woken only if one is waiting (``Queue.put`` notifies always)."""
    if q.maxsize > 0:
        try:
            q.put(msg, block=True, timeout=timeout)
        except queue.Full:
            return False
        return True
    _append(q, (msg,))
    return True


def _append(q: queue.Queue[can.Message], msgs: Sequence[can.Message]) -> None:
    """``msgs`` onto unbounded queue ``q`` under its lock, waking its receiver if it waits."""
    with q.mutex:
        q.queue.extend(msgs)
        q.unfinished_tasks += len(msgs)
        if q.not_empty._waiters:  # type: ignore[attr-defined]
            q.not_empty.notify()


class GuardedBus(can.BusABC):
    """A pass-through bus that raises :class:`BusDead` when the inner bus only spins.

    On python-can's ``virtual`` interface it sends and drains the channel's queues itself, as
    ``VirtualBus.send`` / ``recv(0)`` do (each other bus on the channel gets its own copy, stamped,
    ``is_rx`` set; a full queue is an error), minus deepcopy, BusABC's timing loop and, for the
    channel's unbounded queues, ``Queue``'s locking round trips (:func:`_put`): the lockstep rig's
    per-frame cost. :meth:`send_owned` hands the sender's frame itself to the last recipient."""

    def __init__(self, inner: can.BusABC):
        self.inner = inner
        self._spins = 0
        super().__init__(channel=inner.channel_info, can_filters=inner.filters)  # keep the inner filters
        self.channel_info = f"guarded {inner.channel_info}"
        self._virtual = isinstance(inner, VirtualBus) and all(hasattr(inner, a) for a in _VIRTUAL_ATTRS)
        if self._virtual:
            q = inner.queue  # type: ignore[attr-defined]
            self._virtual = hasattr(q, "queue") and hasattr(q.not_empty, "_waiters")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        # call the inner _recv_internal directly: BusABC.recv would hide the spin inside its own
        # wait-until-timeout loop (a dead socketcand client returns at once, every time)
        t0 = time.perf_counter()
        msg, filtered = self.inner._recv_internal(timeout)
        dropped = False
        while msg is not None and not filtered and not self._matches_filters(msg):
            dropped = True  # kept out by can_filters: read on, so a polling drain does not stop here
            msg, filtered = self.inner._recv_internal(0.0)
        if msg is not None:
            self._spins = 0
            return msg, True
        if not dropped and timeout is not None and timeout >= 0.005 and time.perf_counter() - t0 < 0.1 * timeout:
            self._spins += 1
            if self._spins >= SPIN_LIMIT:
                raise BusDead(
                    f"{self.inner.channel_info}: receive returns at once with nothing "
                    f"({self._spins} times): server gone"
                )
        return None, True

    def recv_now(self) -> can.Message | None:
        """``recv(0.0)``: a frame already waiting (and passing the filters), or None."""
        if not self._virtual:
            return self.recv(0.0)
        inner = self.inner
        inner._check_if_open()  # type: ignore[attr-defined]
        q = inner.queue  # type: ignore[attr-defined]
        pop = q.queue.popleft  # this bus is the queue's one consumer; a deque pops atomically
        filters = self.filters
        while True:
            try:
                msg: can.Message = pop()
            except IndexError:
                return None
            if q.maxsize > 0:
                with q.mutex:
                    q.not_full.notify()  # a sender blocked on a full queue
            if not filters or self._matches_filters(msg):
                self._spins = 0
                return msg

    def recv_all(self, limit: int) -> list[can.Message] | None:
        """The frames already waiting (at most ``limit``) that pass the filters, in order, in one
        call; None where that is not the ``virtual`` interface's unbounded queue (:meth:`recv_now`)."""
        if not self._virtual:
            return None
        inner: Any = self.inner
        inner._check_if_open()
        q = inner.queue
        if q.maxsize > 0:
            return None
        dq, filters = q.queue, self.filters
        pop = dq.popleft  # this bus is the queue's one consumer: what is there now can be popped
        if not filters:
            out: list[can.Message] = [pop() for _ in range(min(len(dq), limit))]
        else:
            out = []
            while len(out) < limit and dq:
                msg: can.Message = pop()
                if self._matches_filters(msg):
                    out.append(msg)
        if out:
            self._spins = 0
        return out

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._send(msg, timeout, owned=False)

    def send_owned_all(self, msgs: list[can.Message]) -> bool:
        """:meth:`send_owned` of every frame of ``msgs``, in order, the channel's queues each
        locked once; False (nothing sent) where that cannot be done in one go: not the
        ``virtual`` interface, the bus closed, a bounded queue (the caller sends one by one)."""
        if not self._virtual:
            return False
        inner: Any = self.inner
        try:
            inner._check_if_open()
        except can.CanError:
            return False
        own, to_own = inner.queue, inner.receive_own_messages
        to = []
        for q in inner.channel:
            if q is not own or to_own:
                if q.maxsize > 0:
                    return False
                to.append(q)
        if not inner.preserve_timestamps:
            for m in msgs:
                m.timestamp = time.time()  # one stamp a frame, every recipient's
        channel_id, last = inner.channel_id, len(to) - 1
        for i, bus_queue in enumerate(to):
            copies = msgs if i == last else [copy_frame(m) for m in msgs]
            rx = bus_queue is not own
            for c in copies:
                c.channel = channel_id
                c.is_rx = rx
            _append(bus_queue, copies)
        return True

    def send_owned(self, msg: can.Message) -> None:
        """:meth:`send` of a frame the caller gives up (it keeps no reference and never changes
        it again): on the ``virtual`` interface the last recipient gets ``msg`` itself, any other
        a copy, so no two buses share a frame object."""
        self._send(msg, None, owned=True)

    def _send(self, msg: can.Message, timeout: float | None, owned: bool) -> None:
        if not self._virtual:
            self.inner.send(msg, timeout)
            return
        inner: Any = self.inner
        inner._check_if_open()
        timestamp = msg.timestamp if inner.preserve_timestamps else time.time()
        own = inner.queue
        to = [q for q in inner.channel if q is not own or inner.receive_own_messages]
        all_sent = True
        for i, bus_queue in enumerate(to):
            copy = msg if owned and i == len(to) - 1 else copy_frame(msg)
            copy.timestamp = timestamp
            copy.channel = inner.channel_id
            copy.is_rx = bus_queue is not own
            if not _put(bus_queue, copy, timeout):
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def shutdown(self) -> None:
        super().shutdown()
        try:
            self.inner.shutdown()
        except Exception:  # noqa: BLE001 - a dead bus may fail to close
            pass


class BusKeeper:
    """Owns a guarded bus; ``fail(exc)`` reports an error and reopens the bus."""

    def __init__(self, cfg: dict[str, Any], on_event: Callable[[str], None]):
        self.cfg = cfg
        self._on_event = on_event
        self.bus: GuardedBus | None = GuardedBus(open_bus(cfg))
        self.errors = 0
        self.reconnects = 0
        self._reopening = False
        self._closed = False
        self._lock = threading.Lock()
        self.generation = 0  # bumps on every reopen (a Notifier must follow)

    @property
    def up(self) -> bool:
        return self.bus is not None

    def fail(self, exc: BaseException) -> None:
        """Record a bus error and reopen the bus (idempotent while a reopen is pending)."""
        with self._lock:
            self.errors += 1
            if self._reopening or self._closed:
                return
            self._reopening = True
            old, self.bus = self.bus, None
        self._on_event(f"bus error on {self.cfg['interface']}:{self.cfg['channel']}: {exc}")
        if old is not None:
            old.shutdown()
        if self.cfg["interface"] == "virtual":
            self._reopen()
        else:
            threading.Thread(target=self._reopen, name="can-reopen", daemon=True).start()

    def _reopen(self) -> None:
        delay = 0.05
        while not self._closed:
            try:
                bus = GuardedBus(open_bus(self.cfg))
            except LinkError as e:
                log.debug("reopen failed: %s", e)
                time.sleep(delay)
                delay = min(delay * 2, 1.0)
                continue
            with self._lock:
                if self._closed:
                    bus.shutdown()
                    return
                self.bus = bus
                self.reconnects += 1
                self.generation += 1
                self._reopening = False
            self._on_event(f"bus {self.cfg['interface']}:{self.cfg['channel']} reopened")
            return

    def close(self) -> None:
        with self._lock:
            self._closed = True
            bus, self.bus = self.bus, None
        if bus is not None:
            bus.shutdown()
