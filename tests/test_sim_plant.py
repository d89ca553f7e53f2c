"""Plant physics: valves (bandwidth, saturation, deadband), end stops, sensors, determinism."""

import dataclasses
import math

import pytest

from awp_console.config import load_machine
from awp_console.signals import ValveDemands
from awp_console.sim.awp import AwpPlant
from awp_console.sim.hydraulics import SpoolZoh, stroke_increment


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def test_spool_gain_at_bandwidth_is_minus_3_db(machine):
    v = machine.plant.valves
    dt = 1e-4
    z = SpoolZoh.build(v.bandwidth_hz, v.damping, dt)
    w = 2 * math.pi * v.bandwidth_hz
    y = yv = peak = 0.0
    for k in range(int(3.0 / dt)):
        u = math.sin(w * k * dt)
        y, yv = z.a11 * y + z.a12 * yv + z.b1 * u, z.a21 * y + z.a22 * yv + z.b2 * u
        if k * dt > 2.0:
            peak = max(peak, abs(y))
    assert peak == pytest.approx(1 / math.sqrt(2), rel=0.01)


def test_stroke_increment_with_reversal_matches_fine_integration():
    gp, gn, dt = 2.0, 3.0, 1e-3
    exact = stroke_increment(0.4, -0.6, dt, gp, gn)
    n = 100000
    fine = sum((lambda y: (gp if y > 0 else gn) * y)(0.4 + (-1.0) * (i + 0.5) / n) * dt / n for i in range(n))
    assert exact == pytest.approx(fine, rel=1e-6)


def _run(plant, d, seconds):
    plant.set_demands(d)
    plant.step(seconds)


def test_saturation_and_deadband(machine):
    v = machine.hardware.valves
    p = AwpPlant(machine)
    th0 = p.joints().theta1
    _run(p, ValveDemands(slew_m3s=3 * v.slew.max_flow_m3s), 2.0)
    assert p.truth().valve_flows_m3s[0] == pytest.approx(v.slew.max_flow_m3s, rel=1e-6)
    p2 = AwpPlant(machine)
    _run(p2, ValveDemands(slew_m3s=0.5 * machine.plant.valves.deadband_frac * v.slew.max_flow_m3s), 2.0)
    assert p2.joints().theta1 == th0


@pytest.mark.parametrize("axis", range(4))
def test_valve_fractions_saturate_then_apply_the_deadband_per_axis(machine, axis):
    # each axis on its own: the demand over its valve's max flow, clamped to [-1, 1], zero inside
    # the deadband (its edges included), NaN passed on for the loop's checks to name
    p = AwpPlant(machine)
    q, db = p.qmax[axis], p.deadband
    cases = [
        (0.0, 0.0),
        (-0.0, 0.0),
        (db * q, 0.0),
        (-db * q, 0.0),
        (2 * db * q, 2 * db),
        (-2 * db * q, -2 * db),
        (0.5 * q, 0.5),
        (3 * q, 1.0),
        (-3 * q, -1.0),
        (math.inf, 1.0),
        (-math.inf, -1.0),
    ]
    for demand, want in cases:
        u = [0.0] * 4
        flows = [0.0] * 4
        flows[axis] = demand
        u[axis] = want
        got = p._valve_fractions(ValveDemands(*flows))
        assert got == pytest.approx(u, rel=1e-12, abs=0.0), (demand, got)
        assert math.copysign(1.0, got[axis]) == math.copysign(1.0, want) or want == 0.0
    flows = [0.0] * 4
    flows[axis] = math.nan
    assert math.isnan(p._valve_fractions(ValveDemands(*flows))[axis])


def test_end_stop_tele_no_blow_up(machine):
    v = machine.hardware.valves
    p = AwpPlant(machine)
    _run(p, ValveDemands(tele_m3s=v.tele.max_flow_m3s), 60.0)
    t = p.truth()
    assert t.joints.l3 == pytest.approx(machine.limits.joints.l3_m.max)
    assert t.at_stop[2] and t.valve_flows_m3s[2] == 0.0
    assert t.pressures_Pa[2][0] == machine.plant.valves.supply_pressure_Pa
    assert all(math.isfinite(c) for c in t.tip)


def test_sensor_rates_quantization_latency(machine):
    p = AwpPlant(machine)
    p.set_demands(ValveDemands(lift_m3s=machine.hardware.valves.lift.max_flow_m3s))
    p.sensor_frame()
    p.step(1.0)
    f = p.sensor_frame()
    s = machine.sensors
    assert len(f.accel) == pytest.approx(s.tip_accelerometer.rate_hz, abs=2)
    q = s.lift_laser.quantization
    assert abs(f.l_ab_m.value / q - round(f.l_ab_m.value / q)) < 1e-6
    qa = s.tip_accelerometer.quantization
    assert all(abs(a.az_mps2 / qa - round(a.az_mps2 / qa)) < 1e-6 for a in f.accel)
    assert f.t_s - f.l_ab_m.t_s >= s.lift_laser.latency_s - 1e-9
    assert f.t_s - f.l_ab_m.t_s < s.lift_laser.latency_s + 1 / s.lift_laser.rate_hz + 1e-9


def test_deterministic_for_a_seed(machine):
    def frames(seed):
        p = AwpPlant(machine, seed=seed)
        out = []
        p.set_demands(ValveDemands(0.5e-4, 3e-4, 2e-4, 1e-5))
        for _ in range(50):
            p.step(0.01)
            out.append(p.sensor_frame())
        return out

    assert frames(3) == frames(3)
    assert frames(3) != frames(4)


def test_static_sag_grows_with_length_and_payload(machine):
    from awp_console.sim.awp import PlantJoints

    h = math.radians(-90)
    sag = lambda l3, kg: (
        AwpPlant(machine, initial=PlantJoints(0, h, l3, 0), payload_kg=kg).truth().static_deflection_lift_m
    )
    assert sag(22.65, 227) < sag(15.7, 227) < sag(8.75, 227) < 0
    assert sag(22.65, 272) < sag(22.65, 0)


@pytest.mark.parametrize("jit", [True, False])
def test_lazy_truth_tip_alone_then_every_field(machine, jit):
    """truth_later(): reading the tip alone (the console's telemetry, every tick) gives the full
    truth's tip; the other fields read later are still those of that instant, not of now."""
    p = AwpPlant(machine, seed=3, jit=jit)
    p.set_demands(ValveDemands(2e-4, 3e-4, 1e-4, 0.0))
    p.step(0.5)
    lazy, full = p.truth_later(), p.truth()
    assert lazy.tip == full.tip
    assert all(type(v) is float for v in lazy.tip)
    rigid_first = p.truth_later()  # a display frame reads the rigid tip first
    assert rigid_first.tip_rigid == full.tip_rigid and rigid_first.tip == full.tip
    assert object.__getattribute__(rigid_first, "_src") is not None  # the other fields still lazy
    p.step(0.2)  # the plant moves on
    assert p.truth().tip != full.tip
    names = [f.name for f in dataclasses.fields(full)]
    assert [getattr(lazy, n) for n in names] == [getattr(full, n) for n in names]
    assert [getattr(rigid_first, n) for n in names] == [getattr(full, n) for n in names]
