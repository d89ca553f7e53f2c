"""Tracking: the path script, the full-extension point, and SDC on a short leg at full extension."""

import math

import pytest

from awp_console.config import load_machine
from awp_console.experiments.tracking import Path3, build_path, case_dict, full_extension_point, load_scene, run_case


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def test_path_profile_is_continuous_and_ends_at_rest():
    p = Path3(((0.0, 0.0, 0.0), (4.0, 0.0, 0.0), (4.0, 0.0, 0.1)), 0.4, 0.2)
    prev = p.at(0.0)[0]
    for i in range(1, int(p.duration_s * 100) + 50):
        pos, v = p.at(i / 100)
        assert math.dist(pos, prev) <= 0.4 / 100 + 1e-9
        prev = pos
    assert p.at(p.duration_s + 1)[0] == (4.0, 0.0, 0.1) and p.at(p.duration_s + 1)[1] == (0.0, 0.0, 0.0)


def test_full_extension_point_is_on_the_envelope(machine):
    x, y, z = full_extension_point(machine, 16.0, -6.0)
    lim = machine.limits
    assert math.hypot(x, y) == pytest.approx(lim.cartesian.reach_max_m - 0.05)
    l3 = math.hypot(math.hypot(x, y) - machine.geometry.L_O0O1_m, z)
    assert l3 == pytest.approx(lim.joints.l3_m.max - 0.05) and y < 0


def test_leg_speeds_respect_the_actuators(machine):
    path = build_path(machine, load_scene(), 0.4, 0.2)
    assert len(path.leg_speeds) == len(path.points) - 1
    assert all(0 < v <= 0.4 for v in path.leg_speeds)
    assert path.leg_speeds[-1] < 0.4  # the last leg is telescope-bound


def test_sdc_removes_most_of_the_sag_at_full_extension(machine):
    end = full_extension_point(machine, 16.0, -6.0)
    start = (end[0], end[1] + 1.5, end[2] - 0.3)
    path = Path3((start, end), 0.3, 0.2)
    off = case_dict(False, run_case(machine, path, False, "tvzv"))
    on = case_dict(True, run_case(machine, path, True, "tvzv"))
    assert off["max_error_m"] > 0.3
    assert on["max_error_m"] < 0.1
    assert on["max_l3_m"] > machine.limits.joints.l3_m.max - 0.2
