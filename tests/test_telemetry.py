"""The loop thread's buffers for the display (:mod:`awp_console.console.telemetry`)."""

from __future__ import annotations

import math

import numpy as np

from awp_console.config import load_machine
from awp_console.console import geometry as geo
from awp_console.console.telemetry import Telemetry
from awp_console.control.kinematics import Joints
from awp_console.training.scenarios import load_building


def reference_ray(tel, j, tip):
    """The laser ray with the array geometry (what the float version replaces)."""
    b = tel.building
    phi = j.theta1 + j.theta5
    d = np.array([math.cos(phi), math.sin(phi), 0.0])
    origin = tip + 0.9 * d + np.array([0.0, 0.0, -0.3])
    hit = geo.laser_hit(origin, d, b.face_point, b.face_normal)
    base = tel.m.geometry.base_height_m
    if hit is None or not (b.y_min <= hit[1] <= b.y_max) or not (-base <= hit[2] <= b.height_m - base):
        return None
    return origin, hit


def test_the_laser_ray_in_floats_is_the_geometric_one_hits_and_misses():
    m = load_machine("awp24")
    tel = Telemetry(m, load_building())
    rng = np.random.default_rng(3)
    hits = misses = 0
    for _ in range(2000):
        j = Joints(
            rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 1.5), rng.uniform(5.0, 20.0), rng.uniform(-1.5, 1.5)
        )
        tip = rng.uniform((-5.0, -15.0, -2.0), (25.0, 15.0, 25.0))
        got, want = tel.laser_ray(j, tip), reference_ray(tel, j, tip)
        if want is None:
            assert got is None
            misses += 1
            continue
        hits += 1
        assert got is not None
        np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-9)
    assert hits > 100 and misses > 100  # both cases seen
    assert tel.laser_ray(Joints(0.0, 0.5, 10.0, 0.0), None) is None
