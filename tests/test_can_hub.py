"""Two processes on one bus through the socketcand-protocol hub; a dead server is survived."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import can
import pytest

from awp_console.config import load_machine
from awp_console.control.controller import OperatorCommand
from awp_console.link import ValveDemands, open_link
from awp_console.link.can_hub import CanHub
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
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "awp_console", "vehicle", "--interface", "socketcand",
                             "--port", str(hub.port), "--seconds", "60", "--step", "0.005"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    link = open_link("can", M, interface="socketcand", channel="awp", port=hub.port)
    try:
        assert wait_for(lambda: link.stats["rx"] > 50 or proc.poll() is not None, 40), "vehicle sent nothing"
        loop = MachineLoop(M, link)
        start = link.read_sensors().l_ab_m.value
        loop.start()
        loop.set_command(OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True))
        time.sleep(1.5)
        loop.stop()
        end = link.read_sensors().l_ab_m.value
        assert end > start + 0.01  # lift extended on the other process's plant
        st = link.stats
        assert st["alive"] == 0 and st["malformed"] == 0 and st["bus_errors"] == 0
    finally:
        link.close()
        proc.terminate()
        out = proc.communicate(timeout=10)[0]
        hub.stop()
    assert "awp-console vehicle" in out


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
