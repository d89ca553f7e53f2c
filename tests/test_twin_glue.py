"""The twin's per-tick glue (sim/awp.py, sim/noise_streams.py): the compiled step and the Python
step give the same frames, accelerometer samples and truth on runs through the glue's corners."""

from __future__ import annotations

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
