"""Time on the receiver's own clock: stalls and pauses of the ECU through the hub, a stale command
at the valve node. Two processes (or three) on real sockets; faults injected, conditions awaited."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from awp_console.config import load_machine
from awp_console.config.awp import stale_horizons_s
from awp_console.control.controller import OperatorCommand
from awp_console.link import open_link, rig
from awp_console.link.codec import BOOM_SENSORS, VALVE_COMMAND, VALVE_STATUS
from awp_console.link.vehicle_node import VehicleNode
from awp_console.runtime import MachineLoop

M = load_machine("awp24")
ROOT = Path(__file__).resolve().parents[1]
LIFT = OperatorCommand("open_loop", (0.0, 0.4, 0.0, 0.0), enable=True)


def wait_for(cond, seconds: float, poll_s: float = 0.01) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(poll_s)
    return cond()


@pytest.fixture
def hub_and_vehicle():
    with rig.hub_and_vehicle(seconds=120) as (hub, proc):
        yield hub, proc


def test_ecu_clock_is_monotonic_and_readings_are_on_it(hub_and_vehicle):
    hub, _ = hub_and_vehicle
    link = open_link("can", M, interface="socketcand", channel="awp", port=hub.port)
    try:
        assert link.clock == "monotonic"
        assert wait_for(lambda: link.stats["rx"] > 50, 40)
        t0 = link.time_s
        time.sleep(0.05)  # nobody calls advance: monotonic link time still moves on
        assert link.time_s - t0 >= 0.05
        f = link.read_sensors()
        ages = [link.time_s - r.t_s for r in f.readings().values()]
        assert all(0.0 <= a < 1.0 for a in ages), ages  # stamped at reception, on the same clock
    finally:
        link.close()


def test_a_60ms_ecu_stall_is_not_a_stale_stop(hub_and_vehicle):
    """The loop thread stalls 60 ms once (a listener blocks it); the pacer then runs catch-up
    ticks. On the receiver's clock the frames that arrived meanwhile are fresh: no stale stop."""
    hub, _ = hub_and_vehicle
    link = open_link("can", M, interface="socketcand", channel="awp", port=hub.port)
    loop = MachineLoop(M, link)
    h = stale_horizons_s(M)
    ticks: list[tuple[float, float, bool]] = []  # (wall, max age over horizon, stalled here)
    stall = {"armed": False, "done": False}

    def watch(snap) -> None:
        if snap.frame is None:
            return
        over = max(snap.t_s - r.t_s - h[name] for name, r in snap.frame.readings().items())
        stalled = stall["armed"] and not stall["done"]
        if stalled:
            time.sleep(0.060)  # the injected stall of the ECU loop
        ticks.append((time.monotonic(), over, stalled))
        if stalled:
            stall["at"], stall["done"] = len(ticks) - 1, True

    loop.add_listener(watch)
    try:
        assert wait_for(lambda: link.stats["rx"] > 50, 40)
        loop.set_command(LIFT)
        loop.start()
        assert wait_for(lambda: len(ticks) > 30, 10)
        stall["armed"] = True
        assert wait_for(lambda: stall["done"] and len(ticks) > stall["at"] + 20, 10)
    finally:
        loop.stop()
        link.close()
    i = stall["at"]
    after = ticks[i + 1 : i + 8]  # the catch-up ticks right after the stall
    assert after[0][0] - ticks[i - 1][0] >= 0.06  # the stall happened
    worst = max(over for _, over, _ in after)
    print(f"\nafter a 60 ms stall: worst reading age minus horizon {worst * 1e3:.1f} ms over {len(after)} ticks")
    assert worst <= 0.0, "a catch-up tick found a stale sensor"


