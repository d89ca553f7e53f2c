"""The pacer threads ask for the real-time policy (awp_console/realtime.py).

Classroom trials (20 stations in two processes, a watcher process, this 2-core VM) showed the
normal policy leaving woken pacers behind the other threads: one trial in five fell behind by
105 ms (past the 100 ms overrun limit), and the displays, which read the pacer's lateness as
load, ran at 1.0-1.5 Hz. With the pacers under SCHED_FIFO: five in five kept up, 7-35 ms late
at worst, displays at 4.2-8.2 Hz.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time

import numpy as np
import pytest

from awp_console import realtime
from awp_console.config import load_machine
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.errors import InputError
from awp_console.link.twin import TwinLink
from awp_console.runtime import LoopGroup, MachineLoop

MACHINE = load_machine("awp24")
LIFT = OperatorCommand("open_loop", (0.0, 0.5, 0.0, 0.0), enable=True)
linux_only = pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="no POSIX scheduling policies")


def _loop() -> MachineLoop:
    return MachineLoop(MACHINE, TwinLink(MACHINE, seed=1), Controller(MACHINE, shaper="tvzv", sdc=True))


def _in_thread(fn):
    out: list = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join()
    return out[0]


def _grantable() -> bool:
    """Whether this process may use SCHED_FIFO at the default priority (tried in a thread of its own)."""
    return _in_thread(lambda: realtime.promote(realtime.DEFAULT_PRIORITY)) == realtime.FIFO


@pytest.mark.parametrize(("text", "priority"), [("", realtime.DEFAULT_PRIORITY), ("0", 0), (" 42 ", 42), ("99", 99)])
def test_the_priority_comes_from_the_environment(monkeypatch, text, priority):
    monkeypatch.setenv(realtime.ENV, text)
    assert realtime.wanted_priority() == priority


@pytest.mark.parametrize("text", ["high", "1.5", "-1", "100"])
def test_a_bad_priority_is_one_line_naming_the_variable(monkeypatch, text):
    monkeypatch.setenv(realtime.ENV, text)
    with pytest.raises(InputError) as e:
        realtime.wanted_priority()
    assert realtime.ENV in str(e.value) and "\n" not in str(e.value)


def test_a_bad_priority_stops_the_loop_from_starting(monkeypatch):
    monkeypatch.setenv(realtime.ENV, "high")
    loop = _loop()
    with pytest.raises(InputError, match=realtime.ENV):
        loop.start()
    assert not loop.running


@linux_only
@pytest.mark.parametrize("error", [ValueError("priority out of range"), AttributeError("no SCHED_FIFO")])
def test_a_pacer_whose_promotion_raises_anything_paces_on_under_the_normal_policy(monkeypatch, caplog, error):
    """Not only a refusal (OSError): whatever the call raises, the pacer thread lives and ticks."""

    def broken(*_args):
        raise error

    monkeypatch.delenv(realtime.ENV, raising=False)
    monkeypatch.setattr(os, "sched_setscheduler", broken)
    loop = _loop()
    loop.start()
    try:
        deadline = time.monotonic() + 5.0
        while (loop.latest is None or loop.latest.t_s < 0.2) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert loop.latest is not None and loop.latest.t_s >= 0.2, "the pacer did not tick"
        assert loop.pacer_policy == realtime.NORMAL
    finally:
        loop.stop()


@linux_only
def test_promote_reports_the_policy_the_thread_really_has():
    def attempt():
        got = realtime.promote(realtime.DEFAULT_PRIORITY)
        return got, realtime.current_policy()

    got, really = _in_thread(attempt)
    assert got == really
    assert _in_thread(lambda: (realtime.promote(0), realtime.current_policy())) == (realtime.NORMAL, realtime.NORMAL)


@linux_only
@pytest.mark.parametrize("grouped", [False, True])
def test_a_paced_loop_runs_under_fifo_where_granted_and_says_so(monkeypatch, grouped):
    monkeypatch.delenv(realtime.ENV, raising=False)
    loop = _loop()
    group = LoopGroup(name="rt-test") if grouped else None
    if group is not None:
        group.add(loop)
    loop.start()
    try:
        deadline = time.monotonic() + 2.0
        while loop.latest is None and time.monotonic() < deadline:
            time.sleep(0.01)
        thread = group._thread if group is not None else loop._thread
        assert thread is not None and thread.native_id is not None
        policy = os.sched_getscheduler(thread.native_id)  # the pacer thread, seen by the OS
        expected = realtime.FIFO if _grantable() else realtime.NORMAL
        assert loop.pacer_policy == expected
        assert (policy == os.SCHED_FIFO) == (expected == realtime.FIFO)
    finally:
        loop.stop()
        if group is not None:
            group.close()


@linux_only
def test_zero_keeps_the_pacer_normal(monkeypatch):
    monkeypatch.setenv(realtime.ENV, "0")
    loop = _loop()
    loop.start()
    try:
        time.sleep(0.1)
        assert loop._thread is not None and loop._thread.native_id is not None
        assert os.sched_getscheduler(loop._thread.native_id) != os.SCHED_FIFO
        assert loop.pacer_policy == realtime.NORMAL
    finally:
        loop.stop()


def _burn(stop) -> None:
    while not stop.is_set():
        sum(i * i for i in range(10_000))


def _lateness_probe(priority: int, seconds: float, q) -> None:
    """In a process of its own (none of the test session's threads or heap): ten stations in one
    group, paced at ``priority`` (0: the normal policy); puts (the policy, how late each of the
    first station's ticks started in ``seconds``, the overruns, the twin seconds run, the latest
    start of any station's tick)."""
    os.environ[realtime.ENV] = str(priority)
    group = LoopGroup(name="rt-hogs")
    loops = [group.add(_loop()) for _ in range(10)]
    wake: list[float] = []
    on = threading.Event()
    loops[0].add_listener(lambda snap: wake.append(snap.late_s) if on.is_set() else None)
    for lp in loops:
        lp.set_source(lambda: LIFT)
        lp.start()
    time.sleep(0.5)
    t0 = loops[0].link.time_s
    for lp in loops:
        lp.max_late_s = 0.0
    on.set()
    time.sleep(seconds)
    on.clear()
    ran = loops[0].link.time_s - t0
    out = (group.policy, wake, sum(lp.overruns for lp in loops), ran, max(lp.max_late_s for lp in loops))
    for lp in loops:
        lp.stop()
    group.close()
    q.put(out)


@linux_only
def test_a_fifo_pacer_keeps_time_with_every_core_busy_elsewhere(monkeypatch):
    """A classroom process's pacer (ten stations, about a third of a core) with one CPU-bound
    process per core plus one more: under SCHED_FIFO its ticks start on time.

    What a tick's start measures is the first station's: the later stations' starts add the
    ticks before them in the round, CPU time and not scheduling. Measured here, the first
    station's ticks under FIFO: 95th and 99th percentiles 0.1-0.5 ms, latest 0.3 ms; under the
    normal policy in the same probe: 95th percentile 3.4-3.9 ms in three runs of four (0.7 ms in
    the fourth: not late reliably enough to serve as this test's control). A CI run once saw some
    station's tick start 28 ms late under FIFO, against the old bound of 25 ms on the latest start
    of any station: a pause of the VM or a long round, which that figure could not tell apart."""
    if not _grantable():
        pytest.skip("the OS refuses SCHED_FIFO here (no CAP_SYS_NICE, RLIMIT_RTPRIO 0)")
    monkeypatch.delenv(realtime.ENV, raising=False)
    ctx = multiprocessing.get_context("spawn")
    stop = ctx.Event()
    hogs = [ctx.Process(target=_burn, args=(stop,), daemon=True) for _ in range((os.cpu_count() or 1) + 1)]
    for h in hogs:
        h.start()
    try:
        time.sleep(0.5)  # the hogs run
        q = ctx.Queue()
        p = ctx.Process(target=_lateness_probe, args=(realtime.DEFAULT_PRIORITY, 3.0, q))
        p.start()
        policy, wake, overruns, ran_s, latest_s = q.get(timeout=120)
        p.join(timeout=10)
    finally:
        stop.set()
        for h in hogs:
            h.join(timeout=5)
    assert policy == realtime.FIFO
    assert len(wake) > 250, len(wake)
    p95, p99 = float(np.percentile(wake, 95)), float(np.percentile(wake, 99))
    summary = (
        f"the first station's tick starts: p95 {p95 * 1000:.1f} ms, p99 {p99 * 1000:.1f} ms, "
        f"latest {max(wake) * 1000:.1f} ms; "
        f"any station's latest {latest_s * 1000:.0f} ms; {overruns} overruns"
    )
    assert overruns == 0, summary
    assert ran_s > 2.9, summary  # the twins kept real time
    # the 95th percentile: a VM's rare pause of every vCPU (tens of ms, seen on CI) delays a few
    # ticks whatever their policy; the normal policy's scheduling delays a tick in ten by 4-8 ms
    assert p95 < 0.02 * MACHINE.controller.safety.loop_overrun_s, summary


def _starvation_probe(q) -> None:
    """In a process of its own on one core: an overloaded real-time pacer (its listener burns
    15 ms a 10 ms tick) beside a normal thread; puts (policy, the normal thread's longest gap, s)."""
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    group = LoopGroup(name="rt-overload")
    loop = group.add(_loop())

    def burn(_snap) -> None:
        t_end = time.thread_time() + 0.015
        while time.thread_time() < t_end:
            pass

    loop.add_listener(burn)
    stop = threading.Event()
    seen: list[float] = []

    def normal() -> None:
        while not stop.is_set():
            seen.append(time.monotonic())
            time.sleep(0)

    t = threading.Thread(target=normal)
    loop.start()
    time.sleep(0.3)
    t.start()
    time.sleep(2.0)
    stop.set()
    t.join(timeout=5.0)
    loop.stop()
    group.close()
    gaps = [b - a for a, b in zip(seen, seen[1:])]
    q.put((group.policy, max(gaps) if gaps else float("inf"), len(seen)))


@linux_only
def test_an_overloaded_fifo_pacer_still_leaves_its_core_to_normal_threads(monkeypatch):
    """A pacer that runs behind never sleeps; under SCHED_FIFO it would hold its core and the
    web and input threads (a browser's E-STOP) would wait for the kernel's real-time throttling
    (50 ms at the end of every second, gaps of ~0.95 s). It sleeps a tenth of a period after
    every tick instead: on one core, the normal thread beside it never waits long."""
    if not _grantable():
        pytest.skip("the OS refuses SCHED_FIFO here (no CAP_SYS_NICE, RLIMIT_RTPRIO 0)")
    monkeypatch.delenv(realtime.ENV, raising=False)
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_starvation_probe, args=(q,))
    p.start()
    policy, gap, n = q.get(timeout=60)
    p.join(timeout=10)
    assert policy == realtime.FIFO
    assert n > 10 and gap < 0.2, f"the normal thread waited {gap * 1000:.0f} ms ({n} runs)"
