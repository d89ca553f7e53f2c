"""The console's command path (issue 14 item 5): the loop pulls the operator's command from the
console at the start of every tick; no handler or listener pushes one.

A Console on the twin whose loop is stepped by hand (``loop.step()``, link time), so each check is
about one tick: what the operator's state says before a tick is what that tick commands (no tick
of lag); a scripted exercise driver replaces the operator's command whatever order the listeners
run in, and E-STOP beats it; a command stored anywhere else (``loop.set_command``) moves nothing;
a handler that holds the input state never blocks the loop, and its command then expires.
"""

import threading
import time

import pytest

from awp_console.config import load_machine
from awp_console.control.controller import OperatorCommand
from awp_console.link import open_link
from awp_console.training.autopilot import autopilot

OPERATOR = 7  # a client id that holds control (no browser needed: the arbiter's own API)


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


@pytest.fixture()
def console(machine, tmp_path):
    from awp_console.console.app import Console, ServeOptions

    c = Console(
        machine, open_link("twin", machine), ServeOptions(port=0, records_db=str(tmp_path / "r.sqlite")), port=0
    )
    try:
        with c.lock:
            c.arbiter.connect(OPERATOR, "operator")
            ok, msg = c.arbiter.request(OPERATOR)
        assert ok, msg
        yield c
    finally:
        c.stop()


def hold_enable(c) -> None:
    with c.lock:
        c.arbiter.enable_hold(OPERATOR, time.monotonic())


def deflect(c, value) -> None:
    with c.lock:
        c.sticks["left"].value = value
        c.arbiter.enable_hold(OPERATOR, time.monotonic())


def test_the_tick_after_an_input_change_commands_it(console):
    c = console
    hold_enable(c)
    c.loop.step()
    assert c.loop.command.enable  # engaged with the sticks neutral
    deflect(c, (0.0, 0.5))
    c.loop.step()  # the very next tick: the command is pulled at its start
    moved = c.loop.command.sticks
    assert c.loop.command.enable and any(v != 0.0 for v in moved)
    deflect(c, (0.0, 0.0))
    c.loop.step()
    assert c.loop.command.sticks == (0.0,) * 4


def test_a_command_stored_in_the_loops_slot_moves_nothing(console):
    """The console's source is the only way in: a stray ``set_command`` (a bug elsewhere, a
    script) cannot enable motion that the operator's state does not."""
    c = console
    rogue = OperatorCommand(mode="open_loop", sticks=(0.0, 1.0, 0.0, 0.0), enable=True)
    for _ in range(30):
        c.loop.set_command(rogue)
        c.loop.step()
        assert not c.loop.command.enable and c.loop.command.sticks == (0.0,) * 4
    assert c.loop.latest.demands.is_neutral()


def test_the_scripted_driver_beats_the_operator_and_estop_beats_both(console):
    c = console
    tp = c.training
    tp.run.sign_in("Anna Schmidt")
    tp.run.driver_factory = autopilot
    # a listener added after the console's that pushes the operator's command (the old order bug)
    c.loop.add_listener(lambda snap: c.loop.set_command(OperatorCommand(mode="open_loop")))
    c.start_exercise("familiarisation")
    for _ in range(150):
        deflect(c, (0.4, 0.0))  # the trainee pushes a stick meanwhile
        c.loop.step()
        if c.loop.command.enable:
            break
    driven = c.loop.command
    assert driven.enable, "the driver never drove"
    assert driven == tp.run.command(OperatorCommand(mode="open_loop"), estop_latched=False)
    with c.lock:
        c.arbiter.estop(OPERATOR)
    c.loop.step()
    cmd = c.loop.command
    assert cmd.estop and not cmd.enable and cmd.sticks == (0.0,) * 4
    tp.run.stop()


def test_a_held_input_state_never_blocks_the_loop_and_its_command_expires(console):
    c = console
    hold_enable(c)
    c.loop.step()
    deflect(c, (0.0, 0.5))
    c.loop.step()
    assert c.loop.command.enable
    held, release = threading.Event(), threading.Event()

    def handler() -> None:  # an input handler stuck while holding the state
        with c.lock:
            held.set()
            release.wait(10)

    th = threading.Thread(target=handler, daemon=True)
    th.start()
    assert held.wait(5)
    try:
        timeout_s = c.m.controller.safety.deadman_timeout_s
        ramp_s = c.m.controller.safety.stop_ramp_s
        n = int(round((timeout_s + ramp_s + 0.2) / c.loop.dt_s))  # stale, then the stop ramp to zero
        t0 = time.monotonic()
        snaps = [c.loop.step() for _ in range(n)]
        per_tick_s = (time.monotonic() - t0) / n
        assert per_tick_s < 0.1, f"a tick waited {per_tick_s:.3f} s for the input state"
        assert snaps[0].command.enable  # the last command, still young
        assert "stale" in snaps[-1].status.reason and snaps[-1].demands.is_neutral()
        assert c.ticks_unrecorded >= n  # the console's own listener did not wait either
    finally:
        release.set()
        th.join(5)
