"""Two processes on one bus through the socketcand-protocol hub; a dead server is survived."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import can
import pytest

from awp_console.config import load_machine
from awp_console.control.controller import OperatorCommand
from awp_console.link import ValveDemands, open_link, rig
from awp_console.link.can_hub import JOIN_DELAY_S, CanHub
from awp_console.link.codec import CanCodec
from awp_console.runtime import MachineLoop

M = load_machine("awp24")
CODEC = CanCodec()


def wait_for(cond, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def test_hub_forwards_to_every_other_client_not_back():
    hub = CanHub(port=0).start()
    a, b, c = (can.Bus(interface="socketcand", channel="awp", host="127.0.0.1", port=hub.port) for _ in range(3))
    other = can.Bus(interface="socketcand", channel="other", host="127.0.0.1", port=hub.port)
    try:
        time.sleep(0.05)
        sent = CODEC.encode_boom(0.25, 2.5, 1.0, 4)
        a.send(sent)
        for bus in (b, c):
            m = bus.recv(1.0)
            assert m is not None and m.arbitration_id == sent.arbitration_id and m.is_extended_id
            assert bytes(m.data) == bytes(sent.data)
        assert a.recv(0.1) is None and other.recv(0.1) is None  # not echoed, not on another channel
    finally:
        for bus in (a, b, c, other):
            bus.shutdown()
        hub.stop()


def test_two_process_loop_through_the_hub():
    hub = CanHub(port=0).start()
    proc = rig.start_vehicle(hub.port, seconds=120, output=True)
    link = open_link("can", M, interface="socketcand", channel="awp", port=hub.port)
    try:
        assert wait_for(lambda: link.stats["rx"] > 50 or proc.poll() is not None, 40), "vehicle sent nothing"
        loop = MachineLoop(M, link)
        start = link.read_sensors().l_ab_m.value
        lift = OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True)
        stops: list[tuple[str, ...]] = []
        holds: list[str] = []
        release = threading.Event()

        def operator():
            # the operator holds the stick: a command stamped every tick, as a joystick's stream
            # is (one command set once goes stale after the deadman's 0.5 s and holds motion);
            # after a held stop the stick is released for one tick and pushed again
            if release.is_set():
                release.clear()
                return loop.stamp(OperatorCommand("open_loop", (0.0, 0.0, 0.0, 0.0), enable=True))
            return loop.stamp(lift)

        def rearm(snap) -> None:
            # on this shared machine the vehicle process can really be late by more than the
            # stale horizon, and this loop can overrun: those are correct stops, latched or held;
            # re-arm like an operator would
            if snap.status is None:
                return
            if any(f.startswith("stale") for f in snap.status.faults):
                stops.append(snap.status.faults)
                loop.controller.reset()
            elif loop.controller.hold is not None and not release.is_set():
                holds.append(loop.controller.hold.text)
                release.set()

        loop.add_listener(rearm)
        loop.set_source(operator)
        loop.start()
        # lift extended on the other process's plant: wait for it, not for a fixed time
        # (a fresh-clone run on a slowed VM saw 7 stale stops in 30 s and no centimetre of lift)
        assert wait_for(lambda: link.read_sensors().l_ab_m.value > start + 0.01, 60), (
            f"lift did not extend ({len(stops)} stale stops, holds: {sorted(set(holds))})"
        )
        loop.stop()
        st = link.stats
        assert st["alive"] == 0 and st["malformed"] == 0 and st["checksum"] == 0 and st["bus_errors"] == 0
    finally:
        link.close()
        proc.terminate()
        out = proc.communicate(timeout=10)[0]
        hub.stop()
    assert "awp-console vehicle" in out


class RawClient:
    """A socketcand client on a bare socket: handshake, then send text; reads only if asked."""

    def __init__(self, port: int, read: bool):
        self.sock = socket.create_connection(("127.0.0.1", port))
        self._expect(b"< hi >")
        self.sock.sendall(b"< open awp >")
        self._expect(b"< ok >")
        self.sock.sendall(b"< rawmode >")
        self._expect(b"< ok >")
        self.received = 0
        self.arrived: dict[str, float] = {}  # frame id (hex text) -> monotonic time first seen
        if read:
            threading.Thread(target=self._drain, daemon=True).start()

    def _expect(self, text: bytes) -> None:
        buf = b""
        while text not in buf:
            buf += self.sock.recv(64)

    def _drain(self) -> None:
        tail = b""
        try:
            while chunk := self.sock.recv(65536):
                self.received += chunk.count(b"< frame")
                text, tail = tail + chunk, chunk[-64:]
                for part in text.split(b"< frame ")[1:]:
                    ident = part.split(b" ", 1)[0].decode("ascii", "replace")
                    self.arrived.setdefault(ident, time.monotonic())
        except OSError:
            pass

    def send(self, text: bytes) -> None:
        self.sock.sendall(text)

    def close(self) -> None:
        self.sock.close()


FLOOD_FRAME = b"< send 1CFFFF01 8 DE AD BE EF 00 11 22 33 >"


def test_a_client_that_connects_and_never_reads_blocks_nobody(caplog):
    """It fills its own queue and socket (its frames are dropped and counted), is disconnected
    after ``stuck_s`` and logged; the others keep their traffic all along."""
    hub = CanHub(port=0, bus_fps=50000, stuck_s=0.5).start()
    stuck = RawClient(hub.port, read=False)
    sender = RawClient(hub.port, read=True)
    listener = RawClient(hub.port, read=True)
    other = RawClient(hub.port, read=True)  # another node (a sender's own frames stay in its order)
    try:
        assert wait_for(lambda: hub.clients == 4, 5)
        time.sleep(JOIN_DELAY_S * 2)  # the join delay (frames are held off a new client)
        for _ in range(40):  # 20000 frames: far more than the stuck client's socket buffers hold
            sender.send(FLOOD_FRAME * 500)
        assert wait_for(lambda: hub.disconnected == 1, 10), hub.client_stats()
        assert hub.clients == 3 and hub.dropped > 0
        assert any("took no data" in r.getMessage() and "disconnected" in r.getMessage() for r in caplog.records)
        assert listener.received > 1000  # it got the flood meanwhile
        # the others never waited: a fresh frame still goes through at once
        sent = CODEC.encode_boom(0.25, 2.5, 1.0, 4)
        ident = f"{sent.arbitration_id:08X}"
        t0 = time.monotonic()
        other.send(f"< send {ident} 8 {' '.join(f'{b:02X}' for b in sent.data)} >".encode())
        assert wait_for(lambda: ident in listener.arrived, 2.0)
        assert listener.arrived[ident] - t0 < 0.5
    finally:
        listener.close()
        other.close()
        sender.close()
        stuck.close()
        hub.stop()


def test_a_low_priority_flood_does_not_delay_the_valve_command():
    """37k frames/s of a priority-7 id through the hub while one node sends ValveCommand at its
    cycle: every command arrives, in a few ms (hub stamp to reception); the flood is paced and
    dropped, counted."""
    import logging

    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
    hub = CanHub(port=0).start()
    ecu = RawClient(hub.port, read=True)  # sends ValveCommand, reads (and drops) what it hears
    valve = can.Bus(interface="socketcand", channel="awp", host="127.0.0.1", port=hub.port, tcp_tune=True)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    flooder = subprocess.Popen(
        [sys.executable, "-m", "awp_console.bench.can", "flood", str(hub.port), "37000", "30"],
        cwd=root,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    cmd_id = CODEC.message("ValveCommand").frame_id & 0x1FFFFFFF
    lat: list[float] = []
    flood = [0]
    stop = threading.Event()

    def receive() -> None:
        while not stop.is_set():
            m = valve.recv(0.1)
            if m is None:
                continue
            if m.arbitration_id & 0x1FFFFFFF == cmd_id:
                lat.append(time.time() - m.timestamp)
            else:
                flood[0] += 1

    rx = threading.Thread(target=receive, daemon=True)
    rx.start()
    try:
        assert wait_for(lambda: hub.frames > 20000, 20), "the flood did not start"
        for i in range(200):  # 2 s of ValveCommand at its 10 ms cycle
            m = CODEC.encode_demands(ValveDemands(0.0, 1e-4, 0.0, 0.0), i)
            ecu.send(f"< send {m.arbitration_id:08X} 8 {' '.join(f'{b:02X}' for b in m.data)} >".encode())
            time.sleep(0.01)
        assert wait_for(lambda: len(lat) >= 200, 5), f"{len(lat)} of 200 commands arrived"
    finally:
        stop.set()
        flooder.kill()
        flooder.wait(timeout=10)
        rx.join(timeout=2)
        ecu.close()
        valve.shutdown()
        hub.stop()
    lat.sort()
    p99_ms = lat[int(0.99 * len(lat))] * 1e3
    print(
        f"\nunder a 37k frames/s flood: ValveCommand p50 {lat[len(lat) // 2] * 1e3:.1f} ms, p99 {p99_ms:.1f} ms; "
        f"flood frames delivered {flood[0]}, dropped by the hub {hub.dropped}"
    )
    assert len(lat) == 200
    assert p99_ms < 50.0
    assert flood[0] > 1000  # the flood really reached the receiver, paced


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # the Notifier's death
def test_dead_socketcand_server_is_detected_and_the_link_reconnects():
    hub = CanHub(port=0).start()
    port = hub.port
    link = open_link("can", M, interface="socketcand", channel="awp", port=port)
    peer = can.Bus(interface="socketcand", channel="awp", host="127.0.0.1", port=port)
    try:
        time.sleep(0.05)
        peer.send(CODEC.encode_boom(0.1, 2.5, 1.0, 0))
        assert wait_for(lambda: link.stats["rx"] == 1, 2)
        hub.stop()
        peer.shutdown()
        t0 = time.monotonic()
        assert wait_for(lambda: (link.advance(0.01), link.stats["bus_errors"] >= 1)[1], 3)
        detect_s = time.monotonic() - t0
        for _ in range(5):  # the loop keeps calling: sends are dropped, nothing raises
            link.send_demands(ValveDemands())
            link.advance(0.01)
        assert link.stats["tx_dropped"] >= 1
        hub = CanHub(port=port).start()  # the server comes back
        assert wait_for(lambda: (link.advance(0.01), link.stats["reconnects"] >= 1)[1], 10)
        link.advance(0.01)
        peer = can.Bus(interface="socketcand", channel="awp", host="127.0.0.1", port=port)
        time.sleep(0.05)
        peer.send(CODEC.encode_boom(0.2, 2.6, 1.0, 5))
        peer.send(CODEC.encode_basket(0.0, 0))
        assert wait_for(lambda: (link.advance(0.0), link.stats["rx"] >= 3)[1], 3)
        assert link.read_sensors().l_ab_m.value == pytest.approx(2.6)
        assert detect_s < 1.0
        assert any("bus error" in t for _, t in link.events) and any("reopened" in t for _, t in link.events)
    finally:
        link.close()
        peer.shutdown()
        hub.stop()


def test_a_frame_forwarded_to_a_peer_closed_meanwhile_raises_nothing():
    """A peer's socket closed by its own thread while another client's frame is forwarded to it
    (its fd is then -1: select raised ValueError and killed the sender's receive thread, seen
    once in a CI run): the frame is dropped for it, and its threads close it."""
    from awp_console.link.can_hub import _Client

    a, b = socket.socketpair()
    try:
        peer = _Client(a, ("127.0.0.1", 1), queue_frames=8, bus_fps=1000.0)
        assert peer.try_direct("< frame 123 0.0 11 >")  # an open socket takes it
        assert b.recv(100) == b"< frame 123 0.0 11 >"
        a.close()
        assert peer.try_direct("< frame 123 0.0 22 >")  # closed meanwhile: dropped, no exception
    finally:
        a.close()
        b.close()


def test_a_peer_that_fails_is_closed_and_the_sender_and_the_others_go_on(caplog, monkeypatch):
    """Any exception forwarding to one peer closes that peer (logged); the sender keeps its
    connection and the other peers get the frame."""
    from awp_console.link import can_hub

    hub = CanHub(port=0).start()
    socks = []
    try:
        for _ in range(3):
            s = socket.create_connection(("127.0.0.1", hub.port), timeout=5)
            socks.append(s)
            assert s.recv(100).startswith(b"< hi >")
            s.sendall(b"< open can0 >< rawmode >")
        time.sleep(JOIN_DELAY_S + 0.2)
        for s in socks:
            s.recv(100)  # "< ok >< ok >"
        with hub._lock:
            bad = next(c for c in hub._clients if c.sock.getpeername() == socks[1].getsockname())
        broken = can_hub._Client.try_direct

        def try_direct(self, text):
            if self is bad:
                raise RuntimeError("broken peer")
            return broken(self, text)

        monkeypatch.setattr(can_hub._Client, "try_direct", try_direct)
        socks[0].sendall(b"< send 123 1 aa >")
        assert b"< frame 123" in socks[2].recv(100)
        assert wait_for(lambda: bad.closed, 5)
        assert any("forwarding to" in r.getMessage() and r.exc_info is not None for r in caplog.records)
        socks[0].sendall(b"< send 124 1 bb >")  # the sender's connection is still served
        assert b"< frame 124" in socks[2].recv(100)
    finally:
        for s in socks:
            s.close()
        hub.stop()
