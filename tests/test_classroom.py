"""The classroom (``serve --classroom``): a twin per trainee, the instructor's actions and page.

Motion comes through a trainee's real viser websocket (a raw client holding a ground-control
button, viser's own hold path); the browsers are real headless Chromium pages of each station.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time

import pytest
from viser_raw import Holder, RawClient

from awp_console.config import load_machine
from awp_console.console import instructor_actions as act
from awp_console.console.browser import chromium_browser, click_button, wait_for
from awp_console.console.classroom import Classroom, parse_slots, plan_ports
from awp_console.console.instructor import PIN_ENV, load_instructor_pin
from awp_console.console.options import ServeOptions
from awp_console.errors import InputError

DEG = math.pi / 180


@pytest.fixture(scope="module")
def room():
    r = Classroom(load_machine("awp24"), ServeOptions(port=0), parse_slots("anna,ben"), instructor_pin="4711")
    r.start()
    assert wait_for(lambda: all(c.loop.latest is not None for c in r.consoles), 20)
    yield r
    r.stop()


def joints(c):
    """The twin's true joints (no sensor noise): theta1, theta2 rad, l3 m, theta5 rad."""
    j = c.loop.latest.truth.joints
    return (j.theta1, j.theta2, j.l3, j.theta5)


#: at rest a twin's true joints move less than this (angles rad, l3 m)
STILL = (0.02 * DEG, 0.02 * DEG, 0.0005, 0.02 * DEG)


def take_control_raw(c) -> RawClient:
    """A raw viser client of station ``c`` that holds control (its take-control click)."""
    n = len(c.clients)
    cl = RawClient(c.url).connect()
    assert wait_for(lambda: len(c.clients) > n, 20)
    cid = max(c.clients)
    cl.click(c.clients[cid].take._impl.uuid)
    assert wait_for(lambda: c.arbiter.holder == cid, 10)
    return cl


def jog_uuid(c, label: str) -> str:
    return next(b._impl.uuid for b in c.ui.jog.values() if b.label == label)


# -- slots -------------------------------------------------------------------------------------
def test_slots_from_a_count_or_names():
    assert parse_slots("3") == ("trainee 1", "trainee 2", "trainee 3")
    assert parse_slots(" anna , ben ") == ("anna", "ben")


@pytest.mark.parametrize(
    "text, words",
    [("0", "1..40"), ("41", "1..40"), ("anna,,ben", "no empty name"), ("anna,anna", "given twice"), ("<b>", "<>&")],
)
def test_bad_slots_are_one_clear_line(text, words):
    with pytest.raises(InputError) as e:
        parse_slots(text)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_ports_are_consecutive_and_a_taken_one_is_named():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        taken = s.getsockname()[1]
        with pytest.raises(InputError) as e:
            plan_ports("127.0.0.1", taken, 2)
        assert str(taken) in str(e.value)
    free = plan_ports("127.0.0.1", 0, 3)
    assert len(set(free)) == 3


