"""The production plant step against the plain reference step (sim/reference_step.py).

Both plants start alike and get the same seeded random valve demands and payload changes; after
every 10 ms tick every state must agree to 1e-12 and every sensor reading to within one
quantisation step (a 1e-12 difference may round the other way at a quantisation boundary).
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.signals import ValveDemands
from awp_console.sim.awp import AwpPlant, PlantJoints
from awp_console.sim.plant_jit import compiled
from awp_console.sim.reference_step import ReferencePlant

TOL = 1e-12


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def _flat(v):
    if isinstance(v, (tuple, list)):
        for e in v:
            yield from _flat(e)
    else:
        yield float(v)


STATE = (
    "y",
    "yv",
    "pos",
    "at_stop",
    "th2",
    "th2_hist",
    "th1_hist",
    "qL",
    "vL",
    "qS",
    "vS",
    "press",
    "comp",
    "qsL",
    "gamL",
    "gamS",
    "lever",
    "zohL",
    "zohS",
    "acc_hist",
    "n",
    "t_s",
)


def _assert_state_equal(a, b, t):
    for name in STATE:
        va, vb = list(_flat(getattr(a, name))), list(_flat(getattr(b, name)))
        assert len(va) == len(vb), name
        for i, (x, y) in enumerate(zip(va, vb)):
            assert abs(x - y) <= TOL * max(1.0, abs(y)), f"t = {t:.3f} s: {name}[{i}] {x!r} != {y!r}"


def _assert_truth_equal(a, b, t):
    import dataclasses

    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(va):
            va, vb = dataclasses.astuple(va), dataclasses.astuple(vb)
        va, vb = list(_flat(va)), list(_flat(vb))
        for x, y in zip(va, vb):
            assert abs(x - y) <= TOL * max(1.0, abs(y)), f"t = {t:.3f} s: truth.{f.name} {va} != {vb}"


def _assert_frames_close(fa, fb, machine):
    s = machine.sensors
    pairs = (
        (fa.theta1_rad, fb.theta1_rad, s.slew_encoder.quantization),
        (fa.l_ab_m, fb.l_ab_m, s.lift_laser.quantization),
        (fa.tele_stroke_m, fb.tele_stroke_m, s.tele_laser.quantization),
        (fa.theta5_rad, fb.theta5_rad, s.yaw_encoder.quantization),
    )
    for ra, rb, q in pairs:
        assert ra.t_s == rb.t_s and abs(ra.value - rb.value) <= q * 1.0001
    assert len(fa.accel) == len(fb.accel)
    qa = s.tip_accelerometer.quantization * 1.0001
    for a, b in zip(fa.accel, fb.accel):
        assert a.t_s == b.t_s
        assert all(abs(x - y) <= qa for x, y in zip(a[1:], b[1:]))
    qp = machine.plant.pressure_sensor.quantization * 1.0001
    for va, vb in zip(fa.valves, fb.valves):
        assert abs(va.flow_m3s - vb.flow_m3s) <= s.valve_status.quantization * 1.0001
        assert abs(va.p_a_Pa - vb.p_a_Pa) <= qp and abs(va.p_b_Pa - vb.p_b_Pa) <= qp


def _random_run(machine, make, seed: int, seconds: float, start=None):
    """Run the production plant (``make``) and the reference side by side; return #ticks at a stop."""
    rng = random.Random(seed)
    jl = machine.limits.joints
    start = start or PlantJoints(
        math.radians(rng.uniform(-340, 340)),
        math.radians(rng.uniform(-100, -18)),
        rng.uniform(jl.l3_m.min + 0.05, jl.l3_m.max - 0.05),
        math.radians(rng.uniform(-75, 75)),
    )
    payload = rng.uniform(0.0, 1.2 * machine.rated_payload_kg)
    prod = make(machine, initial=start, payload_kg=payload, seed=seed)
    ref = ReferencePlant(machine, initial=start, payload_kg=payload, seed=seed)
    _assert_state_equal(prod, ref, 0.0)
    v = machine.hardware.valves
    qmax = (v.slew.max_flow_m3s, v.lift.max_flow_m3s, v.tele.max_flow_m3s, v.yaw.max_flow_m3s)
    stop_ticks = 0
    for _ in range(round(seconds / 0.01)):
        if rng.random() < 0.08:
            d = ValveDemands(*(q * rng.choice((0.0, 0.01, rng.uniform(-1.0, 1.0), 1.0, -1.0)) for q in qmax))
            prod.set_demands(d)
            ref.set_demands(d)
        if rng.random() < 0.01:
            kg = rng.uniform(0.0, 1.2 * machine.rated_payload_kg)
            prod.set_payload(kg)
            ref.set_payload(kg)
        prod.step(0.01)
        ref.step(0.01)
        _assert_state_equal(prod, ref, prod.t_s)
        _assert_truth_equal(prod.truth(), ref.truth(), prod.t_s)
        _assert_frames_close(prod.sensor_frame(), ref.sensor_frame(), machine)
        stop_ticks += any(prod.at_stop)
    return stop_ticks


