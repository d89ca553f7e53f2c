"""The twin's fast paths (sim/awp.py) give exactly what the plain PlantBase code gives."""

from __future__ import annotations

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.signals import ValveDemands
from awp_console.sim.awp import AwpPlant
from awp_console.sim.plant_base import PlantBase


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


@pytest.mark.parametrize("jit", [True, False])
def test_set_demands_and_time_as_plant_base(machine, jit):
    """AwpPlant.set_demands stores what PlantBase.set_demands (through the u view) stores, bit
    for bit, faults included; t_s is n * dt."""
    fast, plain = AwpPlant(machine, seed=2, jit=jit), AwpPlant(machine, seed=2, jit=jit)
    q = machine.hardware.valves.lift.max_flow_m3s
    cases = [
        ValveDemands(1e-4, -2e-4, 3e-5, -1e-6),
        ValveDemands(9.0, -9.0, 0.0, 0.01 * q),  # saturation, deadband
        ValveDemands(np.float64(1e-4), 0.5 * q, np.float32(-1e-4), 0.3 * q),  # numpy scalars
    ]
    for p in (fast, plain):
        p.faults.inject(p, "valve_stuck", {"axis": 2.0, "fraction": 0.25})
    for k, d in enumerate(cases * 2):
        if k == len(cases):
            for p in (fast, plain):
                p.faults.clear(p)
        fast.set_demands(d)
        PlantBase.set_demands(plain, d)
        assert fast.u == plain.u
        if not jit:  # the Python step's list holds plain floats only
            assert all(type(v) is float for v in fast.S[:4])
        for p in (fast, plain):
            p.run_steps(7)
        assert np.asarray(fast.S).tobytes() == np.asarray(plain.S).tobytes()
        assert fast.t_s == fast.n * fast.dt and type(fast.t_s) is float
