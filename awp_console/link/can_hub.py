"""A small socketcand-protocol server: a CAN bus between processes on one machine, over TCP.

No vcan and no multicast here (docs/design.md section 5), so the console and the vehicle node both use
python-can's own ``socketcand`` client against this hub on 127.0.0.1; the same client reaches a
real socketcand daemon in front of ``can0``. Protocol (socketcand's rawmode, as that client
speaks it): server ``< hi >``; client ``< open CHANNEL >`` -> ``< ok >``; client ``< rawmode >`` ->
``< ok >``; then the client sends ``< send ID DLC B0 B1 ... >`` and receives
``< frame ID SECONDS.USECS HEXDATA >`` (the time the frame entered the hub, this host's wall
clock). A frame goes to every other client on the same channel (like a CAN controller, a client
does not hear its own frames).

Like a real bus, the hub has a capacity and an arbitration order, and no client can hold up the
others:

- each client has its own writer thread and a bounded send queue (:data:`QUEUE_FRAMES`) ordered
  like CAN arbitration: the lowest identifier first (J1939: priority, then PGN), first in first
  out within one identifier. When it is full, the oldest frame of the highest identifier is dropped
  and counted, so a flood of a low-priority id never delays the valve command or the sensors.
- what the hub sends each client is paced to :data:`BUS_FPS` frames/s, about what a 250 kbit/s
  J1939 bus carries (29-bit ids, 8 data bytes); the kernel's socket buffers stay nearly empty,
  so the order above is the order the client sees. A sender is read no faster than that either
  (TCP back-pressure: a babbling node cannot take the hub's CPU).
- a client whose socket takes no data for ``stuck_s`` (it stopped reading) is disconnected, and
  that is logged; the others never wait for it.

:meth:`CanHub.client_stats` gives per-client counters (sent, dropped, queued); :attr:`dropped`
and :attr:`disconnected` the totals.
"""

from __future__ import annotations

import logging
import select
import socket
import threading
import time
from collections import deque
from typing import TypedDict

log = logging.getLogger(__name__)

JOIN_DELAY_S = 0.02  # the client reads "< ok >" with one recv(): keep frames off it for a moment
QUEUE_FRAMES = 1024  # per client
BUS_FPS = 2000.0  # frames/s per client and direction (a 250 kbit/s J1939 bus, extended 8-byte frames)
SLICE_S = 0.002  # the writer's pacing slice
BURST_S = 0.02  # frames saved up while idle, as seconds of BUS_FPS
STUCK_S = 2.0  # no data taken for this long: the client is disconnected
IO_TIMEOUT_S = 0.25
SNDBUF_BYTES = 16384  # small kernel buffer: queued frames wait in priority order, not FIFO


class _Outbox:
    """Bounded send queue in CAN arbitration order (lowest id first, FIFO per id)."""

    def __init__(self, limit: int):
        self.limit = limit
        self._by_id: dict[int, deque[str]] = {}
        self.size = 0
        self.dropped = 0

    def put(self, can_id: int, text: str) -> None:
        q = self._by_id.get(can_id)
        if q is None:
            q = self._by_id[can_id] = deque()
        q.append(text)
        self.size += 1
        if self.size > self.limit:  # drop the oldest frame of the lowest priority
            worst = max(i for i, d in self._by_id.items() if d)
            self._by_id[worst].popleft()
            self.size -= 1
            self.dropped += 1

    def take(self, n: int) -> list[str]:
        out: list[str] = []
        for can_id in sorted(self._by_id):
            q = self._by_id[can_id]
            while q and len(out) < n:
                out.append(q.popleft())
            if len(out) >= n:
                break
        self.size -= len(out)
        return out


class ClientStats(TypedDict):
    """One client's counters (:meth:`CanHub.client_stats`)."""

    addr: str  # host:port
    channel: str | None
    sent: int
    dropped: int
    queued: int


