"""A position reading that is not a number, infinite or far outside its travel (a broken
sensor, a CAN "not available" value) latches a data-erratic fault naming it, and the tick ends
in a controlled stop computed on the last good values: no exception, no NaN demand, no motion
until the e-stop reset. A tilt sensor reading NaN holds motion as an alarm. Both controller
paths (compiled and ``AWP_CONTROL_JIT=0``)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from test_motion_kernel import _Rig

from awp_console.config import load_machine
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.signals import Reading

GO = OperatorCommand(mode="cartesian", sticks=(0.5, 0.2, 0.1, 0.1), enable=True)
NEUTRAL = OperatorCommand(mode="cartesian", enable=False)


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def _drive(ctl: Controller, rig: _Rig, ticks: int, k0: int, cmd: OperatorCommand, bad=None):
    out = []
    for k in range(k0, k0 + ticks):
        t = k * ctl.dt_s
        f = rig.frame(t)
        if bad is not None:
            f = dataclasses.replace(f, **{bad[0]: Reading(bad[1], t)})
        d = ctl.step(t, f, cmd)
        rig.apply(d.as_tuple()[:4], ctl.dt_s)
        out.append((d, ctl.status))
    return out


@pytest.mark.parametrize("jit", ["1", "0"])
@pytest.mark.parametrize("field", ["theta1_rad", "l_ab_m", "tele_stroke_m", "theta5_rad"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -1e300])
def test_a_broken_position_reading_latches_a_fault_and_stops(monkeypatch, machine, jit, field, value):
    monkeypatch.setenv("AWP_CONTROL_JIT", jit)
    ctl = Controller(machine, shaper="tvzv", sdc=True)
    rig = _Rig(ctl, (0.2, -1.2, 12.0, 0.1))
    moving = _drive(ctl, rig, 150, 0, GO)
    assert moving[-1][1].enabled and any(moving[-1][0].as_tuple()[:4])
    bad = _drive(ctl, rig, 150, 150, GO, (field, value))
    st = bad[0][1]
    assert not st.enabled and st.reason.startswith(f"implausible {field}: reading {value!r}"), st.reason
    assert any(f.spn and f.fmi == 2 and field in f.text for f in st.faults_active)
    i = ("theta1_rad", "l_ab_m", "tele_stroke_m", "theta5_rad").index(field)
    for d, s in bad:  # every demand finite; the stop ramps down (through the shapers)
        assert all(math.isfinite(x) for x in d.as_tuple())
        assert s.actuators[i] == moving[-1][1].actuators[i]  # computed on the last good value
    assert bad[-1][0].as_tuple()[:4] == (0.0, 0.0, 0.0, 0.0)
    healed = _drive(ctl, rig, 50, 300, GO)  # the sensor is back: latched until the reset
    assert not healed[-1][1].enabled and healed[-1][0].as_tuple()[:4] == (0.0, 0.0, 0.0, 0.0)
    ctl.reset_estop()
    _drive(ctl, rig, 5, 350, NEUTRAL)
    assert _drive(ctl, rig, 30, 355, GO)[-1][1].enabled


def test_a_tilt_sensor_reading_nan_holds_motion(machine):
    ctl = Controller(machine, shaper="tvzv", sdc=True)
    rig = _Rig(ctl, (0.2, -1.2, 12.0, 0.1))
    _drive(ctl, rig, 100, 0, GO)
    out = _drive(ctl, rig, 100, 100, GO, ("tilt_deg", math.nan))
    assert not out[-1][1].enabled and out[-1][1].reason == "tilt sensor failed: reading nan deg is not a number"
    assert out[-1][0].as_tuple()[:4] == (0.0, 0.0, 0.0, 0.0)
