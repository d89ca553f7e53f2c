"""The console's command path (issue 14 item 5): the loop pulls the operator's command from the
console at the start of every tick; no handler or listener pushes one.

A Console on the twin whose loop is stepped by hand (``loop.step()``, link time), so each check is
about one tick: what the operator's state says before a tick is what that tick commands (no tick
of lag); a scripted exercise driver replaces the operator's command whatever order the listeners
run in, and E-STOP beats it; a command stored anywhere else (``loop.set_command``) moves nothing;
a handler that holds the input state never blocks the loop, and its command then expires.

The tick's listener (issue 15): the loop thread queues each tick for the display's buffers and the
display thread records the queue at the start of each frame (awp_console.console.telemetry). What a
frame reads is what recording every tick as it came gives; a scenario reads each tick as it comes;
a console whose frames are not built keeps a bounded queue; the ticks before a path clear stay out
of the paths; an exception recording a queued tick stops motion as one in the listener did.
"""

import contextlib
import math
import threading
import time

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.console import choices as ch
from awp_console.console import instructor_actions
from awp_console.console import telemetry as tm
from awp_console.console.browser import wait_for
from awp_console.console.joystick import JOG_LABELS
from awp_console.control.controller import OperatorCommand
from awp_console.link import open_link
from awp_console.training.autopilot import autopilot
from awp_console.training.scenarios import load_building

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


@contextlib.contextmanager
def held_input_state(c):
    """An input handler stuck while holding the console's input state (``c.lock``)."""
    held, release = threading.Event(), threading.Event()

    def handler() -> None:
        with c.lock:
            held.set()
            release.wait(10)

    th = threading.Thread(target=handler, daemon=True)
    th.start()
    assert held.wait(5)
    try:
        yield
    finally:
        release.set()
        th.join(5)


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


def test_the_command_follows_every_field_of_the_input_state(console):
    """The console makes a command only when a field changed (a neutral-stick command is made
    once and pulled again): each tick's command has the state's mode, enable, E-STOP and speed."""
    c = console
    c.loop.step()
    first = c.loop.command
    c.loop.step()
    assert c.loop.command == first and not first.enable
    hold_enable(c)
    c.loop.step()
    assert c.loop.command.enable and c.loop.command.sticks == (0.0,) * 4
    c.set_speed("creep")
    c.loop.step()
    assert c.loop.command.speed == 0.25 and c.loop.command.enable
    with c.lock:
        c._mode = "cartesian"
    c.loop.step()
    assert c.loop.command.mode == "cartesian"
    with c.lock:
        c.arbiter.estop(OPERATOR)
    c.loop.step()
    assert c.loop.command.estop and not c.loop.command.enable
    with c.lock:
        c.arbiter.reset(OPERATOR)
        c.arbiter.enable_release(OPERATOR, time.monotonic())
        c._mode = "open_loop"
    c.set_speed("normal")
    c.loop.step()
    assert c.loop.command == first  # the neutral command of the first tick's fields again
    hold_enable(c)
    c.loop.step()
    deflect(c, (0.0, 0.5))
    c.loop.step()
    assert c.loop.command.sticks != (0.0,) * 4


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
    with held_input_state(c):
        timeout_s = c.m.controller.safety.deadman_timeout_s
        ramp_s = c.m.controller.safety.stop_ramp_s
        n = int(round((timeout_s + ramp_s + 0.2) / c.loop.dt_s))  # stale, then the stop ramp to zero
        t0 = time.monotonic()
        snaps = [c.loop.step() for _ in range(n)]
        per_tick_s = (time.monotonic() - t0) / n
        assert per_tick_s < 0.1, f"a tick waited {per_tick_s:.3f} s for the input state"
        assert snaps[0].command.enable  # the last command, still young
        assert "stale" in snaps[-1].status.reason and snaps[-1].demands.is_neutral()
        # the console's own listener did not wait either: it needs no input state to queue the
        # ticks for the display (with a scenario it does: the last test of this file)
        assert c.telemetry.ticks.n + len(c.telemetry._pending) >= n


# -- the tick's listener: the telemetry queue ------------------------------------------------
def drive(c, value=(0.6, 0.6)) -> None:
    """Engage (ENABLE held, the sticks centred: one tick), then deflect the left stick."""
    hold_enable(c)
    c.loop.step()
    deflect(c, value)


def step(c, n: int, snaps: list) -> None:
    for _ in range(n):
        snaps.append(c.loop.step())


