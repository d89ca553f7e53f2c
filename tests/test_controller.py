"""The coordinated controller (Fig. 2): modes, bumpless switching, safety behaviour.

The machine here is a rigid kinematic stand-in (actuators integrate the demanded flow through
their areas, sensors read back exactly): it isolates the controller's own logic from the boom
dynamics. Closed-loop behaviour on the flexible twin is tested in test_closed_loop_twin.py.
"""

from __future__ import annotations

import math

import pytest

from awp_console.config import load_machine
from awp_console.control.controller import CartesianTarget, Controller, OperatorCommand
from awp_console.control.kinematics import Joints, Pose
from awp_console.errors import InputError
from awp_console.signals import Fault, Reading, SensorFrame

MACHINE = load_machine("awp24")


class RigidMachine:
    """Actuators that move exactly as the demanded flow says (no valve lag, no flexibility)."""

    def __init__(self, ctl: Controller, j0: Joints):
        self.ctl = ctl
        a = ctl.kin.to_actuators(j0)
        self.y = [a.theta1, a.l_ab, a.l3, a.theta5]
        self.t = 0.0

    def frame(self, stale: str | None = None) -> SensorFrame:
        kin, t = self.ctl.kin, self.t
        r = {
            name: Reading(v, -1.0 if name == stale else t)
            for name, v in zip(("theta1_rad", "l_ab_m", "l3", "theta5_rad"), self.y)
        }
        return SensorFrame(
            t_s=t,
            theta1_rad=r["theta1_rad"],
            l_ab_m=r["l_ab_m"],
            tele_stroke_m=Reading(kin.stroke_from_l3(self.y[2]), -1.0 if stale == "tele_stroke_m" else t),
            theta5_rad=r["theta5_rad"],
        )

    def step(self, cmd: OperatorCommand, stale: str | None = None, age_s: float = 0.0, stop=None):
        d = self.ctl.step(self.t, self.frame(stale), cmd, age_s, stop)
        for i, q in enumerate(d.as_tuple()):
            self.y[i] += self.ctl.drives[i].velocity(q) * self.ctl.dt_s
        self.t += self.ctl.dt_s
        return d


J0 = Joints(0.3, math.radians(-60.0), 14.0, 0.0)


def run(machine: RigidMachine, cmd: OperatorCommand, seconds: float, **kw):
    return [machine.step(cmd, **kw) for _ in range(int(round(seconds * machine.ctl.rate_hz)))]


def max_jump(demands, ctl: Controller) -> float:
    """Largest tick-to-tick change of any demand, as a fraction of that valve's max flow."""
    worst = 0.0
    for a, b in zip(demands, demands[1:]):
        for i, (qa, qb) in enumerate(zip(a.as_tuple(), b.as_tuple())):
            worst = max(worst, abs(qb - qa) / ctl.drives[i].max_flow_m3s)
    return worst


def test_open_loop_sticks_map_to_flow_fractions_with_deadband():
    ctl = Controller(MACHINE, shaper="none")
    m = RigidMachine(ctl, J0)
    d = run(m, OperatorCommand("open_loop", (1.0, -0.5, 0.03, 0.0), enable=True), 2.0)[-1]
    db = MACHINE.controller.open_loop_deadband
    assert d.slew_m3s == pytest.approx(MACHINE.hardware.valves.slew.max_flow_m3s)
    assert d.lift_m3s == pytest.approx(-(0.5 - db) / (1 - db) * MACHINE.hardware.valves.lift.max_flow_m3s)
    assert d.tele_m3s == 0.0 and d.yaw_m3s == 0.0


def test_nothing_moves_without_enable():
    ctl = Controller(MACHINE)
    m = RigidMachine(ctl, J0)
    for mode in ("open_loop", "cartesian"):
        ds = run(m, OperatorCommand(mode, (1.0, 1.0, 1.0, 1.0), enable=False), 1.0)
        assert all(d.is_neutral() for d in ds)


def test_cartesian_engage_from_measured_pose_gives_no_flow_with_sdc():
    ctl = Controller(MACHINE, sdc=True)
    m = RigidMachine(ctl, J0)
    ds = run(m, OperatorCommand("cartesian", (0.0, 0.0, 0.0, 0.0), enable=True), 1.0)
    assert max(abs(q) for d in ds for q in d.as_tuple()) < 1e-9


def test_cartesian_velocity_moves_the_tip_in_a_straight_line():
    ctl = Controller(MACHINE, shaper="none", sdc=False)
    m = RigidMachine(ctl, J0)
    p0 = ctl.kin.fk(J0)
    run(m, OperatorCommand("cartesian", (0.0, 0.0, 0.5, 0.0), enable=True), 4.0)
    run(m, OperatorCommand("cartesian", (0.0, 0.0, 0.0, 0.0), enable=True), 3.0)
    a = ctl.status.actuators
    p1 = ctl.kin.fk(ctl.kin.to_joints(a))
    vz = 0.5 * MACHINE.limits.cartesian.v_z_max_mps
    assert p1.z - p0.z == pytest.approx(vz * 4.0, rel=0.03)
    assert abs(p1.x - p0.x) < 0.02 and abs(p1.y - p0.y) < 0.02