class _Client:
    def __init__(self, sock: socket.socket, addr: tuple[str, int], queue_frames: int, bus_fps: float):
        self.sock = sock
        self.addr = addr
        self.channel: str | None = None
        self.live_after = float("inf")  # monotonic time from which frames are forwarded
        self.lock = threading.Lock()  # one writer on the socket at a time
        self.cond = threading.Condition()  # guards the outbox
        self.outbox = _Outbox(queue_frames)
        self.sent = 0
        self.closed = False
        self.partial = b""  # the unsent tail of a direct send (written before anything else)
        self.bus_fps = bus_fps
        self._tokens = bus_fps * BURST_S  # frames this client's link may carry now (pacing)
        self._t_tokens = time.monotonic()

    def tokens(self) -> float:
        """Refill and return the pacing budget (call with ``cond`` held)."""
        now = time.monotonic()
        self._tokens = min(self._tokens + (now - self._t_tokens) * self.bus_fps, self.bus_fps * BURST_S)
        self._t_tokens = now
        return self._tokens

    def write(self, text: str) -> bool:
        try:
            with self.lock:
                self.sock.sendall(text.encode("ascii"))
            return True
        except OSError:
            return False

    def enqueue(self, can_id: int, text: str) -> None:
        with self.cond:
            self.outbox.put(can_id, text)
            self.cond.notify()

    def try_direct(self, text: str) -> bool:
        """Send ``text`` now if nothing is queued and the socket takes all of it without waiting."""
        if self.outbox.size or not self.lock.acquire(blocking=False):
            return False
        try:
            with self.cond:
                if self.outbox.size or self.partial or self.tokens() < 1.0:
                    return False
                self._tokens -= 1.0
            data = text.encode("ascii")
            try:
                # a socket with a timeout waits for room before sending: only send if there is room
                if not select.select((), (self.sock,), (), 0)[1]:
                    self._tokens += 1.0
                    return False
                n = self.sock.send(data, socket.MSG_DONTWAIT)
            except (TimeoutError, BlockingIOError, InterruptedError):
                return False
            except (OSError, ValueError):  # (ValueError: closed meanwhile by its own thread, fd -1)
                return True  # the writer or reader notices the dead socket and closes the client
            if n < len(data):  # the kernel took part: the rest goes first, ahead of the queue
                self.partial = data[n:]
                with self.cond:
                    self.cond.notify()
            self.sent += 1
            return True
        finally:
            self.lock.release()

    def stats(self) -> ClientStats:
        with self.cond:
            return {
                "addr": f"{self.addr[0]}:{self.addr[1]}",
                "channel": self.channel,
                "sent": self.sent,
                "dropped": self.outbox.dropped,
                "queued": self.outbox.size,
            }


def _parse_send(command: str) -> tuple[int, str] | None:
    """``send ID DLC B0 ...`` (one command, without brackets) -> (id, ``< frame ... >``), or None."""
    parts = command.split()
    if len(parts) < 3 or parts[0] != "send":
        return None
    try:
        can_id = int(parts[1], 16)
        dlc = int(parts[2], 16)
        data = bytes(int(b, 16) for b in parts[3 : 3 + dlc])
    except ValueError:
        return None
    if len(data) != dlc or dlc > 8:
        return None
    ident = f"{can_id:08X}" if len(parts[1]) > 3 else f"{can_id:03X}"
    now = time.time()
    return can_id, f"< frame {ident} {int(now)}.{int((now % 1) * 1e6):06d} {data.hex().upper()} >"


def _frame_text(command: str) -> str | None:
    parsed = _parse_send(command)
    return parsed[1] if parsed else None