def test_classroom_cli_refuses_a_bad_slot_list_in_one_line():
    p = subprocess.run(
        [sys.executable, "-m", "awp_console", "serve", "--classroom", "anna,anna", "--port", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 1
    assert p.stderr.strip().count("\n") == 0 and "given twice" in p.stderr and "Traceback" not in p.stderr


def test_instructor_pin_from_env_or_file(tmp_path):
    f = tmp_path / "pin"
    f.write_text("2468\n")
    assert load_instructor_pin(str(f), {}) == "2468"
    assert load_instructor_pin(None, {PIN_ENV: "1357"}) == "1357"
    assert load_instructor_pin(None, {}) is None
    with pytest.raises(InputError, match="given twice"):
        load_instructor_pin(str(f), {PIN_ENV: "1357"})
    with pytest.raises(InputError, match="No such file"):
        load_instructor_pin(str(tmp_path / "missing"), {})


# -- separate twins ------------------------------------------------------------------------------
def test_two_trainees_in_chromium_have_separate_twins(room):
    """Both stations open in Chromium; station 1 lifts, station 2's boom does not move."""
    a, b = room.consoles
    assert a.loop.link is not b.loop.link and a.loop is not b.loop and a.port != b.port
    with chromium_browser() as (pw, browser):
        pages = []
        for c in (a, b):
            n = len(c.clients)
            page = browser.new_context(viewport={"width": 800, "height": 500}).new_page()
            page.goto(c.url)
            assert wait_for(lambda c=c, n=n: len(c.clients) > n, 90), "browser did not connect"
            pages.append(page)
        text = lambda p: p.evaluate("() => document.body.innerText")  # noqa: E731
        assert wait_for(lambda: "station 1: anna" in text(pages[0]), 90)
        assert wait_for(lambda: "station 2: ben" in text(pages[1]), 90)
        # station 2's trainee takes control in the browser (a real click)
        cid_b = max(b.clients)
        t_end = time.monotonic() + 90
        while b.arbiter.holder != cid_b and time.monotonic() < t_end:
            click_button(pages[1], "take control", timeout_s=60)
            wait_for(lambda: b.arbiter.holder == cid_b, 3)
        assert b.arbiter.holder == cid_b
        # station 1's trainee lifts (viser's hold stream over the websocket)
        cl = take_control_raw(a)
        a0, b0 = joints(a), joints(b)
        held = Holder(cl, jog_uuid(a, "lift up")).start()
        try:
            b_moved = [0.0] * 4
            b_neutral = True
            t_end = time.monotonic() + 60
            while time.monotonic() < t_end and joints(a)[1] - a0[1] < 2 * DEG:
                b_moved = [max(m, abs(x - y)) for m, x, y in zip(b_moved, joints(b), b0)]
                b_neutral &= b.loop.latest.demands.is_neutral()
                time.sleep(0.05)
        finally:
            held.stop()
            cl.close()
        assert joints(a)[1] - a0[1] >= 2 * DEG, "station 1 did not lift"
        assert b_neutral, "station 2 got a valve demand while station 1 lifted"
        assert all(m < tol for m, tol in zip(b_moved, STILL)), f"station 2 moved {b_moved} while station 1 lifted"
        assert b.arbiter.holder == cid_b and a.arbiter.holder != cid_b
        assert not b.loop.latest.status.enabled


# -- the instructor -------------------------------------------------------------------------------
def test_take_over_drops_the_trainee_and_hand_back_frees_control(room):
    a = room.consoles[0]
    cl = take_control_raw(a)
    try:
        trainee = a.arbiter.holder
        act.take_over(a)
        assert a.arbiter.holder == act.INSTRUCTOR_ID and a.arbiter.holder_name() == "ground control"
        ok, msg = a.arbiter.request(trainee)
        assert not ok and "ground control holds control" in msg
        # the trainee's page says who drives, not what the instructor did
        assert wait_for(lambda: "control: ground control" in a.clients[trainee].role.content, 10)
        act.hand_back(a)
        assert a.arbiter.holder is None and a.arbiter.request(trainee)[0]
    finally:
        cl.close()


def test_pause_freezes_the_twin_and_resume_runs_without_a_stale_command(room):
    b = room.consoles[1]
    act.pause(b)
    t = b.loop.latest.t_s
    time.sleep(0.3)
    assert b.loop.latest.t_s == t and "paused" in act.live_text(b)
    act.resume(b)
    assert wait_for(lambda: b.loop.latest.t_s > t + 0.3, 10)
    snap = b.loop.latest
    assert not any("stale" in f for f in snap.status.faults + snap.faults)


def test_reset_puts_the_twin_back_at_its_start(room):
    b = room.consoles[1]
    assert wait_for(lambda: b.loop.latest.t_s > 2.0, 10)
    act.reset_twin(b)
    assert wait_for(lambda: b.loop.latest.t_s < 1.0, 5), "the twin's clock did not restart"


def test_an_unknown_fault_is_refused_naming_the_faults_there_are(room):
    a = room.consoles[0]
    with pytest.raises(InputError, match="fault 'bogus': expected one of") as e:
        act.inject(a, "bogus")
    assert all(name in str(e.value) for name in act.fault_names()) and "\n" not in str(e.value)
    assert a.loop.injected_faults == ()


def test_instructor_page_needs_its_pin_over_the_websocket(room):
    page = room.instructor
    cl = RawClient(page.url).connect()
    try:
        assert wait_for(lambda: len(page.clients) == 1, 20)
        cid, st = next(iter(page.clients.items()))
        assert not st.unlocked and st.pin is not None
        cl.gui_update(st.pin._impl.uuid, value="0000")
        cl.click(st.unlock._impl.uuid)
        assert wait_for(lambda: page.gate.compares >= 1, 10)
        assert not st.unlocked and not st.live
        time.sleep(1.1)  # the gate's back-off after one failure (1 s)
        cl.gui_update(st.pin._impl.uuid, value="4711")
        cl.click(st.unlock._impl.uuid)
        assert wait_for(lambda: st.unlocked and len(st.live) == 2, 10)
        assert wait_for(lambda: "control:" in st.live[1].content, 10)  # the live view runs
    finally:
        cl.close()


# -- the shared pacer and display -------------------------------------------------------------------
def test_one_pacer_thread_ticks_every_station(room):
    import threading

    assert set(room.pacer.members) == {c.loop for c in room.consoles}
    names = [t.name for t in threading.enumerate()]
    assert names.count("classroom-loops") == 1 and "machine-loop" not in names
    assert names.count("classroom-display") == 1 and "console-display" not in names


def test_a_station_without_a_browser_skips_frames_and_its_machine_runs(room):
    a = room.consoles[0]
    assert wait_for(lambda: not a.clients, 20), "a browser is still connected"
    f0, t0 = a.frames, a.loop.latest.t_s
    assert wait_for(lambda: a.loop.latest.t_s > t0 + 0.5, 10)
    assert a.frames == f0  # nobody watches: no frame built
    cl = RawClient(a.url).connect()
    try:
        assert wait_for(lambda: a.clients, 20)
        assert wait_for(lambda: a.frames > f0, 10), "a watched station got no frame"
    finally:
        cl.close()


def test_a_station_at_rest_still_gets_a_new_alarm_at_once(room):
    """At rest the display holds back frames with nothing new (frame_key); a fault, an alarm or a
    stop reason changes the key, so that frame goes out in the next round."""
    from dataclasses import replace

    from awp_console.console.served import frame_key

    c = room.consoles[1]
    snap = c.loop.latest
    key = frame_key(snap, c)
    assert frame_key(replace(snap), c) == key  # the same picture: nothing to send
    assert frame_key(replace(snap, faults=snap.faults + ("loop tick failed: X",)), c) != key
    st = snap.status._replace(alarms=snap.status.alarms + ("TILT: chassis tilt beyond the limit",))
    assert frame_key(replace(snap, status=st), c) != key
    st = snap.status._replace(estop_latched=not snap.status.estop_latched)
    assert frame_key(replace(snap, status=st), c) != key
