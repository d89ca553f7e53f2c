"""The shaped demand through the valve's deadband: the volume a stop's tail would lose inside the
band is sent as pulses just outside it, so what the valve delivers keeps the shaper's balance."""

from __future__ import annotations

import pytest

from awp_console.config import load_machine
from awp_console.control.axis_shaper import AxisShaper
from awp_console.control.controller import Controller
from awp_console.errors import InputError
from awp_console.sim.hydraulics import deadband

RATE_HZ = 100.0
QMAX = 6.0e-4
DB = 0.02 * QMAX


def delivered(u: float) -> float:
    """What the twin's valve delivers for demand u (its deadband, sim/hydraulics.py)."""
    return deadband(u / QMAX, DB / QMAX) * QMAX


def stop_through(shaper: AxisShaper, sign: float = 1.0, ticks_after: int = 200):
    """Full flow, the 0.5 s ramp to zero, then zero: (wanted, sent) per tick."""
    wanted, sent = [], []
    ref = AxisShaper("zv", RATE_HZ, fixed=(12.0, 0.03))  # the same shaper without the treatment
    for k in range(50 + 50 + ticks_after):
        u = sign * (QMAX if k < 50 else max(0.0, QMAX * (1.0 - (k - 49) / 50)))
        wanted.append(ref.step(u, 10.0))
        sent.append(shaper.step(u, 10.0))
    return wanted, sent


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_tail_inside_the_band_is_delivered_without_steps_or_reversals(sign):
    s = AxisShaper("zv", RATE_HZ, fixed=(12.0, 0.03), deadband_m3s=DB)
    wanted, sent = stop_through(s, sign)
    dt = 1.0 / RATE_HZ
    v_want = sum(wanted) * dt
    v_plain = sum(delivered(u) for u in wanted) * dt  # untreated: the tail inside the band is lost
    v_sent = sum(delivered(u) for u in sent) * dt
    lost = abs(v_want - v_plain)
    assert lost > 0.5 * DB * dt  # the band really costs volume here
    assert abs(v_sent - v_want) < 0.6 * lost  # measured 0.52: the first step to the edge over-delivers
    for w, u in zip(wanted, sent):
        if abs(w) > DB:
            assert u == w  # outside the band: unchanged
        else:
            assert u == 0.0 or (abs(u) > DB and u * sign > 0)  # delivered, never reversed
    steps = [abs(b - a) for a, b in zip(sent, sent[1:])]
    want_steps = [abs(b - a) for a, b in zip(wanted, wanted[1:])]
    assert max(steps) <= max(max(want_steps), 1.0001 * DB)
    end = max(i for i, w in enumerate(wanted) if w != 0.0)
    assert all(u == 0.0 for u in sent[end + 4 :])


def test_a_moving_command_passes_untouched_and_bypass_resets():
    s = AxisShaper("none", RATE_HZ, deadband_m3s=DB)
    assert [s.step(-0.4 * DB, 10.0) for _ in range(5)] == [-0.4 * DB] * 5  # not a stop: as is
    s.step(0.5 * QMAX, 10.0)
    assert s.bypass(0.0) == 0.0
    assert [s.step(0.0, 10.0) for _ in range(5)] == [0.0] * 5  # nothing owed after the e-stop


def test_the_controller_uses_the_data_sheet_deadband():
    m = load_machine("awp24")
    assert m.hardware.valves.deadband_frac == 0.02
    c = Controller(m)
    assert c.shapers["lift"].deadband_m3s == pytest.approx(0.02 * m.hardware.valves.lift.max_flow_m3s)
    assert c.shapers["slew"].deadband_m3s == pytest.approx(0.02 * m.hardware.valves.slew.max_flow_m3s)


def test_a_bad_deadband_is_refused():
    with pytest.raises(InputError, match="deadband"):
        AxisShaper("none", RATE_HZ, deadband_m3s=-1.0)