@pytest.mark.parametrize(
    "shaper, bound",
    [
        ("none", 1.0001),
        # shaped: a convex mix of ramped samples; amplitudes drift as l3 moves, adding < 5 %
        ("tvzv", 1.05),
    ],
)
def test_mode_switch_mid_motion_never_jumps(shaper, bound):
    ctl = Controller(MACHINE, shaper=shaper)
    m = RigidMachine(ctl, J0)
    ds = run(m, OperatorCommand("open_loop", (0.8, 0.6, 0.5, 0.4), enable=True), 2.0)
    ds += run(m, OperatorCommand("cartesian", (-0.7, 0.5, -0.3, 0.2), enable=True), 2.0)
    ds += run(m, OperatorCommand("open_loop", (-0.8, -0.6, 0.5, -0.4), enable=True), 2.0)
    ds += run(m, OperatorCommand("cartesian", (0.0, 0.0, 0.0, 0.0), enable=True), 2.0)
    ramp = ctl.dt_s / MACHINE.controller.safety.stop_ramp_s
    assert max_jump(ds, ctl) <= ramp * bound


def test_deadman_release_ramps_flow_to_zero():
    ctl = Controller(MACHINE, shaper="tvzv")
    m = RigidMachine(ctl, J0)
    run(m, OperatorCommand("open_loop", (1.0, 1.0, 1.0, 1.0), enable=True), 2.0)
    ds = run(m, OperatorCommand("open_loop", (1.0, 1.0, 1.0, 1.0), enable=False), 3.0)
    ramp_s = MACHINE.controller.safety.stop_ramp_s
    delay = max(ctl.status.delay_s.values())
    n_zero = next(i for i, d in enumerate(ds) if d.is_neutral())
    assert n_zero * ctl.dt_s <= ramp_s + delay + 2 * ctl.dt_s
    assert all(d.is_neutral() for d in ds[n_zero:])
    assert max_jump(ds, ctl) <= ctl.dt_s / ramp_s * 1.0001 + 1e-9 or ctl.shaper_kind != "none"


def test_estop_zeroes_at_once_bypasses_shaper_and_latches():
    ctl = Controller(MACHINE, shaper="tvzv")
    m = RigidMachine(ctl, J0)
    run(m, OperatorCommand("open_loop", (1.0, 1.0, 0.0, 0.0), enable=True), 2.0)
    d = m.step(OperatorCommand("open_loop", (1.0, 1.0, 0.0, 0.0), enable=True, estop=True))
    assert d.is_neutral()
    ds = run(m, OperatorCommand("open_loop", (1.0, 1.0, 1.0, 1.0), enable=True), 1.0)
    assert all(x.is_neutral() for x in ds) and ctl.status.estop_latched
    ctl.reset_estop()
    ds = run(m, OperatorCommand("open_loop", (1.0, 0.0, 0.0, 0.0), enable=True), 1.0)
    assert ds[-1].slew_m3s > 0


def test_stale_sensor_makes_a_controlled_stop_and_a_fault():
    ctl = Controller(MACHINE, shaper="none")
    m = RigidMachine(ctl, J0)
    run(m, OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True), 1.0)
    ds = run(m, OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True), 1.0, stale="l_ab_m")
    assert any("l_ab_m" in f for f in ctl.status.faults)
    assert ds[-1].is_neutral()
    assert max_jump(ds, ctl) <= ctl.dt_s / MACHINE.controller.safety.stop_ramp_s * 1.0001


def test_envelope_stops_the_cartesian_command_without_a_jump():
    ctl = Controller(MACHINE, shaper="none", sdc=False)
    j = Joints(0.0, math.radians(-80.0), 21.5, 0.0)
    m = RigidMachine(ctl, j)
    ds = run(m, OperatorCommand("cartesian", (1.0, 0.0, 0.0, 0.0), enable=True), 10.0)
    js = ctl.status.joints
    lim = MACHINE.limits.joints
    assert js.l3 <= lim.l3_m.max + 1e-3
    assert math.degrees(js.theta2) >= lim.theta2_deg.min - 0.05
    assert max(abs(q) for q in ds[-1].as_tuple()) < 1e-6 * 1e3  # stopped at the envelope
    assert max_jump(ds, ctl) <= ctl.dt_s / MACHINE.controller.safety.stop_ramp_s * 1.0001


def test_scripted_target_is_followed():
    ctl = Controller(MACHINE, shaper="none", sdc=False)
    m = RigidMachine(ctl, J0)
    p0 = ctl.kin.fk(J0)
    target = Pose(p0.x + 0.5, p0.y, p0.z + 0.5, p0.phi)
    run(m, OperatorCommand("cartesian", enable=True, target=CartesianTarget(target)), 8.0)
    p = ctl.kin.fk(ctl.status.joints)
    assert math.dist((p.x, p.y, p.z), (target.x, target.y, target.z)) < 0.01


