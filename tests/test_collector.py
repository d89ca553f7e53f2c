"""A paced loop keeps the cyclic collector's full passes short (awp_console/collector.py).

A fresh-clone run stopped a console's boom with "loop overrun 0.19 s": a full collector pass
over the test process's heap (91 ms in a console alone, up to 339 ms in the suite) held the
interpreter past the 100 ms overrun limit.
"""

from __future__ import annotations

import gc
import time

import pytest

from awp_console import collector
from awp_console.config import load_machine
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.link.twin import TwinLink
from awp_console.runtime import MachineLoop

MACHINE = load_machine("awp24")
LIFT = OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True)


def full_pass_s() -> float:
    t0 = time.perf_counter()
    gc.collect()
    return time.perf_counter() - t0


def cycle() -> list:
    """A tracked object in a reference cycle, as the scene, the server and the twin hold them."""
    x: list = []
    x.append(x)
    return x


@pytest.fixture()
def big_heap():
    """A long-lived heap whose full pass takes longer than twice the overrun limit, unfrozen."""
    assert collector.holders() == 0
    limit_s = MACHINE.controller.safety.loop_overrun_s
    heap: list = []
    while len(heap) < 3_000_000 and min(full_pass_s() for _ in range(2)) < 2 * limit_s:
        heap.extend(cycle() for _ in range(250_000))
    yield heap
    del heap
    gc.collect()


def test_hold_and_release_count_holders_and_the_last_release_unfreezes():
    assert collector.holders() == 0 and gc.get_freeze_count() == 0
    collector.hold()
    collector.hold()
    assert collector.holders() == 2 and gc.get_freeze_count() > 0
    collector.release()
    assert collector.holders() == 1 and gc.get_freeze_count() > 0  # another loop still paces
    collector.release()
    assert collector.holders() == 0 and gc.get_freeze_count() == 0
    collector.release()  # one too many: no effect, never negative
    assert collector.holders() == 0


def test_a_full_pass_while_a_loop_paces_walks_only_new_objects_and_no_tick_starts_late(big_heap):
    limit_s = MACHINE.controller.safety.loop_overrun_s
    unfrozen_s = min(full_pass_s() for _ in range(3))
    assert unfrozen_s > limit_s, f"the heap is too small to show the stall: {unfrozen_s:.3f} s"
    link = TwinLink(MACHINE)
    lp = MachineLoop(MACHINE, link, Controller(MACHINE, shaper="none"))
    lp.set_source(lambda: LIFT)
    try:
        lp.start()
        time.sleep(0.3)
        lp.max_late_s = 0.0
        passes = []
        for _ in range(5):  # what the collector does on its own when gen 2 fills up
            passes.append(full_pass_s())
            time.sleep(0.05)
        time.sleep(0.1)
        print(f"full pass: {unfrozen_s * 1e3:.0f} ms unfrozen, {max(passes) * 1e3:.1f} ms while paced")
        assert lp.overruns == 0 and lp.max_late_s < limit_s, (lp.overruns, lp.max_late_s)
        assert max(passes) < limit_s / 2
        assert lp.latest.status.enabled and not lp.latest.demands.is_neutral()  # still lifting
        assert collector.holders() == 1 and gc.get_freeze_count() >= len(big_heap)
    finally:
        lp.stop()
        link.close()
    assert collector.holders() == 0 and gc.get_freeze_count() == 0  # the heap is the collector's again


def test_a_second_loop_starting_freezes_without_a_full_pass_that_would_stall_the_first():
    """Only the first holder collects (before it paces); a later one only freezes: a full pass
    then would walk everything made since the first froze, with the first loop waiting."""
    a, b = (MachineLoop(MACHINE, TwinLink(MACHINE), Controller(MACHINE, shaper="none")) for _ in range(2))
    full_passes = []

    def on_pass(phase, info):
        if phase == "start" and info["generation"] == 2:
            full_passes.append(info)

    try:
        gc.callbacks.append(on_pass)
        a.start()
        assert len(full_passes) == 1 and collector.holders() == 1  # a's own, before it paced
        frozen_a = gc.get_freeze_count()
        made_since = [cycle() for _ in range(1000)]
        full_passes.clear()
        b.start()
        assert not full_passes and collector.holders() == 2
        assert gc.get_freeze_count() >= frozen_a + len(made_since)  # b's objects frozen too
        b.stop()
        assert collector.holders() == 1 and gc.get_freeze_count() > 0  # a still paces
    finally:
        gc.callbacks.remove(on_pass)
        for lp in (a, b):
            lp.stop()
            lp.link.close()
    assert collector.holders() == 0 and gc.get_freeze_count() == 0