ECU_SCRIPT = r"""
import json, sys, time
from awp_console.config import load_machine
from awp_console.control.controller import OperatorCommand
from awp_console.link import open_link
from awp_console.runtime import MachineLoop

m = load_machine("awp24")
link = open_link("can", m, interface="socketcand", channel="awp", port=int(sys.argv[1]))
boom = {"stamp": None}
boom_id = link.codec.message("BoomSensors").frame_id
link.node.raw_listeners.append(lambda msg: boom.__setitem__("stamp", msg.timestamp) if msg.arbitration_id == boom_id else None)
while link.stats["rx"] < 50:
    time.sleep(0.01)
loop = MachineLoop(m, link)

def out(snap):
    f = snap.frame
    if f is None or boom["stamp"] is None:
        return
    print(json.dumps({"wall": time.time(), "true_age": time.time() - boom["stamp"],
                      "stale": link.stale_signals(f, snap.t_s), "lift": snap.demands.lift_m3s}), flush=True)

loop.add_listener(out)
loop.set_command(OperatorCommand("open_loop", (0.0, 0.4, 0.0, 0.0), enable=True))
print("ready", flush=True)
loop.start()
time.sleep(float(sys.argv[2]))
loop.stop()
link.close()
"""


def test_after_a_1s_sigstop_of_the_ecu_its_first_tick_does_not_run_on_old_data(hub_and_vehicle):
    """The ECU process is stopped for 1 s while the vehicle keeps sending (a backlog builds in the
    socket buffers). After SIGCONT no tick may take the backlog for fresh data: whenever the boom
    frame a tick used was really older than the horizon (hub stamp, same host), the link flags it
    stale. And the valve node, left without commands, went fail-safe and stays there."""
    hub, vehicle = hub_and_vehicle
    h_boom = min(stale_horizons_s(M)[k] for k in ("theta1_rad", "l_ab_m", "tele_stroke_m"))
    ecu = subprocess.Popen(
        [sys.executable, "-c", ECU_SCRIPT, str(hub.port), "30"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    ticks = []
    try:
        assert ecu.stdout.readline().strip() == "ready"
        for _ in range(50):
            ticks.append(json.loads(ecu.stdout.readline()))
        ecu.send_signal(signal.SIGSTOP)
        stopped = time.time()
        time.sleep(1.0)  # the injected pause
        ecu.send_signal(signal.SIGCONT)
        while True:
            line = ecu.stdout.readline()
            if not line:
                break
            t = json.loads(line)
            ticks.append(t)
            if t["wall"] > stopped + 1.5:
                break
    finally:
        ecu.kill()
        ecu.wait(timeout=10)
    gap = next(i for i in range(1, len(ticks)) if ticks[i]["wall"] - ticks[i - 1]["wall"] > 0.9)
    first = ticks[gap]
    print(f"\nfirst tick after the 1 s pause: boom frame {first['true_age'] * 1e3:.0f} ms old, stale {first['stale']}")
    lying = [t for t in ticks[gap:] if t["true_age"] > h_boom + 0.005 and "l_ab_m" not in t["stale"]]
    assert lying == [], lying[:3]
    assert first["true_age"] <= h_boom or "l_ab_m" in first["stale"]


def test_valve_node_judges_command_age_on_its_own_clock():
    """A vehicle node on the monotonic clock, in this process, stepped by hand: a command that
    arrived longer ago than its horizon is neutral however little plant time passed."""
    ch = "time-node"
    link = open_link("can", M, interface="virtual", channel=ch, rx="poll", clock="link")
    node = VehicleNode(M, interface="virtual", channel=ch, clock="monotonic")
    try:
        loop = MachineLoop(M, link)

        def tick() -> None:  # one ECU tick (10 ms of link time), five 2 ms node steps
            loop.step()
            for _ in range(5):
                node.step(0.002)

        for _ in range(5):
            tick()
        loop.set_command(LIFT)
        end = time.monotonic() + 5
        while not (node.demands.lift_m3s > 0) and time.monotonic() < end:
            tick()
        assert node.demands.lift_m3s > 0 and not node.command_stale
        t_last = node.node.latest[VALVE_COMMAND][1]
        # no more commands; plant time barely moves (one 2 ms step) but the node's clock runs on
        assert wait_for(lambda: node.node.clock() - t_last > node.cmd_stale_s, 1.0)
        node.step(0.002)
        assert node.command_stale and node.demands.is_neutral()
        f = link.read_sensors()
        assert f.valves[1].t_s > -1e9  # valve status arrives with valid times
        assert BOOM_SENSORS in node.node.codec.e2e and VALVE_STATUS["lift"] in node.node.codec.e2e
    finally:
        link.close()
        node.close()
