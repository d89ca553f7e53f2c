"""The basket joystick on the CAN bus drives the console: frames sent on a python-can virtual bus,
the console's own arbitration, the twin on the bus (vehicle node, lockstep)."""

from __future__ import annotations

import math
import time

import can
import pytest

from awp_console.config import load_machine
from awp_console.link.can_bus import bus_config
from awp_console.link.can_joystick import NAME
from awp_console.link.codec import CanCodec, Joystick
from awp_console.link.vehicle_node import virtual_rig

M = load_machine("awp24")
CODEC = CanCodec()
CENTRE = (0.0, 0.0, 0.0, 0.0)
LIFT = (0.0, 0.6, 0.0, 0.0)


class JoystickNode:
    """The basket joystick (SA 0x93): one BasketJoystick frame per call, counter advancing."""

    def __init__(self, channel: str):
        self.bus = can.Bus(**bus_config("virtual", channel, None, {}))
        self.alive = 0

    def send(self, sticks, enable: bool, estop: bool = False, mode: str | None = None) -> None:
        self.bus.send(CODEC.encode_joystick(Joystick(tuple(sticks), enable, estop, mode), self.alive))
        self.alive += 1

    def send_raw(self, signals: dict) -> None:
        self.bus.send(CODEC.encode("BasketJoystick", signals, self.alive))
        self.alive += 1

    def close(self) -> None:
        self.bus.shutdown()


@pytest.fixture
def rig(request):
    from awp_console.console.app import Console, ServeOptions

    ch = f"joy-{request.node.name}"
    link, node = virtual_rig(M, ch)
    console = Console(M, link, ServeOptions(port=0), port=0, display_hz=2.0)
    joy = JoystickNode(ch)
    yield console, node, joy
    joy.close()
    console.stop()
    node.close()


def drive(console, joy, seconds: float, sticks=CENTRE, enable=True, send=True, real_time=False, **kw):
    """Run the console's loop tick by tick; the joystick sends every other tick (50 Hz).
    ``real_time``: tick i starts no earlier than i * dt after the first (a silence is judged on
    the console's monotonic clock, and an idle machine steps the twin many times faster)."""
    snaps = []
    t0 = time.monotonic()
    for i in range(round(seconds / console.loop.dt_s)):
        if real_time:
            time.sleep(max(0.0, t0 + i * console.loop.dt_s - time.monotonic()))
        if send and i % 2 == 0:
            joy.send(sticks, enable, **kw)
        snaps.append(console.loop.step())
    return snaps


def theta2(console) -> float:
    return console.loop.latest.status.joints.theta2


def test_the_can_joystick_moves_the_boom_and_releasing_its_deadman_stops_it(rig):
    console, node, joy = rig
    drive(console, joy, 0.2)  # deadman pressed, sticks centred: it takes control and engages
    assert console.arbiter.holder_name() == NAME
    st = console.state()
    assert st["holder"] == NAME and st["enabled"]
    console._refresh_roles()
    assert NAME in console.ui.holder_text.content  # every browser's control line
    start = theta2(console)
    snaps = drive(console, joy, 1.5, LIFT)
    assert snaps[-1].command.enable and snaps[-1].demands.lift_m3s > 0
    lifted = theta2(console) - start
    assert abs(lifted) > math.radians(0.5), lifted  # the boom moved
    assert console.state()["demands"]["lift_m3s"] > 0
    snaps = drive(console, joy, 0.8, LIFT, enable=False)  # deadman released, stick still deflected
    assert not snaps[0].command.enable or not snaps[1].command.enable
    assert snaps[-1].demands.is_neutral()
    held = theta2(console)
    drive(console, joy, 0.3, LIFT, enable=False)
    assert abs(theta2(console) - held) < math.radians(0.05)  # stopped
    assert "enable released" in console.state()["reason"] or not console.state()["enabled"]


def test_a_silent_joystick_loses_the_deadman_and_control(rig):
    console, node, joy = rig
    drive(console, joy, 0.2)
    drive(console, joy, 0.5, LIFT)
    assert console.loop.latest.demands.lift_m3s > 0
    snaps = drive(console, joy, 2.0, send=False, real_time=True)  # its frames stop (cable cut)
    assert snaps[-1].demands.is_neutral() and not snaps[-1].command.enable
    # zero flow within the dead man, the stop ramp and the shaper's longest ZV delay (table: 0.712 s)
    safety = console.m.controller.safety
    bound_s = safety.deadman_timeout_s + safety.stop_ramp_s + 0.72 + 2 * console.loop.dt_s
    t_zero = next(s.t_s for s in snaps if s.demands.is_neutral()) - snaps[0].t_s
    assert t_zero <= bound_s, (t_zero, bound_s)
    assert console.arbiter.holder_name() is None and console.state()["holder"] is None


def test_a_browser_holding_control_keeps_it_against_the_joystick(rig):
    console, node, joy = rig
    with console.lock:
        console.arbiter.connect(7)
        assert console.arbiter.request(7)[0]
    snaps = drive(console, joy, 1.0, LIFT)
    assert console.arbiter.holder_name() == "browser 7"
    assert all(s.demands.is_neutral() for s in snaps) and not snaps[-1].command.enable
    assert NAME in console.arbiter.clients.values()  # it is a client, watching


def test_the_joystick_drives_cartesian_mode_and_its_estop_latches(rig):
    console, node, joy = rig
    drive(console, joy, 0.2, mode="cartesian")
    x0 = console.loop.latest.status.tip.x
    snaps = drive(console, joy, 1.0, (0.6, 0.0, 0.0, 0.0), mode="cartesian")
    assert snaps[-1].command.mode == "cartesian" and snaps[-1].status.mode == "cartesian"
    assert console.loop.latest.status.tip.x - x0 > 0.05  # the tip moved out along x
    snaps = drive(console, joy, 0.6, (0.6, 0.0, 0.0, 0.0), estop=True, mode="cartesian")
    assert console.arbiter.estop_latched and console.arbiter.estop_by == NAME
    assert snaps[-1].demands.is_neutral() and "e-stop latched" in console.state()["alarms"]


def test_a_joystick_sending_not_available_never_enables(rig):
    console, node, joy = rig
    for _ in range(40):  # axis 2 "not available", deadman pressed
        joy.send_raw({"Axis1": 0.0, "Axis2": None, "Axis3": 0.0, "Axis4": 0.0, "Enable": 1, "EStop": 0})
        console.loop.step()
    assert console.loop.latest.demands.is_neutral() and not console.loop.latest.command.enable
    assert console.can_joystick.latest is not None and not console.can_joystick.latest.held
