"""Axis control, eq. 13: feedforward, PI, direction-dependent flow gain, anti-windup, saturation."""

from __future__ import annotations

import pytest

from awp_console.config import load_machine
from awp_console.config.awp import AxisGains
from awp_console.control.axis import AxisController, AxisDrive

A_P, A_R = 0.0201, 0.0122  # piston / annulus area of a 160/100 cylinder
DRIVE = AxisDrive(A_P, A_R, max_flow_m3s=6.0e-4)


def test_feedforward_uses_the_area_of_the_direction_of_motion():
    ax = AxisController(AxisGains(kf=1.0, kp_per_s=0.0, ki_per_s2=0.0, integral_limit=1.0), DRIVE, 0.01)
    assert ax.step(0.0, 0.01, 0.0) == pytest.approx(0.01 * A_P)
    assert ax.step(0.0, -0.01, 0.0) == pytest.approx(-0.01 * A_R)


def test_proportional_and_integral_terms():
    g = AxisGains(kf=0.0, kp_per_s=2.0, ki_per_s2=1.0, integral_limit=10.0)
    ax = AxisController(g, DRIVE, 0.01)
    q1 = ax.step(0.005, 0.0, 0.0)
    assert q1 == pytest.approx(A_P * (2.0 * 0.005 + 1.0 * 0.005 * 0.01))
    for _ in range(99):
        q = ax.step(0.005, 0.0, 0.0)
    assert ax.integral == pytest.approx(0.005 * 1.0)
    assert q == pytest.approx(A_P * (2.0 * 0.005 + 0.005))


def test_flow_saturates_at_the_valve_limit_and_integral_does_not_wind_up():
    g = AxisGains(kf=1.0, kp_per_s=5.0, ki_per_s2=2.0, integral_limit=1.0)
    ax = AxisController(g, DRIVE, 0.01)
    for _ in range(500):  # a large error held for 5 s
        q = ax.step(1.0, 0.0, 0.0)
    assert q == pytest.approx(DRIVE.max_flow_m3s)
    assert ax.integral == pytest.approx(0.01), "integral kept growing while saturated"
    # error reverses: the output leaves saturation at once instead of unwinding a large integral
    q = ax.step(-0.01, 0.0, 0.0)
    assert q < 0


def test_integral_clamped_to_limit():
    g = AxisGains(kf=0.0, kp_per_s=0.0, ki_per_s2=0.01, integral_limit=0.02)
    ax = AxisController(g, AxisDrive(1.0, 1.0, 1e9), 0.01)
    for _ in range(1000):
        ax.step(1.0, 0.0, 0.0)
    assert ax.integral == pytest.approx(0.02)


def test_machine_gains_load():
    m = load_machine("awp24")
    assert m.controller.axis.lift.kf == 1.0
