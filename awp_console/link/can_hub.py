"""A small socketcand-protocol server: a CAN bus between processes on one machine, over TCP.

No vcan and no multicast here (docs/design.md section 5), so the console and the vehicle node both use
python-can's own ``socketcand`` client against this hub on 127.0.0.1; the same client reaches a
real socketcand daemon in front of ``can0``. Protocol (socketcand's rawmode, as that client
speaks it): server ``< hi >``; client ``< open CHANNEL >`` -> ``< ok >``; client ``< rawmode >`` ->
``< ok >``; then the client sends ``< send ID DLC B0 B1 ... >`` and receives
``< frame ID SECONDS.USECS HEXDATA >``. A frame goes to every other client on the same channel
(like a CAN controller, a client does not hear its own frames).
"""

from __future__ import annotations

import logging
import socket
import threading
import time

log = logging.getLogger(__name__)

JOIN_DELAY_S = 0.02  # the client reads "< ok >" with one recv(): keep frames off it for a moment


class _Client:
    def __init__(self, sock: socket.socket, addr: tuple):
        self.sock = sock
        self.addr = addr
        self.channel: str | None = None
        self.live_after = float("inf")  # monotonic time from which frames are forwarded
        self.lock = threading.Lock()

    def write(self, text: str) -> bool:
        try:
            with self.lock:
                self.sock.sendall(text.encode("ascii"))
            return True
        except OSError:
            return False


def _frame_text(command: str) -> str | None:
    """``send ID DLC B0 ...`` (one command, without brackets) -> ``< frame ... >``, or None."""
    parts = command.split()
    if len(parts) < 3 or parts[0] != "send":
        return None
    try:
        can_id = int(parts[1], 16)
        dlc = int(parts[2], 16)
        data = bytes(int(b, 16) for b in parts[3:3 + dlc])
    except ValueError:
        return None
    if len(data) != dlc or dlc > 8:
        return None
    ident = f"{can_id:08X}" if len(parts[1]) > 3 else f"{can_id:03X}"
    now = time.time()
    return f"< frame {ident} {int(now)}.{int((now % 1) * 1e6):06d} {data.hex().upper()} >"


class CanHub:
    """``CanHub(host, port).start()``; ``port=0`` picks a free port (see :attr:`port`)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 29536):
        self.host = host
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

    def start(self) -> "CanHub":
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
            try:
                c.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            c.sock.close()

    @property
    def clients(self) -> int:
        with self._lock:
            return len(self._clients)

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                sock, addr = self._server.accept()
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            c = _Client(sock, addr)
            with self._lock:
                self._clients.append(c)
            t = threading.Thread(target=self._serve, args=(c,), name=f"can-hub-{addr[1]}", daemon=True)
            t.start()

    def _serve(self, c: _Client) -> None:
        c.write("< hi >")
        buf = ""
        try:
            while not self._stop.is_set():
                try:
                    chunk = c.sock.recv(65536)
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
                    self._command(c, buf[start + 1:end].strip())
                    buf = buf[end + 1:]
        finally:
            with self._lock:
                if c in self._clients:
                    self._clients.remove(c)
            c.sock.close()

    def _command(self, c: _Client, cmd: str) -> None:
        if cmd.startswith("open "):
            c.channel = cmd[5:].strip()
            c.write("< ok >")
        elif cmd == "rawmode":
            c.write("< ok >")
            c.live_after = time.monotonic() + JOIN_DELAY_S
        elif cmd.startswith("send "):
            text = _frame_text(cmd)
            if text is None:
                self.rejected += 1
                return
            self.frames += 1
            now = time.monotonic()
            with self._lock:
                peers = [p for p in self._clients if p is not c and p.channel == c.channel and now >= p.live_after]
            for p in peers:
                p.write(text)
        else:
            self.rejected += 1  # (an "< error >" reply would read as an error frame at the client)