class CanHub:
    """``CanHub(host, port).start()``; ``port=0`` picks a free port (see :attr:`port`)."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 29536,
        *,
        bus_fps: float = BUS_FPS,
        queue_frames: int = QUEUE_FRAMES,
        stuck_s: float = STUCK_S,
    ):
        self.host = host
        self.bus_fps = bus_fps
        self.queue_frames = queue_frames
        self.stuck_s = stuck_s
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind((host, port))
        self._server.listen(16)
        self.port = self._server.getsockname()[1]
        self._clients: list[_Client] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.frames = 0  # frames forwarded (counted once per sent frame)
        self.rejected = 0  # commands it could not parse
        self.disconnected = 0  # clients dropped for not reading
        self._dropped_gone = 0  # drops of clients that have left

    def start(self) -> CanHub:
        t = threading.Thread(target=self._accept_loop, name="can-hub-accept", daemon=True)
        t.start()
        self._threads.append(t)
        return self

    def serve_forever(self) -> None:
        self.start()
        try:
            while not self._stop.wait(0.5):
                pass
        finally:
            self.stop()

    def stop(self) -> None:
        self._stop.set()
        try:  # shutdown wakes the thread blocked in accept(), so the port is free at once
            self._server.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._server.close()
        for t in self._threads:
            t.join(timeout=1.0)
        with self._lock:
            clients, self._clients = self._clients, []
        for c in clients:
            self._close_client(c)

    @property
    def clients(self) -> int:
        with self._lock:
            return len(self._clients)

    @property
    def dropped(self) -> int:
        """Frames dropped from full send queues (all clients, also those gone)."""
        with self._lock:
            return self._dropped_gone + sum(c.outbox.dropped for c in self._clients)

    def client_stats(self) -> list[ClientStats]:
        with self._lock:
            clients = list(self._clients)
        return [c.stats() for c in clients]

    # -- threads ------------------------------------------------------------------------------------
    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                sock, addr = self._server.accept()
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SNDBUF_BYTES)
            sock.settimeout(IO_TIMEOUT_S)  # both threads wake up now and then (stop, stuck checks)
            c = _Client(sock, addr, self.queue_frames, self.bus_fps)
            with self._lock:
                self._clients.append(c)
            for target, kind in ((self._serve, "rx"), (self._writer, "tx")):
                threading.Thread(target=target, args=(c,), name=f"can-hub-{kind}-{addr[1]}", daemon=True).start()

    def _close_client(self, c: _Client) -> None:
        with self._lock:
            if c in self._clients:
                self._clients.remove(c)
                self._dropped_gone += c.outbox.dropped + c.outbox.size  # what it never got
        with c.cond:
            c.closed = True
            c.cond.notify_all()
        try:
            c.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        c.sock.close()

    def _serve(self, c: _Client) -> None:
        """Read one client's commands, no faster than the bus carries (back-pressure)."""
        c.write("< hi >")
        buf = ""
        tokens, last = self.bus_fps * BURST_S, time.monotonic()
        try:
            while not self._stop.is_set() and not c.closed:
                try:
                    chunk = c.sock.recv(4096)
                except TimeoutError:
                    continue
                except OSError:
                    break
                if not chunk:
                    break
                buf += chunk.decode("ascii", errors="replace")
                while True:
                    start, end = buf.find("<"), buf.find(">")
                    if start < 0 or end < 0:
                        if start < 0:
                            buf = ""
                        break
                    if end < start:  # junk before a command
                        buf = buf[start:]
                        continue
                    if self._command(c, buf[start + 1 : end].strip()):
                        tokens -= 1.0
                    buf = buf[end + 1 :]
                now = time.monotonic()
                tokens = min(tokens + (now - last) * self.bus_fps, self.bus_fps * BURST_S)
                last = now
                if tokens < 0:
                    time.sleep(-tokens / self.bus_fps)
        finally:
            self._close_client(c)

    def _writer(self, c: _Client) -> None:
        """Send one client its queue in arbitration order, paced to the bus rate."""
        while not self._stop.is_set():
            with c.cond:
                while not c.outbox.size and not c.partial and not c.closed and not self._stop.is_set():
                    c.cond.wait(0.5)
                if c.closed or self._stop.is_set():
                    return
                n = int(c.tokens())
                batch = c.outbox.take(n) if n >= 1 else []
                c._tokens -= len(batch)
            with c.lock:
                partial, c.partial = c.partial, b""
            if not batch and not partial:
                time.sleep(SLICE_S)
                continue
            if not self._send_or_drop(c, partial + "".join(batch).encode("ascii")):
                return
            c.sent += len(batch)

    def _send_or_drop(self, c: _Client, data: bytes) -> bool:
        """Write ``data``; a client that takes nothing for ``stuck_s`` is disconnected (logged)."""
        deadline = time.monotonic() + self.stuck_s
        view: memoryview | None = memoryview(data)
        with c.lock:
            while view and not self._stop.is_set():
                try:
                    n = c.sock.send(view)
                    view = view[n:]
                    deadline = time.monotonic() + self.stuck_s  # progress: the client reads
                except (TimeoutError, BlockingIOError):
                    if time.monotonic() >= deadline:
                        break
                except OSError:
                    view = None
                    break
        if view is None or self._stop.is_set():
            self._close_client(c)
            return False
        if view:
            self.disconnected += 1
            log.warning(
                "can-hub: client %s:%s on channel %s took no data for %.1f s: disconnected "
                "(%d frames dropped, %d still queued)",
                c.addr[0],
                c.addr[1],
                c.channel,
                self.stuck_s,
                c.outbox.dropped,
                c.outbox.size,
            )
            self._close_client(c)
            return False
        return True

    def _command(self, c: _Client, cmd: str) -> bool:
        """Handle one command; True if it was a frame (it counts against the sender's rate)."""
        if cmd.startswith("open "):
            c.channel = cmd[5:].strip()
            c.write("< ok >")
        elif cmd == "rawmode":
            c.write("< ok >")
            c.live_after = time.monotonic() + JOIN_DELAY_S
        elif cmd.startswith("send "):
            parsed = _parse_send(cmd)
            if parsed is None:
                self.rejected += 1
                return False
            self.frames += 1
            can_id, text = parsed
            now = time.monotonic()
            with self._lock:
                peers = [p for p in self._clients if p is not c and p.channel == c.channel and now >= p.live_after]
            prio = can_id & 0x1FFFFFFF  # arbitration on the 29 id bits (a DBC's bit 31 flags "extended")
            for p in peers:
                try:
                    if not p.try_direct(text):
                        p.enqueue(prio, text)
                except Exception:  # noqa: BLE001 - one peer's failure is its own: it is closed, the sender goes on
                    log.exception("can hub: forwarding to %s:%s failed; closing it", *p.addr[:2])
                    self._close_client(p)
            return True
        else:
            self.rejected += 1  # (an "< error >" reply would read as an error frame at the client)
        return False
