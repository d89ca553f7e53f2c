"""The fast controller tick gives what the plain tick gave (issue 15): a seeded closed-loop run on
the twin, driven by :class:`awp_console.control.controller.Controller`, with the reference tick
(tests/ref_tick/, the controller's modules as they were before the fast paths) stepped in lockstep
on the same sensor frames and commands. Every tick's valve demands and status must be the same
floats (exactly), through Cartesian moves with both time-varying shapers and SDC, open loop, a
shaper switch, a released enable, an overload, a drifting sensor (a latched fault), a stale
command, an e-stop and its reset."""

from __future__ import annotations

import math

import pytest
from ref_tick.controller import CartesianTarget as RefTarget
from ref_tick.controller import Controller as RefController
from ref_tick.controller import OperatorCommand as RefCommand
from ref_tick.kinematics import Pose as RefPose

from awp_console.config import load_machine
from awp_console.control.controller import CartesianTarget, Controller, OperatorCommand
from awp_console.control.kinematics import Pose
from awp_console.link.twin import TwinLink
from awp_console.runtime import MachineLoop
from awp_console.sim.plant_base import PlantJoints

MACHINE = load_machine("awp24")
STICKS = ((0.5, 0.0, 0.3, 0.0), (0.0, 0.4, 0.0, 0.3), (-0.4, 0.0, -0.3, 0.0), (0.0, -0.4, 0.2, -0.3))


