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


def stop_through(shaper: AxisShaper, ticks_after: int = 200) -> tuple[list[float], list[float]]:
    """Full flow, the 0.5 s ramp to zero, then zero: (wanted, sent) per tick."""
    wanted, sent = [], []
    ref = AxisShaper("zv", RATE_HZ, fixed=(12.0, 0.03))  # the same shaper without the treatment
    for k in range(50 + 50 + ticks_after):
        u = QMAX if k < 50 else max(0.0, QMAX * (1.0 - (k - 49) / 50))
        wanted.append(ref.step(u, 10.0))
        sent.append(shaper.step(u, 10.0))
    return wanted, sent


def test_the_volume_inside_the_band_is_delivered_and_the_stop_still_ends():
    s = AxisShaper("zv", RATE_HZ, fixed=(12.0, 0.03), deadband_m3s=DB)
    wanted, sent = stop_through(s)
    dt = 1.0 / RATE_HZ
    v_want = sum(wanted) * dt
    v_plain = sum(delivered(u) for u in wanted) * dt  # untreated: the tail inside the band is lost
    v_sent = sum(delivered(u) for u in sent) * dt
    lost = v_want - v_plain
    bound = 0.5 * 1.05 * DB * dt  # half a pulse over one tick
    assert lost > bound  # the band really costs volume here
    assert abs(v_sent - v_want) <= bound + 1e-15
    # outside the band the demand passes unchanged; every pulse is outside the band
    for w, u in zip(wanted, sent):
        if abs(w) > DB:
            assert u == w
        else:
            assert u == 0.0 or abs(u) > DB
    # the stop: exactly zero within a few ticks of the shaped command's end
    end = max(i for i, w in enumerate(wanted) if w != 0.0)
    assert all(u == 0.0 for u in sent[end + 4 :])


def test_the_treatment_follows_the_sign_and_resets_on_bypass():
    s = AxisShaper("none", RATE_HZ, deadband_m3s=DB)
    out = [s.step(-0.4 * DB, 10.0) for _ in range(10)]
    assert all(u == 0.0 or u == pytest.approx(-1.05 * DB) for u in out)
    assert sum(out) == pytest.approx(-4.0 * DB, abs=0.6 * DB)
    s.step(-0.4 * DB, 10.0)
    assert s.bypass(0.0) == 0.0
    assert [s.step(0.0, 10.0) for _ in range(5)] == [0.0] * 5  # nothing owed after the e-stop


def test_the_controller_uses_the_data_sheet_deadband():
    m = load_machine("awp24")
    assert m.hardware.valves.deadband_frac == 0.02
    c = Controller(m)
    assert c.shapers["lift"]._db == pytest.approx(0.02 * m.hardware.valves.lift.max_flow_m3s)
    assert c.shapers["slew"]._db == pytest.approx(0.02 * m.hardware.valves.slew.max_flow_m3s)


def test_a_bad_deadband_is_refused():
    with pytest.raises(InputError, match="deadband"):
        AxisShaper("none", RATE_HZ, deadband_m3s=-1.0)