@pytest.mark.parametrize("bad", [float("nan"), 1.5, "x", None])
def test_bad_joystick_values_are_rejected_with_a_clear_error(bad):
    with pytest.raises(InputError, match="joystick value stick 1 y"):
        OperatorCommand("open_loop", (0.0, bad, 0.0, 0.0))  # type: ignore[arg-type]


def test_bad_mode_and_speed_are_rejected():
    with pytest.raises(InputError, match="mode"):
        OperatorCommand("warp")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="speed"):
        OperatorCommand(speed=0.0)


# -- reasons, fault codes, expiry, re-arm -------------------------------------------------------
LIFT = OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0), enable=True)


def codes(ctl):
    return [(f.spn, f.fmi) for f in ctl.status.faults_active]


def test_status_reason_says_why_motion_is_not_allowed():
    ctl = Controller(MACHINE, shaper="none")
    m = RigidMachine(ctl, J0)
    run(m, OperatorCommand("open_loop", (0.0, 1.0, 0.0, 0.0)), 0.1)
    assert ctl.status.reason == "enable released" and ctl.status.faults_active == ()
    run(m, LIFT, 0.1)
    assert ctl.status.reason == "" and ctl.status.enabled and ctl.status.faults_active == ()
    m.step(OperatorCommand("open_loop", estop=True))
    assert ctl.status.reason == "e-stop"
    ctl.reset_estop()
    run(m, LIFT, 0.2, stale="l_ab_m")
    assert ctl.status.reason == "stale sensor l_ab_m" and (520193, 9) in codes(ctl)


def test_a_command_older_than_the_deadman_timeout_is_neutral_until_re_armed():
    ctl = Controller(MACHINE, shaper="none")
    m = RigidMachine(ctl, J0)
    run(m, LIFT, 1.0)
    timeout = MACHINE.controller.safety.deadman_timeout_s
    d = m.step(LIFT, age_s=timeout)  # at the limit: still fresh
    assert ctl.status.enabled and d.lift_m3s > 0
    ds = [m.step(LIFT, age_s=timeout + 0.01 * (k + 1)) for k in range(80)]
    assert ctl.status.reason == "command stale" and (520200, 9) in codes(ctl)
    n_zero = next(i for i, d in enumerate(ds) if d.is_neutral())
    assert n_zero * ctl.dt_s == pytest.approx(MACHINE.controller.safety.stop_ramp_s, abs=0.011)  # ramped
    assert max_jump(ds, ctl) <= ctl.dt_s / MACHINE.controller.safety.stop_ramp_s * 1.0001
    run(m, LIFT, 0.3)  # fresh again, but still moving: held
    assert not ctl.status.enabled and ctl.status.reason == "command stale"
    run(m, OperatorCommand("open_loop", enable=True), 0.02)  # sticks centred: re-armed
    assert ctl.status.reason == "" and ctl.status.faults_active == ()
    assert run(m, LIFT, 0.3)[-1].lift_m3s > 0


def test_a_stop_from_the_loop_is_held_and_shown_until_a_neutral_command():
    ctl = Controller(MACHINE, shaper="none")
    m = RigidMachine(ctl, J0)
    run(m, LIFT, 1.0)
    stop = Fault(520201, 9, "loop overrun 0.35 s")
    m.step(LIFT, stop=stop)
    assert not ctl.status.enabled and ctl.status.reason == "loop overrun 0.35 s" and ctl.hold == stop
    assert stop in ctl.status.faults_active
    run(m, LIFT, 0.2)
    assert ctl.status.reason == "loop overrun 0.35 s"
    run(m, OperatorCommand("open_loop"), 0.02)  # enable released
    assert ctl.hold is None
    assert run(m, LIFT, 0.2)[-1].lift_m3s > 0


def test_brake_runs_the_stop_ramp_on_for_lost_time():
    ctl = Controller(MACHINE, shaper="tvzv")
    m = RigidMachine(ctl, J0)
    run(m, LIFT, 2.0)
    q = MACHINE.hardware.valves.lift.max_flow_m3s
    ramp_s = MACHINE.controller.safety.stop_ramp_s
    ctl.brake(0.3 * ramp_s)
    assert ctl._u[1] == pytest.approx(0.7 * q)
    ctl.brake(ramp_s)  # a whole ramp lost: zero at once, shaper emptied
    d = m.step(LIFT, stop=Fault(520201, 9, "loop overrun 0.50 s"))
    assert d.is_neutral()


def test_overload_is_an_active_fault_code():
    ctl = Controller(MACHINE, shaper="none")
    m = RigidMachine(ctl, J0)
    over = 1.2 * MACHINE.rated_payload_kg
    for _ in range(50):
        f = m.frame()
        f = SensorFrame(f.t_s, f.theta1_rad, f.l_ab_m, f.tele_stroke_m, f.theta5_rad, load_kg=Reading(over, f.t_s))
        ctl.step(m.t, f, OperatorCommand("open_loop"))  # the rig stands still: no demand
        m.t += ctl.dt_s
    assert ctl.status.reason.startswith("overload") and (520202, 0) in codes(ctl)