JIT = [
    pytest.param(False, id="python"),
    pytest.param(True, id="compiled", marks=pytest.mark.skipif(compiled() is None, reason="numba not installed")),
]


def _maker(jit):
    return lambda machine, **kw: AwpPlant(machine, jit=jit, **kw)


@pytest.mark.parametrize("jit", JIT)
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_production_step_equals_reference_step(machine, seed, jit):
    _random_run(machine, _maker(jit), seed, 4.0)


@pytest.mark.parametrize("jit", JIT)
def test_production_step_equals_reference_step_at_the_end_stops(machine, jit):
    """Started a hair inside every stop, the compared runs push into and back off the stops."""
    from awp_console.sim.lift_geometry import LiftGeometry

    g, c = LiftGeometry.from_machine(machine), machine.hardware.lift_cylinder
    jl = machine.limits.joints
    at_stop = 0
    for seed, side in ((21, 0), (22, 1), (23, 0), (24, 1)):
        th2 = g.theta2(c.closed_length_m + 0.002) if side == 0 else g.theta2(c.closed_length_m + c.stroke_m - 0.002)
        pick = lambda r: r.min + 0.003 if side == 0 else r.max - 0.003
        start = PlantJoints(math.radians(pick(jl.theta1_deg)), th2, pick(jl.l3_m), math.radians(pick(jl.theta5_deg)))
        at_stop += _random_run(machine, _maker(jit), seed, 4.0, start)
    assert at_stop > 50


@pytest.mark.parametrize("jit", JIT)
def test_seeded_120_s_run_matches_the_recorded_one(machine, jit):
    """tests/data/twin_seeded_120s.npz: the sensor readings of a seeded 120 s run of the plant as
    it was before the speed work (sim/seeded_run.py; pressure columns regenerated for the statics
    fix, the accelerometer for the sensor as fitted). Every reading within one quantisation step."""
    from pathlib import Path

    from awp_console.sim.seeded_run import seeded_run

    ref = np.load(Path(__file__).parent / "data" / "twin_seeded_120s.npz")
    out = seeded_run(AwpPlant(machine, seed=5, jit=jit), machine, 120.0, seed=2026)
    s = machine.sensors
    q_pos = np.array(
        [s.slew_encoder.quantization, s.lift_laser.quantization, s.tele_laser.quantization, s.yaw_encoder.quantization]
    )
    np.testing.assert_array_equal(out["positions"][..., 1], ref["positions"][..., 1])  # sample times
    assert np.all(np.abs(out["positions"][..., 0] - ref["positions"][..., 0]) <= q_pos * 1.0001)
    assert out["accel"].shape == ref["accel"].shape
    np.testing.assert_array_equal(out["accel"][:, 0], ref["accel"][:, 0])
    assert np.all(np.abs(out["accel"][:, 1:] - ref["accel"][:, 1:]) <= s.tip_accelerometer.quantization * 1.0001)
    qp = machine.plant.pressure_sensor.quantization
    assert np.all(np.abs(out["valves"][..., 0] - ref["valves"][..., 0]) <= s.valve_status.quantization * 1.0001)
    assert np.all(np.abs(out["valves"][..., 1:3] - ref["valves"][..., 1:3]) <= qp * 1.0001)
    np.testing.assert_array_equal(out["valves"][..., 3], ref["valves"][..., 3])
    np.testing.assert_array_equal(out["load"], ref["load"])
