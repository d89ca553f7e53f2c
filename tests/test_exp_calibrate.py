"""Calibration: identification on a real ring-down, smooth fits, the table file, the sag fit."""

import math

import pytest
import yaml

from awp_console.config.awp import ShaperCalibration
from awp_console.config.schema import build
from awp_console.control.deflection import G, delta_theta2
from awp_console.config import load_machine
from awp_console.experiments.calibrate import (LengthFit, ModalPoint, SagPoint, calibration_yaml, fit_deflection,
                                               fit_lengths, identify_point, ring_down_moves)
from awp_console.experiments.shaping import run_all


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def test_ring_down_identifies_the_twins_mode(machine):
    mv = ring_down_moves(machine, ("lift",), (15.0,), 227.0, 6.0)[0]
    rec, _ = run_all(machine, [mv], 1.0, jobs=1)[0]
    p = identify_point(mv, rec)
    assert p.omega_id == pytest.approx(p.omega_true, rel=0.03)
    assert p.zeta_id == pytest.approx(p.zeta_true, rel=0.20)


def test_fit_recovers_a_power_law_and_the_table_loads():
    pts = [ModalPoint("lift", l3, 9.7 * (15 / l3) ** 1.2, 0.026 * (15.7 / l3) ** 0.6, 0, 0, 0)
           for l3 in (8.75, 12, 15, 19, 22.65)]
    f = fit_lengths(pts)
    assert f.omega(10.0) == pytest.approx(9.7 * 1.5 ** 1.2, rel=1e-9)
    assert f.zeta(20.0) == pytest.approx(0.026 * (15.7 / 20) ** 0.6, rel=1e-9)
    text = calibration_yaml({"lift": f, "slew": f}, [8.75, 15.0, 22.65], "test")
    cal = build(ShaperCalibration, yaml.safe_load(text)["shaper"], file="t", path="shaper")
    assert cal.lift.omega_rad_s[1] == pytest.approx(9.7, rel=1e-4)


def test_sag_fit_recovers_known_parameters(machine):
    est = machine.controller.deflection
    from dataclasses import replace

    truth = replace(est, EI_Nm2=2.0e8, rho_kg_m=120.0, root_stiffness_Nm_rad=4.0e7)
    pts = []
    for kg in (0.0, 227.0):
        for l3 in (9.0, 14.0, 19.0, 22.0):
            for el in (-10.0, 20.0, 50.0):
                th2 = math.radians(el) - 0.5 * math.pi
                pts.append(SagPoint(l3, el, kg, delta_theta2(l3, th2, truth, kg), 0.0))
    ei, rho, k = fit_deflection(pts, est.tip_mass_kg, G)
    assert ei == pytest.approx(2.0e8, rel=0.01) and rho == pytest.approx(120.0, abs=1.0)
    assert k == pytest.approx(4.0e7, rel=0.01)


def test_machine_uses_the_committed_calibration(machine):
    assert machine.controller.shaper_calibration_file
    assert len(machine.controller.shaper.lift.l3_m) >= 8
    assert isinstance(LengthFit((0.0,), (0.0,)).omega(10.0), float)
