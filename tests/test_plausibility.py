"""Sensor plausibility: each fault injected, on the pure checks and on the flexible twin.

On the twin the faults are injected at the link boundary (a TwinLink whose sensor frames or valve
command are altered, as a faulty laser, valve node or spool would alter them); the metrics use the
twin's ground truth, the controller sees only the frames.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from awp_console.config import load_machine
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.control.kinematics import Joints, Kinematics
from awp_console.control.plausibility import (
    FMI_ERRATIC,
    FMI_NOT_AS_COMMANDED,
    SPN_READING,
    SPN_VALVE,
    PlausibilityMonitor,
    params_from_machine,
)
from awp_console.link.twin import TwinLink
from awp_console.runtime import MachineLoop
from awp_console.signals import Reading, SensorFrame, ValveDemands, ValveStatus

MACHINE = load_machine("awp24")
KIN = Kinematics(MACHINE)
PARAMS = params_from_machine(MACHINE, KIN)
DT = 0.01


def frame(t: float, y: tuple[float, float, float, float], flows=None, fault: int = 0) -> SensorFrame:
    valves = (
        () if flows is None else tuple(ValveStatus(q, 0.0, 0.0, fault if i == 1 else 0, t) for i, q in enumerate(flows))
    )
    return SensorFrame(t, Reading(y[0], t), Reading(y[1], t), Reading(y[2], t), Reading(y[3], t), valves=valves)


Y0 = (0.2, 2.4, 3.0, 0.1)  # theta1, l_ab, stroke, theta5: mid-travel


def run_checks(mon, n, y_of_k, flows_of_k=None, sent=(0.0, 0.0, 0.0, 0.0), fault: int = 0):
    out = []
    for k in range(n):
        out += (
            mon.check(k * DT, frame(k * DT, y_of_k(k), None if flows_of_k is None else flows_of_k(k), fault), sent)
            or []
        )
    return out


def test_the_top_speeds_come_from_valve_flow_and_areas():
    lift = MACHINE.hardware.lift_cylinder
    q = MACHINE.hardware.valves.lift.max_flow_m3s
    ch = PARAMS.channels[1]
    assert ch.reading == "l_ab_m" and ch.v_max == pytest.approx(q / lift.area_annulus_m2)
    slew = PARAMS.channels[0]
    assert slew.v_max == pytest.approx(
        MACHINE.hardware.valves.slew.max_flow_m3s / MACHINE.hardware.slew_drive.flow_per_rad_m3
    )


def test_motion_at_top_speed_as_the_flow_says_is_no_fault():
    mon = PlausibilityMonitor(PARAMS, DT)
    v = PARAMS.channels[1].v_max
    qa = -MACHINE.hardware.valves.lift.max_flow_m3s  # retracting at full flow: the fastest l_ab
    faults = run_checks(
        mon,
        300,
        lambda k: (Y0[0], Y0[1] - v * k * DT, Y0[2], Y0[3]),
        lambda k: (0.0, qa, 0.0, 0.0),
        sent=(0.0, qa, 0.0, 0.0),
    )
    assert faults == []


def test_a_jump_faster_than_the_actuator_is_data_erratic():
    mon = PlausibilityMonitor(PARAMS, DT)
    faults = run_checks(
        mon, 50, lambda k: (Y0[0], Y0[1] + (0.3 if k >= 20 else 0.0), Y0[2], Y0[3]), lambda k: (0.0, 0.0, 0.0, 0.0)
    )
    assert (faults[0].spn, faults[0].fmi) == (SPN_READING["l_ab_m"], FMI_ERRATIC)
    assert faults[0].text.startswith("implausible l_ab_m: data erratic (FMI 2)")


def test_a_jump_within_top_speed_and_noise_is_no_fault():
    mon = PlausibilityMonitor(PARAMS, DT)
    ch = PARAMS.channels[2]
    step = 0.9 * (ch.v_max * PARAMS.speed_margin * DT + ch.jump_noise)  # just inside the limit, one tick
    faults = mon.check(0.0, frame(0.0, Y0, (0.0,) * 4), (0.0,) * 4) or []
    faults += mon.check(DT, frame(DT, (Y0[0], Y0[1], Y0[2] + step, Y0[3]), (0.0,) * 4), (0.0,) * 4) or []
    assert not [f for f in faults if f.fmi == FMI_ERRATIC]


def test_motion_nobody_commanded_is_a_fault():
    """The telescope reading creeps (a drifting laser or a leaking cylinder) while the valves
    report no flow: slower than any jump check, caught by reading vs flow."""
    mon = PlausibilityMonitor(PARAMS, DT)
    drift = 0.5 * PARAMS.channels[2].v_max  # half the top speed, smoothly
    faults = run_checks(mon, 200, lambda k: (Y0[0], Y0[1], Y0[2] + drift * k * DT, Y0[3]), lambda k: (0.0,) * 4)
    assert faults and (faults[0].spn, faults[0].fmi) == (SPN_READING["tele_stroke_m"], FMI_NOT_AS_COMMANDED)
    assert all(f.fmi != FMI_ERRATIC for f in faults)


def test_motion_opposite_to_the_demand_is_a_fault_without_valve_status():
    mon = PlausibilityMonitor(PARAMS, DT)
    q = 0.5 * MACHINE.hardware.valves.slew.max_flow_m3s
    v = q / MACHINE.hardware.slew_drive.flow_per_rad_m3
    faults = run_checks(mon, 200, lambda k: (Y0[0] - v * k * DT, *Y0[1:]), None, sent=(q, 0.0, 0.0, 0.0))
    assert faults and (faults[0].spn, faults[0].fmi) == (SPN_READING["theta1_rad"], FMI_NOT_AS_COMMANDED)


def test_valve_fault_code_is_a_fault():
    """A valve fault bit beyond the fail-safe ones (bit 0 stale, bit 1 invalid command) latches."""
    mon = PlausibilityMonitor(PARAMS, DT)
    faults = run_checks(mon, 3, lambda k: Y0, lambda k: (0.0,) * 4, fault=4)
    assert (faults[0].spn, faults[0].fmi) == (SPN_VALVE["lift"], FMI_NOT_AS_COMMANDED)
    assert faults[0].text == "valve lift: fault code 4 (FMI 7)"


@pytest.mark.parametrize("applied", [True, False])
@pytest.mark.parametrize("q", [math.nan, math.inf])
def test_a_valve_flow_reading_that_is_not_a_number_is_a_fault(applied, q):
    """NaN fails every comparison: it used to pass the flow check silently and turn the axis's
    motion check off for good (its travel NaN). Now a data-erratic valve fault, in both modes."""
    mon = PlausibilityMonitor(PARAMS, DT)
    mon.demands_applied = applied
    faults = run_checks(mon, 12, lambda k: Y0, lambda k: (0.0, q if k >= 4 else 0.0, 0.0, 0.0))
    bad = [f for f in faults if f.spn == SPN_VALVE["lift"]]
    assert bad and (bad[0].fmi, bad[0].text) == (
        FMI_ERRATIC,
        f"valve lift: flow reading {q!r} m^3/s is not a number (FMI 2)",
    )
    assert all(math.isfinite(x) for x in mon.travel)  # the motion check goes on


def test_valve_flow_mismatch_held_for_the_window_is_a_fault():
    mon = PlausibilityMonitor(PARAMS, DT)
    q = 0.5 * MACHINE.hardware.valves.lift.max_flow_m3s  # the valve delivers flow nobody demanded
    faults = run_checks(mon, 100, lambda k: Y0, lambda k: (0.0, q if k >= 10 else 0.0, 0.0, 0.0))
    mismatch = [f for f in faults if f.spn == SPN_VALVE["lift"]]
    assert mismatch and mismatch[0].text.startswith("valve lift: flow mismatch")
    # a shorter mismatch (below flow_window_s) is a transient, not a fault
    mon = PlausibilityMonitor(PARAMS, DT)
    n_short = int(0.5 * PARAMS.flow_window_s / DT)
    faults = run_checks(mon, 100, lambda k: Y0, lambda k: (0.0, q if 10 <= k < 10 + n_short else 0.0, 0.0, 0.0))
    assert not [f for f in faults if f.spn == SPN_VALVE["lift"]]


def test_a_shortfall_at_an_end_stop_is_no_fault():
    """Demanding retract with the telescope at its stop: the valve delivers nothing, rightly."""
    mon = PlausibilityMonitor(PARAMS, DT)
    q = -0.5 * MACHINE.hardware.valves.tele.max_flow_m3s
    lo = PARAMS.channels[2].lo
    faults = run_checks(mon, 200, lambda k: (Y0[0], Y0[1], lo, Y0[3]), lambda k: (0.0,) * 4, sent=(0.0, 0.0, q, 0.0))
    assert faults == []
    mon = PlausibilityMonitor(PARAMS, DT)  # the same shortfall mid-travel is a valve not responding
    faults = run_checks(mon, 200, lambda k: Y0, lambda k: (0.0,) * 4, sent=(0.0, 0.0, q, 0.0))
    assert any(f.spn == SPN_VALVE["tele"] for f in faults)


# -- on the twin --------------------------------------------------------------------------------
class FaultyTwin(TwinLink):
    """The twin with injectable faults from link time ``t_fault`` on."""

    def __init__(self, machine, **kw):
        super().__init__(machine, **kw)
        self.t_fault = math.inf
        self.laser_offset_m = 0.0  # lift laser reads this much long
        self.laser_drift_mps = 0.0  # lift laser drifts at this rate
        self.valve_fault = 0  # the lift valve node reports this fault code
        self.stuck_lift_m3s = 0.0  # the lift spool delivers this flow whatever it is told

    def _receive(self, timeout_s):
        f = super()._receive(timeout_s)
        dt = f.t_s - self.t_fault
        if dt < 0:
            return f
        r = f.l_ab_m
        off = self.laser_offset_m + self.laser_drift_mps * max(0.0, r.t_s - self.t_fault)
        if off:
            f = dataclasses.replace(f, l_ab_m=Reading(r.value + off, r.t_s))
        if self.valve_fault:
            v = list(f.valves)
            v[1] = v[1]._replace(fault=self.valve_fault)
            f = dataclasses.replace(f, valves=tuple(v))
        return f

    def _send(self, demands):
        if self.stuck_lift_m3s and self.time_s >= self.t_fault:
            demands = demands._replace(lift_m3s=self.stuck_lift_m3s)
        super()._send(demands)


@pytest.fixture()
def twin():
    link = FaultyTwin(MACHINE)
    loop = MachineLoop(MACHINE, link, Controller(MACHINE, shaper="tvzv", sdc=True))
    loop.run(1.0, OperatorCommand("cartesian", enable=True))
    yield loop
    link.close()


def inject(loop, cmd, **fault):
    """Set the fault from now on, run 4 s; returns (snapshots, t_fault)."""
    link = loop.link
    link.t_fault = link.time_s
    for k, v in fault.items():
        setattr(link, k, v)
    return loop.run(4.0, cmd), link.t_fault


def time_to_zero_flow(snaps, t0):
    """(demand, true valve flow) reach zero, s after t0."""
    td = next(
        s.t_s
        for s in snaps
        if s.demands.is_neutral() and all(s2.demands.is_neutral() for s2 in snaps[snaps.index(s) :])
    )
    tv = next(s.t_s for s in snaps if all(abs(q) < 1e-7 for q in s.truth.valve_flows_m3s) and s.t_s >= td)
    return td - t0, tv - t0


def test_lift_laser_offset_while_holding_in_cartesian_stops_with_the_tip_still(twin):
    """The issue's case: the lift laser reads 0.3 m long (valid frames, in range) while the
    controller holds the tip in cartesian mode. Before: the tip moved 1.14 m in 3 s."""
    hold = OperatorCommand("cartesian", enable=True)
    p0 = twin.run(0.5, hold)[-1].truth.tip
    snaps, t0 = inject(twin, hold, laser_offset_m=0.3)
    moved = max(math.dist(p0, s.truth.tip) for s in snaps)
    assert moved < 0.05, moved
    first = next(s for s in snaps if not s.status.enabled)
    assert first.t_s - t0 <= 0.05  # the first tick with the new reading
    assert first.status.reason.startswith("implausible l_ab_m: data erratic (FMI 2)")
    assert (SPN_READING["l_ab_m"], FMI_ERRATIC) in [(f.spn, f.fmi) for f in first.fault_codes]
    assert all(not s.status.enabled for s in snaps[snaps.index(first) :])  # latched
    td, tv = time_to_zero_flow(snaps, t0)
    assert td < 1.0 and tv < 1.2
    # latched until the e-stop reset; after it, motion is allowed again
    twin.controller.reset_estop()
    assert twin.run(0.2, hold)[-1].status.enabled


def test_lift_laser_offset_while_lifting_stops_the_lift(twin):
    lift = OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True)
    twin.run(1.5, lift)
    snaps, t0 = inject(twin, lift, laser_offset_m=0.3)
    td, tv = time_to_zero_flow(snaps, t0)
    assert td <= MACHINE.controller.safety.stop_ramp_s + 0.5 and tv <= td + 0.3
    assert snaps[-1].status.reason.startswith("implausible l_ab_m")


def test_a_drifting_lift_laser_is_caught_as_motion_not_as_commanded(twin):
    """A slow drift (20 mm/s, under the lift's top speed): the controller, holding X_d, would
    follow it; reading vs valve flow disagrees and stops it."""
    hold = OperatorCommand("cartesian", enable=True)
    p0 = twin.run(0.5, hold)[-1].truth.tip
    snaps, t0 = inject(twin, hold, laser_drift_mps=0.02)
    first = next(s for s in snaps if not s.status.enabled)
    assert first.status.reason.startswith("implausible l_ab_m: moved")
    assert (SPN_READING["l_ab_m"], FMI_NOT_AS_COMMANDED) in [(f.spn, f.fmi) for f in first.fault_codes]
    assert max(math.dist(p0, s.truth.tip) for s in snaps) < 0.3


def test_a_valve_node_fault_code_stops_motion(twin):
    lift = OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True)
    twin.run(1.5, lift)
    snaps, t0 = inject(twin, lift, valve_fault=5)
    first = next(s for s in snaps if not s.status.enabled)
    assert first.status.reason == "valve lift: fault code 5 (FMI 7)"
    assert first.t_s - t0 <= 0.05
    td, tv = time_to_zero_flow(snaps, t0)
    assert td < 1.0


def test_a_stuck_open_lift_spool_is_a_flow_mismatch(twin):
    """The lift spool delivers flow nobody demanded (the operator holds still, enable released):
    the ECU sees the valve's measured flow and stops (and would dump the supply on a real
    machine; here the mismatch latches and every other valve stays at zero)."""
    still = OperatorCommand("open_loop", enable=False)
    twin.run(0.5, still)
    snaps, t0 = inject(twin, still, stuck_lift_m3s=3e-4)
    hit = next(s for s in snaps if s.status.faults)
    assert hit.status.faults[0].startswith("valve lift: flow mismatch")
    assert hit.t_s - t0 <= PARAMS.flow_window_s + 0.15
    assert (SPN_VALVE["lift"], FMI_NOT_AS_COMMANDED) in [(f.spn, f.fmi) for f in hit.fault_codes]


def test_no_false_trip_in_a_random_stick_run_with_payload_changes():
    """60 s of random sticks in both modes, e-stops and payload changes: no plausibility fault."""
    import random

    rng = random.Random(7)
    link = TwinLink(MACHINE)
    loop = MachineLoop(MACHINE, link, Controller(MACHINE))
    t = 0.0
    faults: set[str] = set()
    while t < 60.0:
        mode = rng.choice(["open_loop", "cartesian"])
        sticks = tuple(rng.choice([0.0, rng.uniform(-1.0, 1.0)]) for _ in range(4))
        dur = rng.uniform(0.3, 3.0)
        if rng.random() < 0.15:
            link.set_payload(rng.uniform(0.0, MACHINE.rated_payload_kg))
        estop = rng.random() < 0.05
        for s in loop.run(dur, OperatorCommand(mode, sticks, enable=rng.random() < 0.9, estop=estop)):
            faults.update(s.status.faults)
            faults.update(s.faults)
        if estop:
            loop.controller.reset_estop()
        t += dur
    link.close()
    assert faults == set()
    assert ValveDemands  # the module's records are the link's
    assert Joints


def test_a_valve_in_fail_safe_holds_motion_without_latching():
    """Code 1 (the valve node went neutral: its command was stale, e.g. before the ECU's first
    frame or after a stall of the ECU) holds motion while reported; it is not a valve defect."""
    mon = PlausibilityMonitor(PARAMS, DT)
    faults = run_checks(mon, 8, lambda k: Y0, lambda k: (0.0,) * 4, fault=1)
    assert faults == [] and mon.fail_safe is not None
    assert mon.fail_safe.text == "valve lift: fail-safe, command stale at the valve (code 1)"
    run_checks(mon, 8, lambda k: Y0, lambda k: (0.0,) * 4, fault=0)
    assert mon.fail_safe is None


def test_a_valve_in_fail_safe_on_the_twin_stops_until_it_clears_and_a_neutral_command(twin):
    lift = OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True)
    twin.run(1.0, lift)
    snaps, t0 = inject(twin, lift, valve_fault=1)
    first = next(s for s in snaps if not s.status.enabled)
    assert first.t_s - t0 <= 0.05 and first.status.reason.startswith("valve lift: fail-safe")
    assert snaps[-1].status.faults == () and snaps[-1].demands.is_neutral()  # held, not latched
    twin.link.valve_fault = 0
    assert not twin.run(0.2, lift)[-1].status.enabled  # cleared, but the stick is still deflected
    twin.run(0.05, OperatorCommand("open_loop", enable=True))
    assert twin.run(0.3, lift)[-1].status.enabled


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("loop_overrun_s", 0.0, "expected > 0"),
        ("loop_overrun_s", 5.0, "expected <= 1"),
        ("plausibility.speed_margin", 0.5, "expected >= 1"),
        ("plausibility.flow_tol_frac", 2.0, "expected <= 1"),
        ("plausibility.motion_window_s", "long", "wrong type"),
        ("plausibility.bogus", 1.0, "unknown key"),
    ],
)
def test_the_safety_keys_are_checked_against_their_bounds(tmp_path, key, value, words):
    from pathlib import Path

    import yaml

    from awp_console.config import read_yaml
    from awp_console.errors import ConfigError

    raw = read_yaml(Path(MACHINE.source))
    raw["controller"].pop("shaper_calibration_file", None)
    d = raw["controller"]["safety"]
    *parents, last = key.split(".")
    for k in parents:
        d = d[k]
    d[last] = value
    p = tmp_path / "machine.yaml"
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match=f"controller.safety.{key}: .*{words}"):
        load_machine(p)