def same(a: tm.Telemetry, b: tm.Telemetry) -> None:
    for name in ("accel", "ticks", "path_d", "path_a"):
        ra, rb = getattr(a, name), getattr(b, name)
        assert ra.n == rb.n, name
        np.testing.assert_array_equal(ra.t, rb.t, err_msg=name)
        np.testing.assert_array_equal(ra.v, rb.v, err_msg=name)
    assert a._snap is b._snap
    assert (a.accel_mag, a.load_cell_kg) == (b.accel_mag, b.load_cell_kg)
    assert a.payload is not None and b.payload is not None
    assert a.payload.value == b.payload.value or (math.isnan(a.payload.value) and math.isnan(b.payload.value))


def reference(machine, snaps) -> tm.Telemetry:
    """Every tick recorded as it came (what the loop thread did before the queue)."""
    ref = tm.Telemetry(machine, load_building())
    for s in snaps:
        ref.record(s)
        ref.record_flows(s, math.nan)
    return ref


def test_a_frame_reads_what_recording_every_tick_as_it_came_gives(console, machine):
    c = console
    snaps: list = []
    c.loop.add_listener(snaps.append)  # every tick's snapshot, after the console's listener
    drive(c)
    c.display.push_frame(0)
    n0 = c.telemetry.accel.n
    step(c, 3, [])  # a frame's worth of ticks: queued, not yet recorded
    assert c.telemetry._snap is not snaps[-1] and c.telemetry.accel.n == n0
    c.display.push_frame(3)  # a frame that reads the buffers records them first
    same(c.telemetry, reference(machine, snaps))


def test_only_a_frame_that_reads_the_buffers_records_the_queue(console, machine):
    """The frames between two that read (plots, texts, spectrum, paths) draw the scene from their
    own snapshot and leave the queue; the next reading frame records it whole, in order; a queue
    of DRAIN_AT ticks is recorded by any frame."""
    from awp_console.console import display as dp

    c = console
    snaps: list = []
    c.loop.add_listener(snaps.append)
    drive(c)
    c.display.push_frame(0)
    readers = [n for n in range(1, 31) if dp.reads_telemetry(n)]
    assert readers == [3, 6, 9, 12, 15, 18, 21, 24, 27, 30], readers  # a third of the frames
    step(c, 3, [])
    c.display.push_frame(1)
    step(c, 3, [])
    c.display.push_frame(2)
    assert c.telemetry.queued() == 6
    step(c, 3, [])
    c.display.push_frame(3)
    assert c.telemetry.queued() == 0
    same(c.telemetry, reference(machine, snaps))
    step(c, tm.DRAIN_AT, [])
    c.display.push_frame(4)  # reads nothing, but the queue is long
    assert c.telemetry.queued() == 0
    same(c.telemetry, reference(machine, snaps))


def test_a_long_run_between_frames_is_recorded_whole_and_in_order(console, machine):
    """More ticks than the queue holds (no frame built meanwhile): the loop thread records the
    queue itself, and the frame after it the rest; the buffers as if every tick was recorded."""
    c = console
    snaps: list = []
    c.loop.add_listener(snaps.append)
    drive(c)
    step(c, 5 * tm.PENDING_MAX + 7, [])
    assert len(c.telemetry._pending) < tm.PENDING_MAX  # bounded
    assert c.telemetry.accel.n > 0  # the loop thread recorded some
    c.display.push_frame(0)
    assert not c.telemetry._pending
    same(c.telemetry, reference(machine, snaps))
    assert c.telemetry.accel.n > 4 * tm.PENDING_MAX  # every tick's samples (two a tick at 200 Hz)


def test_a_scenario_reads_each_tick_as_it_comes(console):
    """While a scenario runs the loop thread records each tick at once (the vibration test and
    the edge score take the tick's acceleration and laser dot)."""
    c = console
    drive(c)
    snaps: list = []
    step(c, 5, snaps)
    c.start_scenario("edge")
    for _ in range(10):
        snap = c.loop.step()
        assert not c.telemetry._pending
        assert c.telemetry._snap is snap
        assert c.telemetry.ticks.t[(c.telemetry.ticks.n - 1) % c.telemetry.ticks.capacity] == snap.t_s


def test_the_ticks_before_a_path_clear_stay_out_of_the_paths(console):
    c = console
    drive(c)
    snaps: list = []
    step(c, 4 * tm.PATH_EVERY + 1, snaps)
    assert c.telemetry._pending
    c.telemetry.clear_paths()
    c.display.push_frame(0)
    assert c.telemetry.path_a.n == 0 and c.telemetry.path_d.n == 0
    step(c, tm.PATH_EVERY, snaps)
    c.display.push_frame(3)
    assert c.telemetry.path_a.n == 1


