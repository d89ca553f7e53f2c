"""The controller closing the loop on the flexible twin (through the twin link and MachineLoop).

Metrics use the twin's ground truth; the controller sees only sensor frames.
"""

from __future__ import annotations

import math

import pytest

from awp_console.config import load_machine
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.link import open_link
from awp_console.runtime import MachineLoop

MACHINE = load_machine("awp24")


@pytest.fixture()
def loop():
    link = open_link("twin", MACHINE)
    lp = MachineLoop(MACHINE, link, Controller(MACHINE, shaper="tvzv", sdc=True))
    lp.run(0.5)
    yield lp
    link.close()


def tip(snap):
    return snap.truth.tip


def test_cartesian_hold_keeps_the_true_tip_still(loop):
    p0 = tip(loop.run(0.5, OperatorCommand("cartesian", enable=True))[-1])
    p1 = tip(loop.run(5.0, OperatorCommand("cartesian", enable=True))[-1])
    assert math.dist(p0, p1) < 0.01


def test_cartesian_move_follows_a_straight_line(loop):
    start = loop.run(0.5, OperatorCommand("cartesian", enable=True))[-1]
    x0 = start.status.x_d
    snaps = loop.run(8.0, OperatorCommand("cartesian", (0.6, 0.0, 0.4, 0.0), enable=True))
    snaps += loop.run(4.0, OperatorCommand("cartesian", enable=True))
    # during and after the move the true tip stays near X_d (SDC on), and X_d moved along x, z
    err = [math.dist(s.truth.tip, (s.status.x_d.x, s.status.x_d.y, s.status.x_d.z)) for s in snaps]
    assert max(err[-100:]) < 0.05
    assert max(err) < 0.25
    x1 = snaps[-1].status.x_d
    assert x1.x - x0.x > 1.0 and x1.z - x0.z > 0.5 and abs(x1.y - x0.y) < 1e-9


def test_deadman_release_stops_the_real_valves(loop):
    loop.run(2.0, OperatorCommand("open_loop", (0.0, 1.0, 1.0, 0.0), enable=True))
    snaps = loop.run(3.0, OperatorCommand("open_loop", (0.0, 1.0, 1.0, 0.0), enable=False))
    assert all(abs(q) < 1e-7 for q in snaps[-1].truth.valve_flows_m3s)
    assert all(s.demands.is_neutral() for s in snaps[-50:])


def test_estop_zeroes_demands_on_the_next_tick(loop):
    loop.run(2.0, OperatorCommand("open_loop", (1.0, 1.0, 0.0, 0.0), enable=True))
    loop.set_command(OperatorCommand("open_loop", (1.0, 1.0, 0.0, 0.0), enable=True, estop=True))
    s = loop.step()
    assert s.demands.is_neutral() and s.status.estop_latched


def test_controller_exception_leaves_valves_neutral(loop):
    loop.run(1.0, OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True))

    def broken(*a, **k):
        raise RuntimeError("injected")

    loop.controller.step = broken  # type: ignore[method-assign]
    s = loop.step()
    assert s.demands.is_neutral()
    assert any("injected" in f for f in s.faults)
    for _ in range(100):  # 1 s: the valve spools close
        s = loop.step()
    assert all(abs(q) < 1e-7 for q in s.truth.valve_flows_m3s)


def test_overload_raises_an_alarm_and_stops_motion(loop):
    rated = MACHINE.rated_payload_kg
    loop.link.set_payload(1.15 * rated)
    snaps = loop.run(2.0, OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True))
    s = snaps[-1]
    assert any("overload" in a for a in s.status.alarms)
    assert s.demands.is_neutral() and not s.status.enabled
    loop.link.set_payload(rated)
    s = loop.run(2.0, OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True))[-1]
    assert not s.status.alarms and s.demands.lift_m3s > 0


def test_sdc_payload_follows_the_load_cell(loop):
    loop.controller.set_payload(0.0)  # a wrong manual setting: the load cell takes over
    loop.link.set_payload(150.0)
    s = loop.run(6.0, OperatorCommand("cartesian", enable=True))[-1]
    assert s.status.payload_kg == pytest.approx(150.0, abs=5.0)
