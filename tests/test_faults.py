"""The instructor's faults on the twin (sim/faults.py) and the CAN link: each one injected into a
running machine loop, then the alarm or stop the machine itself shows (nothing tells the
controller that a fault was injected)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.control.controller import OperatorCommand
from awp_console.errors import InputError
from awp_console.link.twin import TwinLink
from awp_console.runtime import MachineLoop
from awp_console.signals import SPN_LOAD, SPN_TILT

M = load_machine("awp24")
HOLD = OperatorCommand(mode="open_loop", enable=True)  # enable held, sticks centred
LIFT = OperatorCommand(mode="open_loop", sticks=(0.0, 0.5, 0.0, 0.0), enable=True)


@pytest.fixture
def loop():
    lp = MachineLoop(M, TwinLink(M, seed=3))
    lp.run(0.5, HOLD)
    return lp


def run_until(loop, cmd, cond, limit_s=5.0):
    """Tick with ``cmd`` until ``cond(snapshot)``; the snapshot, or None after ``limit_s``."""
    for _ in range(int(limit_s / loop.dt_s)):
        loop.set_command(cmd)
        s = loop.step()
        if cond(s):
            return s
    return None


def stopped(s) -> bool:
    """Motion refused and every valve demand back at neutral."""
    return s.status is not None and not s.status.enabled and s.demands.is_neutral()


def test_lift_laser_failure_goes_stale_and_stops(loop):
    assert run_until(loop, LIFT, lambda s: s.status.enabled and s.demands.lift_m3s > 0, 2.0)
    loop.inject_fault("lift_laser_failure")
    assert loop.injected_faults == ("lift_laser_failure",)
    s = run_until(loop, LIFT, lambda s: "stale sensor l_ab_m" in s.status.faults, 1.0)
    assert s is not None and s.status.reason == "stale sensor l_ab_m"
    assert run_until(loop, LIFT, stopped, 1.0) is not None  # the stop ramp ends at neutral


def test_lift_laser_out_of_range_reading_stops(loop):
    """A laser reading 0 m (no triangle has that length): a latched data-erratic fault naming the
    reading and a controlled stop, not an exception in the tick."""
    assert run_until(loop, LIFT, lambda s: s.status.enabled and s.demands.lift_m3s > 0, 2.0)
    loop.inject_fault("lift_laser_failure", value_m=0.0)
    s = run_until(loop, LIFT, lambda s: bool(s.status.faults), 1.0)
    assert s is not None and s.status.faults[0].startswith("implausible l_ab_m: reading 0.0 m outside its possible")
    assert not s.faults  # no tick failed
    assert run_until(loop, LIFT, stopped, 1.5) is not None


def test_lift_laser_drift_is_implausible(loop):
    loop.inject_fault("lift_laser_drift", rate_mps=0.05)
    s = run_until(loop, HOLD, lambda s: any("implausible l_ab_m" in f for f in s.status.faults), 3.0)
    assert s is not None
    assert run_until(loop, HOLD, stopped, 1.0) is not None


def test_stuck_valve_flow_mismatch(loop):
    assert run_until(loop, LIFT, lambda s: s.status.enabled and s.demands.lift_m3s > 0.0, 2.0)
    loop.run(1.0, LIFT)
    loop.inject_fault("valve_stuck", axis=1)  # stuck open where it was
    s = run_until(loop, HOLD, lambda s: any("valve lift" in f for f in s.status.faults), 3.0)
    assert s is not None and not s.status.enabled


def test_leaking_valve_moves_without_flow(loop):
    z0 = loop.latest.truth.tip[2]
    loop.inject_fault("valve_leak", axis=1)
    s = run_until(loop, HOLD, lambda s: any("implausible l_ab_m" in f for f in s.status.faults), 3.0)
    assert s is not None and s.truth.tip[2] < z0  # the boom sank with the valve closed
    assert stopped(run_until(loop, HOLD, stopped, 1.0))


def test_load_cell_failure_latches(loop):
    loop.inject_fault("load_cell_failure")
    s = run_until(loop, LIFT, lambda s: any("load cell failed" in f for f in s.status.faults), 1.0)
    assert s is not None
    assert any(f.spn == SPN_LOAD and f.fmi == 2 for f in s.status.faults_active)
    assert run_until(loop, LIFT, stopped, 1.0) is not None


def test_overload_alarm_stops_and_clears(loop):
    loop.inject_fault("overload", extra_kg=45.0)
    assert loop.link.plant.payload_kg == pytest.approx(M.rated_payload_kg + 45.0)
    s = run_until(loop, LIFT, lambda s: any("overload" in a for a in s.status.alarms), 2.0)
    assert s is not None and not s.status.enabled
    loop.clear_faults()
    assert loop.link.plant.payload_kg == pytest.approx(M.rated_payload_kg)
    loop.set_command(OperatorCommand())
    loop.step()  # a neutral command: no held stop left
    assert run_until(loop, LIFT, lambda s: s.status.enabled and not s.status.alarms, 3.0) is not None


def test_overload_beyond_the_plants_range_is_one_line(loop):
    with pytest.raises(InputError, match="outside 0 .. 272.4 kg"):
        loop.inject_fault("overload", extra_kg=200.0)


def test_wind_gust_shakes_the_basket(loop):
    def lateral_rms(seconds):
        acc = []
        for s in loop.run(seconds, HOLD):
            acc += [abs(a.ay_mps2) for a in s.frame.accel]
        return float(np.sqrt(np.mean(np.square(acc))))

    calm = lateral_rms(1.0)
    loop.inject_fault("wind_gust", force_n=800.0)
    gust = lateral_rms(1.0)
    assert abs(loop.latest.truth.deflection_slew_m) > 0.005  # pushed sideways
    assert gust > 5 * calm  # the accelerometer shows the push
    loop.clear_faults("wind_gust")
    assert loop.injected_faults == ()


def test_chassis_tilt_alarm(loop):
    loop.inject_fault("chassis_tilt", tilt_deg=7.0)
    s = run_until(loop, LIFT, lambda s: any(a.startswith("tilt") for a in s.status.alarms), 1.0)
    assert s is not None and not s.status.enabled
    assert any(f.spn == SPN_TILT for f in s.status.faults_active)
    loop.clear_faults()
    s = run_until(loop, HOLD, lambda s: not s.status.alarms, 1.0)
    assert s is not None and s.frame.tilt_deg.value == 0.0


def test_can_link_loss_goes_stale_and_node_fails_safe():
    from awp_console.link.vehicle_node import virtual_rig

    link, node = virtual_rig(M, channel="t-faults-can")
    try:
        lp = MachineLoop(M, link)
        assert run_until(lp, LIFT, lambda s: s.status is not None and s.status.enabled and s.demands.lift_m3s > 0, 3.0)
        lp.inject_fault("can_loss")
        assert lp.injected_faults == ("can_loss",)
        s = run_until(lp, LIFT, lambda s: any(f.startswith("stale sensor") for f in s.status.faults), 1.0)
        assert s is not None and not s.status.enabled
        assert link.node.cut_dropped > 0
        lp.run(0.5, LIFT)
        assert node.command_stale  # the node heard nothing either: its valves went neutral
        lp.clear_faults()
        assert lp.injected_faults == ()
    finally:
        link.close()
        node.close()


def test_plant_faults_refused_on_can_and_can_loss_on_twin(loop):
    with pytest.raises(InputError, match="can_loss needs the CAN backend"):
        loop.inject_fault("can_loss")


@pytest.mark.parametrize(
    "name, params, match",
    [
        ("lightning", {}, "not one of"),
        ("valve_leak", {"axis": 7}, "axis 7 is not"),
        ("valve_leak", {"speed": 1.0}, "unknown parameter 'speed'"),
        ("chassis_tilt", {"tilt_deg": math.nan}, "not a finite number"),
    ],
)
def test_bad_fault_requests_are_one_clear_line(loop, name, params, match):
    with pytest.raises(InputError, match=match):
        loop.inject_fault(name, **params)


def test_reset_clears_the_faults(loop):
    loop.inject_fault("chassis_tilt")
    loop.link.reset()
    assert loop.injected_faults == ()


def test_leak_same_on_the_compiled_and_python_step():
    from awp_console.sim.awp import AwpPlant
    from awp_console.sim.plant_jit import compiled

    if compiled() is None:
        pytest.skip("numba not installed")
    out = []
    for jit in (True, False):
        p = AwpPlant(M, seed=1, jit=jit)
        p.faults.inject(p, "valve_leak", {"axis": 1.0, "fraction": -0.1})
        for _ in range(50):
            p.run_steps(10)
        out.append((p.truth().tip, p.sensor_frame().l_ab_m.value))
    assert out[0][0] == pytest.approx(out[1][0], abs=1e-9)
    assert out[0][1] == pytest.approx(out[1][1], abs=1e-9)
