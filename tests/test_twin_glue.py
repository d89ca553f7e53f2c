"""The twin's per-tick glue (sim/awp.py, sim/noise_streams.py): the compiled step and the Python
step give the same frames, accelerometer samples and truth on runs through the glue's corners."""

from __future__ import annotations

import random

import pytest

from awp_console.config import load_machine
from awp_console.signals import ValveDemands
from awp_console.sim.awp import AwpPlant


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def _record(plant, machine, steps_s) -> list[str]:
    """Every frame and truth (as repr: bit for bit) of ``plant`` stepped by ``steps_s`` in turn,
    the valves moving."""
    v = machine.hardware.valves
    plant.set_demands(ValveDemands(0.6 * v.slew.max_flow_m3s, -0.4 * v.lift.max_flow_m3s, 0.5 * v.tele.max_flow_m3s))
    out = []
    for dt in steps_s:
        plant.step(dt)
        out.append(repr(plant.sensor_frame()))
        out.append(repr(plant.truth()))
    return out


def test_short_steps_after_a_long_one(machine):
    """A long step then 10 ms ones: the load cell's noise stream keeps a long rest (it reads on one
    sample event in ten) and needs no new deviates; the compiled step once failed there."""
    steps = [7.0] + [0.01] * 300 + [3.0] + [0.01] * 50
    fast, plain = AwpPlant(machine, seed=3, jit=True), AwpPlant(machine, seed=3, jit=False)
    assert _record(fast, machine, steps) == _record(plain, machine, steps)


def _corners(plant, machine) -> list[str]:
    """Frames, accelerometer samples and truth through the glue's corners: a long step (the
    noise buffers grow, the arena is packed again), a payload change, faults that act after the
    steps, a reset, a reader that does not poll (the queue keeps the last 4096 samples)."""
    out = _record(plant, machine, [0.01] * 50 + [7.0] + [0.01] * 20)
    plant.set_payload(80.0)
    plant.faults.inject(plant, "wind_gust", {})
    plant.faults.inject(plant, "valve_leak", {"axis": 1.0})
    out += _record(plant, machine, [0.01] * 30 + [0.003, 0.007])
    plant.faults.clear(plant)
    plant.reset()
    out += _record(plant, machine, [0.01] * 30 + [25.0])
    for _ in range(30):
        plant.step(0.73)
    out += [repr(plant.accel_due()), repr(plant.accel_due())]
    return out + _record(plant, machine, [0.001, 0.004, 0.01, 0.02])


def test_compiled_and_python_steps_agree_through_the_glue(machine):
    fast, plain = AwpPlant(machine, seed=4, jit=True), AwpPlant(machine, seed=4, jit=False)
    assert _corners(fast, machine) == _corners(plain, machine)


@pytest.mark.parametrize("jit", [True, False])
def test_accel_queue_hands_out_what_the_channels_deque_does(machine, jit):
    """The plant's accelerometer queue (sim.plant_step.queue_accel, AwpPlant.accel_due) against the
    reference plant's (sim.sensors.AccelChannel: a deque of at most 4096 samples): the same
    samples in the same order, polled every tick, after a long unpolled step and after many."""
    from awp_console.sim.reference_step import ReferencePlant

    plants = AwpPlant(machine, seed=6, jit=jit), ReferencePlant(machine, seed=6)
    q = machine.sensors.tip_accelerometer.quantization * 1.0001
    counts = []
    for steps in [[0.01]] * 20 + [[0.003, 0.002], [25.0], [0.73] * 30, [0.001] * 7]:
        a, b = (_poll_after(p, steps) for p in plants)
        assert [s.t_s for s in a] == [s.t_s for s in b]
        assert all(abs(x - y) <= q for sa, sb in zip(a, b) for x, y in zip(sa[1:], sb[1:]))
        counts.append(len(a))
    assert counts[20:] == [1, 4096, 4096, 1]


def _poll_after(plant, steps_s):
    for dt in steps_s:
        plant.step(dt)
    return plant.sensor_frame().accel


def test_compiled_noise_is_the_generators_gauss_stream():
    """The compiled refill (its own Mersenne Twister, from the generator's state) gives what
    rng.gauss gives, across the twister's regenerations of its 624 words, for a generator that
    drew before, a channel read partly and one without noise."""
    from awp_console.sim.noise_streams import NoiseStreams
    from awp_console.sim.plant_jit import compiled

    def generators():
        g = [random.Random(7), None, random.Random(8)]
        g[2].random()  # the twister's index is odd
        return g

    streams = NoiseStreams(generators(), [1, 0, 3], compiled().noise_refill)
    oracle = generators()
    for round_ in range(4):
        streams.ensure(600 * (round_ + 1))
        for c in (0, 2):
            h, f = int(streams.H[c]), int(streams.fill[c])
            got = streams.Z[c, h:f].tolist()
            taken = f if c == 0 else h + (f - h) // 3  # channel 2 leaves a rest for the next refill
            assert got[: taken - h] == [oracle[c].gauss(0.0, 1.0) for _ in range(taken - h)]
            streams.H[c] = taken
        streams.used(streams.budget)


@pytest.mark.parametrize("jit", [True, False])
def test_frames_load_reading_is_the_one_the_ecu_sees(machine, jit):
    """The frame keeps the load cell's Reading while its sample record is the same: the value is
    still the one the step shows each tick (the first record replaces the initial reading at the
    same time stamp, t = 0), through payload changes and a reset."""
    plant = AwpPlant(machine, seed=7, jit=jit)
    for k in range(400):
        if k in (50, 120):
            plant.set_payload(k)
        if k == 200:
            plant.reset(payload_kg=0.0)
        plant.step(0.01)
        assert repr(plant.sensor_frame().load_kg.value) == repr(plant.reading_value(4))


@pytest.mark.parametrize("jit", [True, False])
def test_staged_accel_samples_are_handed_out_once(machine, jit):
    """The step stages the frame's accelerometer window (sim.plant_step.stage_frame; the samples
    themselves when they are two at most): a plant read through accel_due hands out, in order,
    the samples one read through sensor_frame does, and neither hands a sample out twice, for
    windows of 0 .. 6 samples (more than two steps' worth before a read: from the queue)."""
    v = machine.hardware.valves
    by_accel, by_frame = AwpPlant(machine, seed=9, jit=jit), AwpPlant(machine, seed=9, jit=jit)
    for p in (by_accel, by_frame):
        p.set_demands(ValveDemands(0.5 * v.slew.max_flow_m3s, 0.3 * v.lift.max_flow_m3s))
    sizes = set()
    for steps in [[0.01]] * 5 + [[0.01, 0.01]] * 3 + [[0.003], [0.002], [0.005], [], [0.02, 0.01], [0.01]]:
        for p in (by_accel, by_frame):
            for dt in steps:
                p.step(dt)
        acc = by_accel.accel_due()
        assert by_accel.sensor_frame().accel == () and by_accel.accel_due() == ()
        frame = by_frame.sensor_frame()
        assert repr(acc) == repr(frame.accel) and by_frame.sensor_frame().accel == ()
        sizes.add(len(acc))
    assert sizes == {0, 1, 2, 4, 6}
