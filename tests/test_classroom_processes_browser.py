"""The classroom in two processes in real headless Chromium: the trainees of a station in the
parent and of one in the worker process drive separate twins, and the instructor's fault
injection into the worker's station shows as that trainee's alarm (and not the other's)."""

from __future__ import annotations

import time

from test_classroom import DEG, STILL, jog_uuid, joints, take_control_raw
from viser_raw import Holder

from awp_console.config import load_machine
from awp_console.console.browser import chromium_browser, click_button, wait_for
from awp_console.console.classroom import parse_slots
from awp_console.console.classroom_processes import ProcessClassroom
from awp_console.console.options import ServeOptions


def test_two_trainees_in_two_processes_have_separate_twins_and_the_alarm_reaches_the_workers_page():
    room = ProcessClassroom(load_machine("awp24"), ServeOptions(port=0), parse_slots("anna,ben"), 2)
    try:
        room.start()
        (a,) = room.local.consoles  # station 1 in this process
        hb = room.handles[1]  # station 2 in the worker
        stats_b = lambda: next(s for p in room.stats() for s in p["stations"] if s["index"] == 2)  # noqa: E731
        assert wait_for(lambda: a.loop.latest is not None and stats_b()["joints"] is not None, 30)
        with chromium_browser() as (pw, browser):
            pages = []
            for url in (a.url, hb.url):
                page = browser.new_context(viewport={"width": 800, "height": 500}).new_page()
                page.goto(url)
                pages.append(page)
            text = lambda p: p.evaluate("() => document.body.innerText")  # noqa: E731
            assert wait_for(lambda: "station 1: anna" in text(pages[0]), 90)
            assert wait_for(lambda: "station 2: ben" in text(pages[1]), 90)
            # station 2's trainee (in the worker) takes control in the browser (a real click)
            t_end = time.monotonic() + 90
            while stats_b()["holder"] in (None, "ground control") and time.monotonic() < t_end:
                click_button(pages[1], "take control", timeout_s=60)
                wait_for(lambda: stats_b()["holder"] is not None, 3)
            holder_b = stats_b()["holder"]
            assert holder_b not in (None, "ground control")
            # station 1's trainee lifts (viser's hold stream over the websocket)
            cl = take_control_raw(a)
            a0, b0 = joints(a), stats_b()["joints"]
            held = Holder(cl, jog_uuid(a, "lift up")).start()
            try:
                b_moved, b_neutral = [0.0] * 4, True
                t_end = time.monotonic() + 60
                while time.monotonic() < t_end and joints(a)[1] - a0[1] < 2 * DEG:
                    s = stats_b()
                    b_moved = [max(m, abs(x - y)) for m, x, y in zip(b_moved, s["joints"], b0)]
                    b_neutral &= s["neutral"]
                    time.sleep(0.05)
            finally:
                held.stop()
                cl.close()
            assert joints(a)[1] - a0[1] >= 2 * DEG, "station 1 did not lift"
            assert b_neutral, "station 2 got a valve demand while station 1 lifted"
            assert all(m < tol for m, tol in zip(b_moved, STILL)), f"station 2 moved {b_moved} while station 1 lifted"
            assert stats_b()["holder"] == holder_b
            # the instructor injects a fault into the worker's station: its trainee sees the alarm
            assert hb.do("inject", "chassis_tilt") == "chassis_tilt injected"
            assert wait_for(lambda: "tilt: chassis at" in text(pages[1]), 60), text(pages[1])[-400:]
            assert "tilt: chassis at" not in text(pages[0])
            hb.do("clear_faults")
            assert wait_for(lambda: "tilt: chassis at" not in text(pages[1]), 60)
    finally:
        room.stop()
