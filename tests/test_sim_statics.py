"""Static lift-cylinder pressure against a hand calculation from statics.

Hand calculation: the weight moment about the boom pivot of the telescoped sections (each
section's mass at its centre, starts as the boom layout telescopes them), the basket and the
payload at the tip, times the horizontal reach per metre along the boom (-sin theta2); the
cylinder force is that moment over the lever arm d l_AB / d theta2 (central difference of the
eq. 11 geometry); the piston-side pressure is the force over the piston area pi bore^2 / 4.
"""

from __future__ import annotations

import math

import pytest

from awp_console.config import load_machine
from awp_console.signals import ValveDemands
from awp_console.sim.awp import AwpPlant, PlantJoints
from awp_console.sim.boom import layout_from_machine
from awp_console.sim.lift_geometry import LiftGeometry

G = 9.80665


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def hand_pressure_Pa(machine, theta2: float, l3: float, payload_kg: float) -> float:
    lay = layout_from_machine(machine, "lift")
    moment_kg_m = sum(s.rho * s.length * (s0 + 0.5 * s.length) for s0, s in zip(lay.starts(l3), lay.sections))
    moment_kg_m += (machine.plant.boom.basket_mass_kg + payload_kg) * l3
    weight_moment = G * (-math.sin(theta2)) * moment_kg_m  # N m about the pivot
    g, h = LiftGeometry.from_machine(machine), 1e-6
    lever = (g.l_ab(theta2 + h) - g.l_ab(theta2 - h)) / (2 * h)
    bore = machine.hardware.lift_cylinder.bore_m
    return weight_moment / lever / (math.pi * bore * bore / 4)


POSES = [
    (-10, 8.75, 0.0),
    (0, 22.0, 227.0),
    (0, 15.7, 227.0),
    (20, 22.65, 272.4),
    (45, 12.0, 100.0),
    (60, 22.0, 0.0),
    (70, 18.0, 227.0),
    (-5, 20.0, 272.4),
]


@pytest.mark.parametrize("elev_deg,l3,kg", POSES)
def test_static_lift_pressure_matches_statics(machine, elev_deg, l3, kg):
    th2 = math.radians(elev_deg - 90.0)
    p = AwpPlant(machine, initial=PlantJoints(0.0, th2, l3, 0.0), payload_kg=kg)
    pa, pb = p.truth().pressures_Pa[1]
    hand = hand_pressure_Pa(machine, th2, l3, kg)
    assert pb == 0.0
    assert pa == pytest.approx(hand, rel=0.02)


def test_issue_case_22_m_horizontal_rated_load(machine):
    """The case reported as 14.2 MPa against the statics' 17.1 MPa."""
    th2 = math.radians(-90.0)
    p = AwpPlant(machine, initial=PlantJoints(0.0, th2, 22.0, 0.0), payload_kg=227.0)
    assert p.truth().pressures_Pa[1][0] == pytest.approx(17.1e6, rel=0.01)
    assert p.truth().pressures_Pa[1][0] == pytest.approx(hand_pressure_Pa(machine, th2, 22.0, 227.0), rel=0.02)


def test_pressure_after_a_move_settles_to_statics(machine):
    """Lift and extend, stop, let the boom ring down: the pressure returns to statics."""
    v = machine.hardware.valves
    p = AwpPlant(machine, initial=PlantJoints(0.0, math.radians(-85.0), 12.0, 0.0), payload_kg=227.0)
    p.set_demands(ValveDemands(lift_m3s=0.6 * v.lift.max_flow_m3s, tele_m3s=0.5 * v.tele.max_flow_m3s))
    p.step(4.0)
    p.set_demands(ValveDemands())
    p.step(30.0)
    t = p.truth()
    hand = hand_pressure_Pa(machine, t.joints.theta2, t.joints.l3, 227.0)
    assert t.joints.l3 > 12.3 and t.joints.theta2 > math.radians(-84.0)  # it did move
    assert t.pressures_Pa[1][0] == pytest.approx(hand, rel=0.02)
