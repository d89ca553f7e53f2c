"""The classroom's shared display thread (:class:`awp_console.console.served.SharedDisplay`):
its frame-rate budget, the operator's floor, the machines-first back-off, the stations it skips,
and that it works in the pacer's slack. Stations here are stand-ins with the parts the display
uses (``clients``, ``frames``, ``loop.latest``, ``push_frame``); the real stations run in
tests/test_classroom.py."""

from __future__ import annotations

import threading
import time

import pytest

from awp_console.console.served import SharedDisplay
from awp_console.runtime import LoopGroup


class Ticking:
    """A machine loop that ticked since anyone looked: a new snapshot at every read."""

    @property
    def latest(self):
        return object()


class Paused:
    latest = object()  # the same snapshot for ever


class Station:
    def __init__(self, watched: bool = True, loop=None, cost_s: float = 0.0):
        self.clients = {1: None} if watched else {}
        self.loop = loop or Ticking()
        self.frames = 0
        self.cost_s = cost_s
        self.pushed_at: list[float] = []

    def push_frame(self, n: int) -> None:
        t0 = time.thread_time()
        while time.thread_time() - t0 < self.cost_s:  # a frame's CPU time
            pass
        self.frames += 1
        self.pushed_at.append(time.perf_counter())


def test_a_station_whose_frame_raises_is_stopped_and_the_others_get_their_frames():
    """One station's display frame raising: that station's display_fault (motion stops, shown:
    tests/test_console_command.py holds it on a real console) at each failing frame; the other
    stations keep their rate."""

    class Broken(Station):
        def __init__(self) -> None:
            super().__init__()
            self.faults: list[str] = []

        def push_frame(self, n: int) -> None:
            raise ValueError("broken scene")

        def display_fault(self, e: Exception) -> None:
            self.faults.append(str(e))

    broken, good = Broken(), Station()
    d = SharedDisplay([broken, good], 20.0)
    d.start()
    try:
        time.sleep(1.0)
    finally:
        d.stop()
    assert len(broken.faults) >= 3 and set(broken.faults) == {"broken scene"}
    assert 12 <= good.frames <= 24, good.frames


def test_the_rate_fits_the_cpu_budget_between_the_floor_and_the_top():
    d = SharedDisplay([Station() for _ in range(20)], 30.0, cpu_share=0.3)
    # 1 ms a frame, twice that with viser's sending, 20 stations: 0.3 / 0.04 = 7.5 Hz < the floor
    assert d.adapt(0.001, 20, 0.0, 0.0) == pytest.approx(d.FLOOR_HZ)
    assert d.budget_hz == pytest.approx(7.5)
    assert d.adapt(0.0005, 20, 0.0, 0.0) == pytest.approx(15.0)  # half the cost: twice the rate
    assert d.adapt(0.0005, 2, 0.0, 0.0) == pytest.approx(30.0)  # two stations: the top rate
    assert d.adapt(0.0005, 10, 0.0, 0.0) == pytest.approx(30.0)
    assert d.adapt(0.0005, 40, 0.0, 0.0) == pytest.approx(d.FLOOR_HZ)


def test_late_machine_ticks_push_the_display_below_the_floor_and_it_comes_back():
    d = SharedDisplay([Station()], 16.0)
    d.adapt(0.001, 1, 0.0, 0.0)
    assert d.hz == 16.0
    t = 10.0
    rates = []
    for _ in range(6):  # the pacer keeps starting late: halve every DOWN_AFTER_S
        t += d.DOWN_AFTER_S + 0.01
        rates.append(d.adapt(0.001, 1, 2 * d.LATE_HIGH_S, t))
    assert rates[:3] == [8.0, 4.0, 2.0] and rates[-1] == d.min_hz < d.FLOOR_HZ
    d.adapt(0.001, 1, 0.0, t + 0.1)
    assert d.hz == d.min_hz  # on time again, but not at once
    for _ in range(3):
        t += d.UP_AFTER_S + 0.01
        d.adapt(0.001, 1, 0.0, t)
    assert d.hz == 16.0


def test_watched_stations_get_the_rate_unwatched_and_paused_ones_nothing():
    moving = [Station() for _ in range(3)]
    idle, paused = Station(watched=False), Station(loop=Paused())
    d = SharedDisplay([*moving, idle, paused], 20.0)
    d.start()
    try:
        time.sleep(1.0)
    finally:
        d.stop()
    for s in moving:
        assert 12 <= s.frames <= 24, s.frames  # 20 Hz for 1 s (a loaded machine may lose a few)
    assert idle.frames == 0 and d.skipped > 0
    assert paused.frames == 1  # its one frame, then nothing new to show
    assert d.frames == sum(s.frames for s in (*moving, idle, paused))


def test_the_stations_frames_are_staggered_over_the_period():
    stations = [Station() for _ in range(4)]
    d = SharedDisplay(stations, 5.0)  # 200 ms period: the four 50 ms apart
    d.start()
    try:
        time.sleep(0.5)
    finally:
        d.stop()
    first = sorted(s.pushed_at[0] for s in stations)
    gaps = [b - a for a, b in zip(first, first[1:])]
    assert min(gaps) > 0.025, gaps  # not one burst


def test_with_a_pacer_frames_wait_for_its_slack():
    """After a group tick the display builds the due frames that fit before the next tick is
    due (at least one per tick, so a busy pacer cannot starve it); the others wait."""

    class Loop:
        dt_s = 0.01
        overrun_limit_s = 0.1
        _stop = threading.Event()
        _last_start_s = None
        running = False
        _group = None

        def _paced_tick(self, late, over):
            pass

    pacer = LoopGroup()
    loop = pacer.add(Loop())
    pacer._attach(loop)  # the group's pacer ticks it (100 Hz)
    starts: list[tuple[int, float]] = []  # (wake, the pacer's slack) at each frame's start

    class Watched(Station):
        def push_frame(self, n: int) -> None:
            starts.append((d.rounds, pacer.slack_s()))
            super().push_frame(n)

    stations = [Watched(cost_s=0.003) for _ in range(6)]  # 3 ms frames, 6 due at 60 Hz: more than fits
    d = SharedDisplay(stations, 60.0, pacer=pacer, cpu_share=10.0, floor_hz=60.0)
    d.start()
    try:
        time.sleep(1.0)
    finally:
        d.stop()
        pacer.close()
    later = [slack for k, (wake, slack) in enumerate(starts) if k and starts[k - 1][0] == wake]
    assert later, "no wake had room for a second frame"
    assert min(later) > d.frame_wall_s * 0.5, min(later)  # each extra frame started in the slack
    assert 0.5 * pacer.ticks <= d.frames < 6 * 60 * 0.9, (d.frames, pacer.ticks)
    assert d.rounds <= pacer.ticks + 2  # it woke with the pacer's ticks, not on its own