def test_an_exception_recording_a_queued_tick_stops_motion(console, monkeypatch):
    """As an exception in the tick listener did: the command goes neutral, every browser is told."""
    c = console
    drive(c)
    step(c, 30, [])
    assert not c.loop.latest.demands.is_neutral()

    def broken(snap):
        raise ValueError("broken buffer")

    monkeypatch.setattr(c.telemetry, "record", broken)
    step(c, 2, [])
    c.display.push_frame(0)
    assert any("broken buffer" in f for f in c.input_faults)
    for _ in range(300):
        c.loop.step()
        if c.loop.latest.demands.is_neutral():
            break
    assert c.loop.latest.demands.is_neutral() and not c.loop.command.enable


def test_an_exception_in_a_display_frame_stops_motion_and_the_display_runs_on(console, monkeypatch):
    """The view no longer follows the machine: the command goes neutral as for an input fault,
    every browser gets the alarm line and the status says why; the display thread stays up and,
    while its frames keep raising, a fresh enable is stopped again."""
    c = console
    drive(c)
    step(c, 30, [])
    assert not c.loop.latest.demands.is_neutral()
    frames: list[int] = []

    def broken(snap):
        frames.append(1)
        raise ValueError("broken scene")

    monkeypatch.setattr(c.display, "_push_alarm", broken)
    th = threading.Thread(target=c._display_loop, daemon=True)
    th.start()
    try:
        assert wait_for(lambda: len(frames) >= 3, 5)
        assert any("display error: ValueError: broken scene" in f for f in c.input_faults)
        assert "broken scene" in c._status_md.content
        for _ in range(300):
            c.loop.step()
            if c.loop.latest.demands.is_neutral():
                break
        assert c.loop.latest.demands.is_neutral() and not c.loop.command.enable
        n = len(frames)
        assert wait_for(lambda: len(frames) >= n + 3, 5) and th.is_alive()
        with c.lock:  # ENABLE released (a fresh hold would count again) while every frame still raises
            c.arbiter.enable_release(OPERATOR, time.monotonic())
        assert wait_for(lambda: c.arbiter._need_release, 5)  # the next frame stopped it again
    finally:
        c._stop.set()
        th.join(5)


def test_a_scenario_tick_never_waits_for_a_held_input_state(console):
    """A scenario's tick needs the input state; an input handler stuck holding it costs the
    scenario that tick (counted), never the loop's time."""
    c = console
    drive(c)
    c.start_scenario("edge")
    step(c, 3, [])
    with held_input_state(c):
        n0 = c.ticks_unrecorded
        t0 = time.monotonic()
        step(c, 20, [])
        assert (time.monotonic() - t0) / 20 < 0.1
        assert c.ticks_unrecorded >= n0 + 20


def _change_mode(c) -> None:
    """The mode dropdown changed (viser runs its callback on its own thread)."""
    other = "cartesian" if c.mode == "open_loop" else "open_loop"
    c.ui.mode.value = ch.MODE_LABELS[other]


def _reset_twin(c) -> None:
    threading.Thread(target=instructor_actions.reset_twin, args=(c,), daemon=True).start()


@pytest.mark.parametrize("change", [_change_mode, _reset_twin], ids=["mode dropdown", "instructor's twin reset"])
def test_a_handler_waiting_for_a_held_input_state_never_holds_up_a_tick(console, change):
    """The locks' order is the input state, then the loop's: a handler that waits for the input
    state waits outside the loop's lock (once, the mode dropdown's waited inside it and the loop
    stood still for as long as the other handler held the state: 10 s here)."""
    c = console
    drive(c)
    step(c, 3, [])
    mode0 = c.mode
    with held_input_state(c):
        change(c)
        time.sleep(0.3)  # the handler runs and waits for the input state
        t0 = time.monotonic()
        step(c, 20, [])
        assert (time.monotonic() - t0) / 20 < 0.1
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and c.mode == mode0 and change is _change_mode:
        time.sleep(0.01)
    if change is _change_mode:
        assert c.mode != mode0  # the change landed once the state was let go
        # and its handler ended (the jog buttons relabelled) before the console stops
        labels = JOG_LABELS[c.mode]
        assert wait_for(lambda: all(b.label == labels[a][s > 0] for (a, s), b in c.ui.jog.items()), 5)


def test_a_tick_after_a_change_between_ticks_never_reuses_the_command_made_before_it(console):
    c = console
    drive(c)
    step(c, 30, [])
    assert not c.loop.latest.demands.is_neutral()
    with c.between_ticks():
        pass
    with held_input_state(c):  # the next tick cannot make a command: it gets a neutral one
        c.loop.step()
        assert not c.loop.command.enable