def _command(k: int) -> tuple[dict, float]:
    """(OperatorCommand fields, its age) of tick k of the 10 s script (100 Hz)."""
    s = STICKS[(k // 80) % 4]
    if k < 250:
        return {"mode": "cartesian", "sticks": s, "enable": True}, 0.0
    if k < 300:
        return {"mode": "open_loop", "sticks": (0.3, -0.5, 0.2, 0.4), "enable": True, "speed": 0.6}, 0.0
    if k < 330:
        return {"mode": "cartesian", "sticks": s, "enable": False}, 0.0  # released: the stop ramp
    if k < 400:
        return {"mode": "cartesian", "sticks": s, "enable": True, "speed": 0.5}, 0.0
    if k < 420:
        return {"mode": "cartesian", "sticks": s, "enable": True}, 0.8  # stale: held until neutral
    if k < 425:
        return {"mode": "cartesian", "enable": False}, 0.0  # neutral re-arms
    if 600 <= k < 605:
        return {"mode": "cartesian", "sticks": s, "enable": True, "estop": True}, 0.0
    return {"mode": "cartesian", "sticks": s, "enable": True}, 0.0


def _same(a, b, what: str) -> None:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return
    assert a == b, f"{what}: fast {a!r} != reference {b!r}"


def _status_fields(st) -> dict:
    keys = (
        "t_s mode enabled joints actuators sag_rad x_d u u_s shaping shaper sdc payload_kg estop_latched "
        "clamped alarms faults reason faults_active notes"
    ).split()
    return {k: getattr(st, k) for k in keys}


def _envelope(k: int) -> tuple[dict, float]:
    """From near the basket's yaw limit and the floor: down and yawing into them (the rate
    limit's braking zones), out, then a scripted target out of reach."""
    if k >= 800:  # a scripted target beyond the reach (X_d clamped) and faster than the actuators
        x = 11.0 + 0.2 * (k - 800)
        return {"mode": "cartesian", "enable": True, "target": ((x, 0.5, -1.0, 1.2), (20.0, 0.0, 0.0, 0.0))}, 0.0
    sticks = (0.0, 0.0, -1.0, 1.0) if k < 500 else (1.0, 0.3, 0.0, 0.0)
    return {"mode": "cartesian", "sticks": sticks, "enable": True}, 0.0


def _commands(fields: dict) -> tuple[OperatorCommand, RefCommand]:
    """The same command for the fast and the reference controller (each its own classes)."""
    target = fields.pop("target", None)
    if target is None:
        return OperatorCommand(**fields), RefCommand(**fields)
    (pose, rate), note = target, "scripted"
    return (
        OperatorCommand(**fields, target=CartesianTarget(Pose(*pose), Pose(*rate), note)),
        RefCommand(**fields, target=RefTarget(RefPose(*pose), RefPose(*rate), note)),
    )


# where each script starts: the twin's start pose, or near the yaw limit (80 deg) and the floor
_START = {_command: None, _envelope: PlantJoints(0.0, math.radians(-95.0), 10.0, math.radians(74.0))}


@pytest.mark.parametrize(
    ("script", "sdc", "events"), [(_command, True, True), (_command, False, True), (_envelope, True, False)]
)
def test_fast_tick_equals_the_reference_tick_over_a_closed_loop_run(script, sdc, events):
    link = TwinLink(MACHINE, seed=7, initial=_START[script])
    fast = Controller(MACHINE, shaper="tvzv", sdc=sdc)
    ref = RefController(MACHINE, shaper="tvzv", sdc=sdc)
    loop = MachineLoop(MACHINE, link, fast)
    ref.plausibility.demands_applied = fast.plausibility.demands_applied
    enabled = faulted = 0
    clamped = flagged = 0
    for k in range(1000):  # 10 s at 100 Hz
        if not events:
            fields, age = script(k)
            t = link.time_s
            frame = link.read_sensors(timeout_s=0.0)
            c_fast, c_ref = _commands(fields)
            d_fast = fast.step(t, frame, c_fast, age)
            d_ref = ref.step(t, frame, c_ref, age)
            _compare(k, d_fast, d_ref, fast, ref)
            clamped += fast.status.clamped
            flagged += any("faster than the actuators" in n for n in fast.status.notes)
            link.send_demands(d_fast)
            link.advance(loop.dt_s)
            continue
        if k == 450:
            for c in (fast, ref):
                c.set_shaper("zvd")  # bumpless switch (the delays shrink, then grow)
        if k == 520:
            for c in (fast, ref):
                c.set_shaper("tvzv")
        if k == 540:
            link.set_payload(1.2 * MACHINE.rated_payload_kg)  # the load cell reads an overload
        if k == 590:
            link.set_payload(0.5 * MACHINE.rated_payload_kg)
        if k == 700:
            for c in (fast, ref):
                c.reset_estop()
        if k == 800:
            link.inject_fault("lift_laser_drift", rate_mps=0.05)
        fields, age = script(k)
        t = link.time_s
        frame = link.read_sensors(timeout_s=0.0)
        c_fast, c_ref = _commands(fields)
        d_fast = fast.step(t, frame, c_fast, age)
        d_ref = ref.step(t, frame, c_ref, age)
        _compare(k, d_fast, d_ref, fast, ref)
        enabled += fast.status.enabled
        faulted += bool(fast.status.faults)
        link.send_demands(d_fast)
        link.report_faults(fast.status.faults_active)
        link.advance(loop.dt_s)
    if events:  # the script went where it was meant to: motion most of the time, a latched fault at the end
        assert enabled > 500
        assert faulted > 0 and fast.status.faults
    else:  # X_d was held at the envelope, the scripted target flagged
        assert clamped > 0 and not fast.status.faults
        assert flagged > 0


def _compare(k: int, d_fast, d_ref, fast: Controller, ref: RefController) -> None:
    _same(tuple(d_fast), tuple(d_ref), f"tick {k} demands")
    a, b = _status_fields(fast.status), _status_fields(ref.status)
    for key in a:
        if key == "shaping":
            for i, (x, y) in enumerate(zip(a[key], b[key])):
                _same(x, y, f"tick {k} status.shaping[{i}]")
        else:
            _same(a[key], b[key], f"tick {k} status.{key}")
    _same(fast.status.tip, ref.status.tip, f"tick {k} status.tip")


def test_the_loops_snapshot_fast_path_is_a_frozen_snapshot():
    import dataclasses

    from awp_console.link.signals import ValveDemands
    from awp_console.runtime import Snapshot, _snapshot

    args = (1.5, None, None, ValveDemands(1e-4, t_s=1.5), OperatorCommand(), None, ("x",), (), 0.25, 3, 0.01)
    fast, plain = _snapshot(*args), Snapshot(*args)
    assert fast == plain and tuple(getattr(fast, f.name) for f in dataclasses.fields(Snapshot)) == args
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.t_s = 2.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_check_finite_still_names_the_flow_that_is_not(bad):
    from awp_console.link.signals import ValveDemands

    ValveDemands(1e-4, -2e-4, 3e-4, 0.0).check_finite()  # finite: no error
    ValveDemands(1e300, -1e300, 1e-300, 0.0).check_finite()
    with pytest.raises(ValueError, match="tele_m3s"):
        ValveDemands(1e-4, 0.0, bad, 0.0).check_finite()
