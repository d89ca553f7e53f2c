"""The display frame woken by the machine tick past its slot (awp_console.console.pacing.TickWake):
a console whose loop runs builds its frames right after a tick, on the display's grid at its
full rate; one whose loop stopped (the instructor's pause) gets its frames on the timer alone.
One core is busy elsewhere (a busy-loop subprocess), as on an ordinary loaded PC."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from awp_console.config import load_machine
from awp_console.link import open_link


@pytest.fixture()
def console():
    from awp_console.console.app import Console, ServeOptions

    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    m = load_machine("awp24")
    c = Console(m, open_link("twin", m), ServeOptions(port=0), port=0)
    c.start()
    try:
        yield c
    finally:
        c.stop()
        busy.kill()
        busy.wait()


def _frames_over(c, seconds: float) -> tuple[float, int, int]:
    w = c.tick_wake
    time.sleep(1.0)
    f0, k0, t0, w0 = c.frames, w.woken, w.timed_out, time.monotonic()
    time.sleep(seconds)
    return (c.frames - f0) / (time.monotonic() - w0), w.woken - k0, w.timed_out - t0


def test_frames_follow_the_ticks_at_the_full_rate_and_the_timer_when_the_loop_stops(console):
    c = console
    hz, woken, timed_out = _frames_over(c, 3.0)
    assert 28.5 <= hz <= 31.0, hz  # the display's grid at 30 Hz: no extra frame, none lost
    assert woken >= 0.9 * (woken + timed_out), (woken, timed_out)
    c.loop.stop()  # no more ticks
    hz, woken, timed_out = _frames_over(c, 2.0)
    assert 28.0 <= hz <= 31.0, hz
    assert woken == 0 and timed_out >= 55, (woken, timed_out)
