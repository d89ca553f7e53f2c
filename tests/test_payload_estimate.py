"""Pressure-based payload estimate (issue 13 item 4): the lift-cylinder statics inverted, checked
at rest on the twin over the envelope (l3 9.5-22 m, elevation 0-70 deg, payload 0-227 kg), by a
hand calculation, and for the cases where it cannot weigh."""

import math

import pytest

from awp_console.config import load_machine
from awp_console.control.kinematics import Joints, Kinematics
from awp_console.control.payload_estimate import PayloadEstimator, describe, payload_from_pressures
from awp_console.errors import InputError
from awp_console.link.twin import TwinLink

M = load_machine("awp24")
KIN = Kinematics(M)
P = M.controller.payload_estimate


def estimate_at_rest(l3, elevation_deg, kg, settle_s=1.0, seconds=1.5):
    link = TwinLink(M, initial=Joints(0.0, math.radians(elevation_deg - 90.0), l3, 0.0), payload_kg=kg)
    est = PayloadEstimator(M, KIN, 0.01)
    v = None
    for k in range(round((settle_s + seconds) / 0.01)):
        if k == round(settle_s / 0.01):
            est.reset()  # the twin starts with the boom's mode at rest, not sagged: let it settle
        link.advance(0.01)
        f = link.read_sensors()
        j = KIN.to_joints(KIN.to_actuators(Joints(0.0, KIN.theta2_from_l_ab(f.l_ab_m.value), l3, 0.0)))
        v = est.update(link.time_s, f, j.theta2, KIN.l3_from_stroke(f.tele_stroke_m.value))
    assert v is not None, est.why
    return v


# measured on the twin at rest (1 s after the start, then 1.5 s low-passed over 1 s): noise
# (pressure LSB 1e4 Pa) at the horizontal, |error| 0.53 kg; a bias growing with elevation (the
# reach cos(elevation) shrinks, so a small discrepancy between the twin's statics and the
# estimate's weighs more): up to 2.0 kg at 35 deg, 11.7 kg (5 % of the rated load) at 70 deg
BOUND_KG = {0.0: 1.0, 35.0: 3.0, 70.0: 12.5}


@pytest.mark.parametrize("elevation_deg", sorted(BOUND_KG))
def test_estimate_at_rest_over_the_envelope_within_the_measured_bound(elevation_deg):
    errs = []
    for l3 in (9.5, 22.0):
        for kg in (0.0, 227.0):
            errs.append(estimate_at_rest(l3, elevation_deg, kg) - kg)
    assert max(abs(e) for e in errs) <= BOUND_KG[elevation_deg], errs
    assert max(abs(e) for e in errs) > 0.0  # a real measurement, not the truth passed through


def test_mid_envelope_half_load():
    assert estimate_at_rest(15.7, 35.0, 113.5) == pytest.approx(113.5, abs=2.5)


def test_hand_calculation():
    # boom horizontal, 15.7 m, 100 kg: moment g (M0 + M1 l3 + (173 + 100) l3), over the lever
    th2, l3 = -math.pi / 2, 15.7
    moment = 9.80665 * (P.boom_moment_kg_m + P.boom_moment_per_l3_kg * l3 + (P.basket_mass_kg + 100.0) * l3)
    f = moment / KIN.dl_ab_dtheta2(th2)
    cyl = M.hardware.lift_cylinder
    p_a = f / cyl.area_piston_m2  # the piston side holds it, the rod side at tank
    assert payload_from_pressures(p_a, 0.0, th2, l3, KIN, P) == pytest.approx(100.0, abs=1e-6)
    # a rod-side pressure is subtracted with the annulus area
    p_b = 1.0e6
    kg = payload_from_pressures(p_a + p_b * cyl.area_annulus_m2 / cyl.area_piston_m2, p_b, th2, l3, KIN, P)
    assert kg == pytest.approx(100.0, abs=1e-6)


def test_it_says_when_it_cannot_weigh():
    with pytest.raises(InputError, match="too steep to weigh"):
        payload_from_pressures(1e7, 0.0, math.radians(-2.0), 15.0, KIN, P)
    link = TwinLink(M, initial=Joints(0.0, math.radians(-80.0), 15.0, 0.0))
    est = PayloadEstimator(M, KIN, 0.01)
    link.advance(0.05)
    f = link.read_sensors()
    assert est.update(link.time_s + 1.0, f, math.radians(-80.0), 15.0) is None  # its status is stale
    assert est.why == "lift valve status stale"
    assert "n/a (lift valve status stale)" in describe(est.value, 227.0, est.why)
    assert describe(226.6, 227.0) == "basket load: cell 227 kg, from lift pressure 227 kg"
