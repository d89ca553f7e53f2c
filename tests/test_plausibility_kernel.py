"""The plausibility checks' compiled quiet tick (control/plausibility_kernel.py) leaves the state
and the faults exactly as the Python check does, tick by tick, over a walk that takes every
path: quiet motion, jumps, reordered samples, valve codes (fail-safe and others), flows that are
not numbers, mismatches held and short, stale and missing valve statuses, monitor mode and a
clock that goes back."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.control.kinematics import Kinematics
from awp_console.control.motion_jit import plausibility_kernel
from awp_console.control.plausibility import PlausibilityMonitor, params_from_machine
from awp_console.signals import Reading, SensorFrame, ValveStatus

pytestmark = pytest.mark.skipif(plausibility_kernel() is None, reason="numba not installed")

MACHINE = load_machine("awp24")
PARAMS = params_from_machine(MACHINE, Kinematics(MACHINE))
DT = 0.01


def _walk(seed: int, n: int):
    """(t, frame, sent, demands_applied) of ``n`` ticks: the machine follows the demanded flow
    (as the checks expect) with events sprinkled in."""
    rnd = random.Random(seed)
    ch = PARAMS.channels
    y = [0.5 * (c.lo + c.hi) for c in ch]
    q = [0.0, 0.0, 0.0, 0.0]
    t = 0.0
    applied = True
    for k in range(n):
        if k % 150 == 0:
            q = [rnd.choice([0.0, rnd.uniform(-0.6, 0.6)]) * c.max_flow_m3s for c in ch]
        if rnd.random() < 0.002:
            applied = not applied  # monitor mode and back
        if rnd.random() < 0.001:
            t = max(0.0, t - rnd.uniform(0.1, 2.0))  # the machine's clock restarted
        t += DT
        for i, c in enumerate(ch):
            rate = c.rate_per_flow_pos if q[i] >= 0.0 else c.rate_per_flow_neg
            y[i] = min(max(y[i] + q[i] * rate * DT, c.lo), c.hi)
        ys = list(y)
        ts = [t] * 4
        ev = rnd.random()
        if ev < 0.004:
            ys[rnd.randrange(4)] += rnd.choice([1.0, -1.0]) * 0.05  # a jump
        elif ev < 0.006:
            ts[rnd.randrange(4)] = t - 0.5  # an old (reordered) sample
        flows = list(q)
        codes = [0, 0, 0, 0]
        vt = t
        ev = rnd.random()
        if ev < 0.003:
            codes[rnd.randrange(4)] = rnd.choice([1, 2, 3, 4, 16])
        elif ev < 0.005:
            flows[rnd.randrange(4)] = rnd.choice([math.nan, math.inf])
        elif ev < 0.02:
            flows[1] = 0.4 * ch[1].max_flow_m3s  # a mismatch (held for a while when it repeats)
        elif ev < 0.025:
            vt = t - 1.0  # a stale valve status
        valves = () if rnd.random() < 0.003 else tuple(ValveStatus(flows[i], 0.0, 0.0, codes[i], vt) for i in range(4))
        frame = SensorFrame(t, *(Reading(ys[i], ts[i]) for i in range(4)), valves=valves)
        yield t, frame, (q[0], q[1], q[2], q[3]), applied


def _state(mon: PlausibilityMonitor) -> tuple:
    st = np.asarray(mon._st, dtype=float)
    return (tuple(np.where(np.isnan(st), -7.0, st).tolist()), mon._tick, mon.fail_safe, tuple(mon._fail_safe))


@pytest.mark.parametrize("seed", [3, 11])
def test_the_compiled_quiet_tick_is_the_python_check(monkeypatch, seed):
    fast = PlausibilityMonitor(PARAMS, DT)
    monkeypatch.setenv("AWP_CONTROL_JIT", "0")
    plain = PlausibilityMonitor(PARAMS, DT)
    assert fast._quiet is not None and plain._quiet is None
    calls = {"quiet": 0, "loud": 0}
    kernel = fast._quiet

    def counted(*args):
        code = kernel(*args)
        calls["quiet" if code == 0 else "loud"] += 1
        return code

    fast._quiet = counted
    faults = 0
    for k, (t, frame, sent, applied) in enumerate(_walk(seed, 12000)):
        fast.demands_applied = plain.demands_applied = applied
        a, b = fast.check(t, frame, sent), plain.check(t, frame, sent)
        assert a == b, f"tick {k}: {a} != {b}"
        assert _state(fast) == _state(plain), f"tick {k}: the state differs"
        faults += len(a or ())
    # both paths taken, and the walk's events seen
    assert calls["quiet"] > 3000 and calls["loud"] > 200 and faults > 20, (calls, faults)
