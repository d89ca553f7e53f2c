"""The control loop's command path and clock: commands expire, a failing source stops motion at
once, overruns stop motion, faults reach the link every tick. Each fault injected for real: a
source that raises or stalls, a SIGSTOP of the whole process, a listener that raises.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import threading
import time

import pytest

from awp_console.config import load_machine
from awp_console.control.controller import FMI_STALE, SPN_COMMAND, SPN_LOOP, Controller, OperatorCommand
from awp_console.link.twin import TwinLink
from awp_console.runtime import LoopGroup, MachineLoop, StampedCommand
from awp_console.signals import ValveDemands

MACHINE = load_machine("awp24")
SAFETY = MACHINE.controller.safety
QMAX_LIFT = MACHINE.hardware.valves.lift.max_flow_m3s
LIFT = OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True)
NEUTRAL_ENABLED = OperatorCommand("open_loop", enable=True)


class RecordingTwin(TwinLink):
    """The twin, recording what the loop reports for DM1."""

    def __init__(self, machine, **kw):
        super().__init__(machine, **kw)
        self.reported: list[tuple] = []

    def _report_faults(self, faults):
        self.reported.append(faults)


@pytest.fixture()
def loop():
    link = RecordingTwin(MACHINE)
    lp = MachineLoop(MACHINE, link, Controller(MACHINE, shaper="none"))
    lp.run(0.3)
    yield lp
    lp.stop()
    link.close()


def codes(snap):
    return [(f.spn, f.fmi) for f in snap.fault_codes]


def wait_for(cond, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


def test_a_command_set_once_expires_in_batch_link_time(loop):
    loop.set_command(LIFT)
    snaps = loop.run(2.0)
    t0 = snaps[0].t_s
    moving = [s for s in snaps if s.status.enabled]
    assert moving and max(s.t_s for s in moving) - t0 == pytest.approx(SAFETY.deadman_timeout_s, abs=0.015)
    stale = [s for s in snaps if s.command_age_s > SAFETY.deadman_timeout_s]
    assert stale and all(not s.status.enabled and s.status.reason == "command stale" for s in stale)
    assert all((SPN_COMMAND, FMI_STALE) in codes(s) and "command stale" in s.faults for s in stale)
    assert snaps[-1].demands.is_neutral()
    t_zero = next(s.t_s for s in stale if s.demands.is_neutral()) - (stale[0].t_s - 0.01)
    assert t_zero <= SAFETY.stop_ramp_s + 0.02  # ramped to zero from full lift
    # a fresh moving command does not restart motion: a neutral command re-arms first
    assert not loop.run(0.2, LIFT)[-1].status.enabled
    assert loop.run(0.05, NEUTRAL_ENABLED)[-1].status.reason == ""
    assert loop.run(0.2, LIFT)[-1].status.enabled


def test_run_with_a_command_holds_it_for_the_whole_run(loop):
    snaps = loop.run(3.0, LIFT)
    assert all(s.status.enabled for s in snaps) and all(s.command_age_s == 0.0 for s in snaps)
    assert snaps[-1].demands.lift_m3s == pytest.approx(QMAX_LIFT)


def test_run_for_ticks_as_run_does_and_keeps_only_the_last_snapshot():
    """Two fresh twins, one driven by run and one by run_for: the listeners see the same ticks
    (demands, status), and run_for's one snapshot is run's last."""
    seen: dict[str, list] = {"run": [], "run_for": []}
    last = {}
    for how in seen:
        link = TwinLink(MACHINE, seed=3)
        lp = MachineLoop(MACHINE, link, Controller(MACHINE, shaper="tvzv"))
        lp.add_listener(lambda s, out=seen[how]: out.append((s.t_s, s.demands, s.status.u_s, s.status.reason)))
        if how == "run":
            snaps = lp.run(1.5, LIFT) + lp.run(0.8)  # the second part unstamped: the command expires
            last[how] = snaps[-1]
        else:
            assert lp.run_for(1.5, LIFT) is not None
            last[how] = lp.run_for(0.8)
            assert lp.run_for(0.004) is None  # rounds to no tick
        link.close()
    assert len(seen["run"]) == 230 and seen["run"] == seen["run_for"]
    assert last["run"].demands == last["run_for"].demands and last["run_for"].status.reason == "command stale"


def test_a_loop_without_truth_leaves_it_out_of_its_snapshots_and_ticks_alike():
    snaps = {}
    for truth in (True, False):
        link = TwinLink(MACHINE, seed=5)
        lp = MachineLoop(MACHINE, link, Controller(MACHINE, shaper="none"), truth=truth)
        snaps[truth] = lp.run(0.5, LIFT)
        link.close()
    assert all(s.truth is not None for s in snaps[True]) and all(s.truth is None for s in snaps[False])
    assert [s.demands for s in snaps[True]] == [s.demands for s in snaps[False]]


def test_a_stale_command_that_is_not_enabled_is_plain_neutral(loop):
    loop.set_command(OperatorCommand("open_loop"))
    s = loop.run(1.0)[-1]
    assert s.status.reason == "enable released" and s.fault_codes == () and s.faults == ()


def test_the_source_is_pulled_every_tick_and_stamped_commands_age(loop):
    calls = []

    def source():
        calls.append(loop.link.time_s)
        return StampedCommand(LIFT, 0.0, loop.link.time_s - 0.6)  # arrived 0.6 s ago

    loop.set_source(source)
    snaps = loop.run(0.1)
    assert len(calls) == 10 and all(s.status.reason == "command stale" for s in snaps)
    assert snaps[0].command_age_s == pytest.approx(0.6)
    loop.set_source(None)  # back to the set_command slot
    loop.set_command(OperatorCommand("open_loop"))  # a neutral command re-arms
    loop.run(0.05)
    loop.set_source(lambda: LIFT)  # a bare command counts as made just now
    assert loop.run(0.2)[-1].status.enabled


def test_a_failing_source_makes_the_command_neutral_at_once_and_is_logged(loop, caplog):
    """The issue's deadman bypass: a bad GUI value makes the input code raise KeyError while the
    holder lifts. Before, the last command stayed in force for 12 s and more."""
    state = {"bad": False}

    def source():  # the console's command builder, say
        speeds = {"creep": 0.25, "normal": 1.0}
        return OperatorCommand(
            "open_loop", (0.0, 1.0, 0.0, 0.0), enable=True, speed=speeds["bogus" if state["bad"] else "normal"]
        )

    loop.set_source(source)
    before = loop.run(1.5)[-1]
    assert before.status.enabled and before.demands.lift_m3s == pytest.approx(QMAX_LIFT)
    state["bad"] = True
    with caplog.at_level(logging.ERROR, logger="awp_console.runtime"):
        snaps = loop.run(1.0)
    first = snaps[0]
    assert not first.status.enabled and first.command.enable is False  # neutral at once
    assert first.status.reason == "command source failed: KeyError: 'bogus'"
    assert "command source failed: KeyError: 'bogus'" in first.faults
    assert (SPN_COMMAND, 2) in codes(first) and loop.link.reported[-len(snaps)] == first.fault_codes
    assert first.demands.lift_m3s < before.demands.lift_m3s  # the ramp down has begun
    t_zero = next(s.t_s for s in snaps if s.demands.is_neutral()) - before.t_s
    assert t_zero <= SAFETY.stop_ramp_s + 0.02
    recs = [r for r in caplog.records if r.name == "awp_console.runtime"]
    assert len(recs) == 1  # once per onset, not 100 times a second
    text = recs[0].getMessage()
    assert "Traceback (most recent call last)" in text and "in source" in text and "KeyError: 'bogus'" in text
    state["bad"] = False  # recovered: still stopped until a neutral command
    assert not loop.run(0.2)[-1].status.enabled
    loop.set_source(lambda: NEUTRAL_ENABLED)
    loop.run(0.05)
    loop.set_source(source)
    assert loop.run(0.2)[-1].status.enabled


def test_a_source_returning_garbage_is_a_source_failure(loop):
    loop.set_source(lambda: StampedCommand("lift!", 0.0, 0.0))
    s = loop.run(0.05)[-1]
    assert s.status.reason.startswith("command source failed: TypeError") and s.demands.is_neutral()


def test_faults_are_reported_to_the_link_every_tick(loop):
    loop.link.reported.clear()
    snaps = loop.run(0.5, LIFT) + loop.run(0.5, OperatorCommand("open_loop", estop=True))
    assert len(loop.link.reported) == len(snaps)
    assert all(r == s.fault_codes for r, s in zip(loop.link.reported, snaps))
    assert snaps[-1].status.reason == "e-stop"


def test_a_listener_exception_is_logged_with_its_traceback_and_shown(loop, caplog):
    def bad(snap):
        raise RuntimeError("plot broke")

    loop.add_listener(bad)
    with caplog.at_level(logging.ERROR, logger="awp_console.runtime"):
        loop.step()
        s = loop.step()
    assert "listener: RuntimeError: plot broke" in s.faults and (SPN_LOOP, 12) in codes(s)
    assert any("Traceback" in r.getMessage() and "plot broke" in r.getMessage() for r in caplog.records)


# -- paced: the monotonic clock ----------------------------------------------------------------
class Recorder:
    def __init__(self):
        self.snaps = []
        self.wall = []  # monotonic time of each tick's end
        self.lock = threading.Lock()

    def __call__(self, snap):
        with self.lock:
            self.snaps.append(snap)
            self.wall.append(time.monotonic())

    def all(self):
        with self.lock:
            return list(self.snaps)


def test_paced_a_command_set_once_expires_on_the_monotonic_clock(loop):
    rec = Recorder()
    loop.add_listener(rec)
    loop.start()
    t_set = time.monotonic()
    loop.set_command(LIFT)
    assert wait_for(lambda: loop.latest.status.reason == "command stale", 10.0)
    elapsed = time.monotonic() - t_set
    assert SAFETY.deadman_timeout_s <= elapsed < SAFETY.deadman_timeout_s + 1.0
    assert wait_for(lambda: loop.latest.demands.is_neutral(), 5.0)
    loop.stop()
    stale = [s for s in rec.all() if s.command_age_s > SAFETY.deadman_timeout_s]
    assert stale and all(not s.status.enabled for s in stale)


def test_paced_a_stalled_tick_is_an_overrun_that_stops_motion(loop):
    """A source that stalls 0.3 s once (a GC pause, a blocked call): the next tick starts late,
    motion stops (the ramp runs on for the lost time), no catch-up burst, shown and counted."""
    state = {"stall": False}

    def source():
        if state["stall"]:
            state["stall"] = False
            time.sleep(0.3)
        return LIFT

    rec = Recorder()
    loop.add_listener(rec)
    loop.set_source(source)
    loop.start()
    assert wait_for(lambda: loop.latest.status.enabled and loop.latest.status.u[1] == pytest.approx(QMAX_LIFT), 10.0)
    n_before = loop.overruns
    state["stall"] = True
    assert wait_for(lambda: loop.overruns > n_before, 10.0)
    assert wait_for(lambda: loop.latest.demands.is_neutral(), 5.0)
    snaps = rec.all()
    i = next(k for k, s in enumerate(snaps) if s.late_s >= 0.25)
    late = snaps[i]
    assert not late.status.enabled and late.status.reason.startswith("loop overrun 0.")
    assert (SPN_LOOP, FMI_STALE) in codes(late) and late.status.reason in late.faults
    assert late.overruns == n_before + 1
    # the stop ramp ran on for the lost time: at most what is left of a ramp begun at the stall
    assert late.status.u[1] <= QMAX_LIFT * max(0.0, 1.0 - late.late_s / SAFETY.stop_ramp_s) + 1e-12
    after = snaps[i:]
    assert all(not s.status.enabled for s in after)  # held: the source still says "lift"
    assert all(s.status.u[1] <= a.status.u[1] + 1e-12 for a, s in zip(after, after[1:]))  # only down
    # no burst of catch-up ticks: in the 0.2 s after the late tick the loop keeps its pace
    t_late = rec.wall[i]
    burst = [w for w in rec.wall[i + 1 :] if w - t_late <= 0.2]
    assert len(burst) <= 0.2 / loop.dt_s + 2
    loop.set_source(lambda: NEUTRAL_ENABLED)
    assert wait_for(lambda: loop.latest.status.reason == "", 5.0)
    loop.set_source(lambda: LIFT)
    assert wait_for(lambda: loop.latest.status.enabled, 5.0)


@pytest.mark.parametrize("grouped", [False, True])
def test_paced_a_tick_that_starts_late_within_the_limit_says_how_late(loop, grouped):
    """A source that stalls 40 ms once, under the 100 ms overrun limit: the next tick's snapshot
    says how late it started, motion goes on, nothing is counted as an overrun (the classroom's
    load figures and the real-time test read this lateness)."""
    state = {"stall": False}

    def source():
        if state["stall"]:
            state["stall"] = False
            time.sleep(0.04)
        return StampedCommand(LIFT, time.monotonic(), loop.link.time_s)

    group = LoopGroup(name="late-test") if grouped else None
    if group is not None:
        group.add(loop)
    rec = Recorder()
    loop.add_listener(rec)
    loop.set_source(source)
    loop.start()
    try:
        assert wait_for(lambda: loop.latest.status.enabled, 10.0)
        n = len(rec.all())
        state["stall"] = True
        assert wait_for(lambda: len(rec.all()) > n + 20, 10.0)
        after = rec.all()[n:]
        late = max(s.late_s for s in after)
        assert 0.02 < late < SAFETY.loop_overrun_s
        assert loop.overruns == 0 and all(s.status.enabled for s in after)
    finally:
        loop.stop()
        if group is not None:
            group.close()


def test_paced_a_sigstop_of_the_process_sends_zero_flow_on_the_first_tick_after_it(loop):
    """The whole process stopped for 1 s (SIGSTOP, then SIGCONT from a child process). Before,
    the first tick ran enabled on 1 s old data and the valve node applied full lift."""
    rec = Recorder()
    loop.add_listener(rec)
    loop.set_source(lambda: LIFT)
    loop.start()
    assert wait_for(lambda: loop.latest.status.enabled and loop.latest.status.u[1] == pytest.approx(QMAX_LIFT), 10.0)
    waker = subprocess.Popen(["sh", "-c", f"sleep 1; kill -CONT {os.getpid()}"])
    os.kill(os.getpid(), signal.SIGSTOP)
    waker.wait(timeout=10)
    assert wait_for(lambda: any(s.late_s >= 0.9 for s in rec.all()), 5.0)
    snaps = rec.all()
    i = next(k for k, s in enumerate(snaps) if s.late_s >= 0.9)
    first = snaps[i]
    assert first.demands.is_neutral() and not first.status.enabled  # zero flow at once
    # the reason names the time lost (the waker's "sleep 1" starts before the SIGSTOP lands, so
    # a little under 1 s is possible: 0.99 s was seen)
    assert first.status.reason == f"loop overrun {first.late_s:.2f} s" and first.overruns >= 1
    assert all(s.demands.is_neutral() for s in snaps[i:])


# -- group mode: one pacer thread for many loops (the classroom) --------------------------------
class BreakableTwin(RecordingTwin):
    """The twin whose ground-truth read raises while ``broken`` (past the loop's own guards), and
    which keeps the demands the loop last sent to its valves."""

    def __init__(self, machine, **kw):
        super().__init__(machine, **kw)
        self.broken = False
        self.sent: ValveDemands | None = None

    def send_demands(self, demands):
        self.sent = demands
        super().send_demands(demands)

    def truth(self):
        if self.broken:
            raise RuntimeError("truth read failed")
        return super().truth()


@pytest.fixture()
def group():
    g = LoopGroup()
    loops = []
    for _ in range(3):
        lp = MachineLoop(MACHINE, BreakableTwin(MACHINE), Controller(MACHINE, shaper="none"))
        lp.run(0.3)
        loops.append(g.add(lp))
    yield g, loops
    for lp in loops:
        lp.stop()
        lp.link.close()
    g.close()


def lifting(lp) -> bool:
    s = lp.latest
    return s is not None and s.status.enabled and s.status.u[1] == pytest.approx(QMAX_LIFT)


def drive(loops, sources, tries: int = 5) -> None:
    """Get every loop lifting from ``sources``; an overrun on the way (a scheduling stall of
    this shared machine) holds motion, so re-arm with a neutral command and try again."""
    for _ in range(tries):
        for lp in loops:
            lp.set_source(lambda: NEUTRAL_ENABLED)
        assert wait_for(lambda: all(lp.latest is not None and lp.latest.status.reason == "" for lp in loops), 10.0)
        for lp, src in zip(loops, sources):
            lp.set_source(src)
        if wait_for(lambda: all(lifting(lp) for lp in loops), 3.0):
            return
    raise AssertionError(f"not lifting: {[(lp.overruns, lp.latest.status.reason) for lp in loops]}")


def test_group_paces_every_loop_in_one_thread(group):
    g, loops = group
    before = threading.active_count()
    for lp in loops:
        lp.start()
    assert threading.active_count() == before + 1 and all(lp.running for lp in loops)
    t0 = [lp.link.time_s for lp in loops]
    w0 = time.monotonic()
    assert wait_for(lambda: all(lp.link.time_s - t >= 1.0 for lp, t in zip(loops, t0)), 10.0)
    wall = time.monotonic() - w0
    for lp, t in zip(loops, t0):  # paced: link time follows the wall clock, not the CPU
        assert lp.link.time_s - t <= wall + 0.05


def test_group_a_station_whose_tick_raises_stops_only_that_station(group, caplog):
    g, (a, b, c) = group
    for lp in (a, b, c):
        lp.start()
    drive((a, b, c), [lambda: LIFT] * 3)
    with caplog.at_level(logging.ERROR, logger="awp_console.runtime"):
        b.link.broken = True
        assert wait_for(lambda: any("truth read failed" in f for f in b.loop_faults), 5.0)
        assert wait_for(lambda: b.link.sent is not None and b.link.sent.is_neutral(), 5.0)
        snap = b.latest  # the fault shows in the station's snapshot, valves neutral
        assert any("loop tick failed: RuntimeError: truth read failed" in f for f in snap.faults)
        assert snap.demands.is_neutral()
        # the others keep their pace and their motion meanwhile
        ta, tc = a.link.time_s, c.link.time_s
        assert wait_for(lambda: a.link.time_s > ta + 0.3 and c.link.time_s > tc + 0.3, 5.0)
        assert lifting(a) and lifting(c) and not a.loop_faults and not c.loop_faults
        assert b.link.sent.is_neutral()
    assert any("Traceback" in r.getMessage() and "truth read failed" in r.getMessage() for r in caplog.records)
    # repaired: the station stays stopped while its source still says "lift" (held until neutral)
    b.link.broken = False
    t = b.link.time_s
    assert wait_for(lambda: b.link.time_s > t + 0.2, 5.0)
    assert not b.latest.status.enabled and b.latest.demands.is_neutral()
    b.set_source(lambda: NEUTRAL_ENABLED)
    assert wait_for(lambda: b.latest.status.reason == "", 5.0)
    b.set_source(lambda: LIFT)
    assert wait_for(lambda: lifting(b), 5.0)


def test_group_every_station_command_expires(group):
    g, loops = group
    recs = [Recorder() for _ in loops]
    for lp, rec in zip(loops, recs):
        lp.add_listener(rec)
        lp.start()
    t_set = time.monotonic()
    for lp in loops:
        lp.set_command(LIFT)  # once: the pacer ticks on, the command ages on the clock
    assert wait_for(lambda: all(lp.latest.status.reason == "command stale" for lp in loops), 10.0)
    elapsed = time.monotonic() - t_set
    assert SAFETY.deadman_timeout_s <= elapsed < SAFETY.deadman_timeout_s + 1.0
    assert wait_for(lambda: all(lp.latest.demands.is_neutral() for lp in loops), 5.0)
    for rec in recs:
        snaps = rec.all()
        assert any(s.status.enabled for s in snaps)  # it moved before it expired
        stale = [s for s in snaps if s.command_age_s > SAFETY.deadman_timeout_s]
        assert stale and all(not s.status.enabled for s in stale)


def test_group_a_late_tick_is_an_overrun_for_every_station(group):
    """One station's source stalls 0.3 s once: every station's next tick starts late, each one
    counts an overrun and stops motion; the pacer resyncs (no catch-up burst)."""
    g, loops = group
    state = {"stall": False}

    def stalling():
        if state["stall"]:
            state["stall"] = False
            time.sleep(0.3)
        return LIFT

    recs = []
    for lp in loops:
        rec = Recorder()
        lp.add_listener(rec)
        recs.append(rec)
        lp.start()
    drive(loops, [stalling if i == 1 else (lambda: LIFT) for i in range(len(loops))])
    before = [lp.overruns for lp in loops]
    g_before = g.overruns
    seen = [len(rec.all()) for rec in recs]
    state["stall"] = True
    assert wait_for(lambda: all(lp.overruns > n for lp, n in zip(loops, before)), 10.0)
    assert g.overruns > g_before
    for lp, rec, n, k in zip(loops, recs, before, seen):
        late = next(s for s in rec.all()[k:] if s.late_s >= 0.25)
        assert late.overruns == n + 1 and not late.status.enabled
        assert late.status.reason.startswith("loop overrun 0.") and (SPN_LOOP, FMI_STALE) in codes(late)
        assert wait_for(lambda lp=lp: lp.latest.demands.is_neutral(), 5.0)
    t_late = recs[0].wall[next(k for k, s in enumerate(recs[0].all()) if s.late_s >= 0.25)]
    burst = [w for w in recs[0].wall if 0 < w - t_late <= 0.2]
    assert len(burst) <= 0.2 / loops[0].dt_s + 2


def test_group_stop_leaves_the_pacer_and_start_rejoins(group):
    g, (a, b, c) = group
    for lp in (a, b, c):
        lp.start()
    assert wait_for(lambda: all(lp.latest is not None and lp.latest.t_s > 0.5 for lp in (a, b, c)), 10.0)
    b.stop()
    assert not b.running and b not in g.members
    t_b, t_a = b.link.time_s, a.link.time_s
    assert wait_for(lambda: a.link.time_s > t_a + 0.3, 5.0)
    assert b.link.time_s == t_b
    b.start()
    assert wait_for(lambda: b.link.time_s > t_b + 0.2, 5.0)


def test_group_refuses_a_loop_of_another_period(group):
    g, _ = group
    lp = MachineLoop(MACHINE, RecordingTwin(MACHINE), Controller(MACHINE, shaper="none"))
    lp.dt_s = 2 * lp.dt_s
    with pytest.raises(ValueError, match="control period"):
        g.add(lp)
    lp.link.close()
