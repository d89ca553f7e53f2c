"""Static deflection compensation (paper eqs. 9-10, plus the root compliance)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from awp_console.config import load_machine
from awp_console.control.deflection import G, compensate, delta_theta2
from awp_console.control.kinematics import Joints
from awp_console.errors import InputError

M = load_machine("awp24")
EST = M.controller.deflection
BEAM_ONLY = dataclasses.replace(EST, root_stiffness_Nm_rad=None)
LIM = M.limits.joints
D = math.radians


def bent_tip(l3: float, theta2: float, est, payload_kg: float, n: int = 4001) -> np.ndarray:
    """Tip (r, z) from the pivot of a uniform cantilever under gravity, integrated independently.

    Curvature M(s)/EI from the load across the boom, slope psi(s) integrated from the root (plus
    the root rotation M(0)/k), tip = integral of the unit tangent: no small-angle or eq. 9 formula.
    """
    s = np.linspace(0.0, l3, n)
    m = est.tip_mass_kg + payload_kg
    g_across = -G * math.sin(theta2)  # gravity along n = (cos theta2, sin theta2), >0 forward
    moment = g_across * (est.rho_kg_m * (l3 - s) ** 2 / 2 + m * (l3 - s))
    kappa = moment / est.EI_Nm2
    psi = np.concatenate([[0.0], np.cumsum((kappa[1:] + kappa[:-1]) / 2 * np.diff(s))])
    if est.root_stiffness_Nm_rad is not None:
        psi += moment[0] / est.root_stiffness_Nm_rad
    along, across = np.trapezoid(np.cos(psi), s), np.trapezoid(np.sin(psi), s)
    u = np.array([-math.sin(theta2), math.cos(theta2)])
    nvec = np.array([math.cos(theta2), math.sin(theta2)])
    return along * u + across * nvec


def rigid_tip(l3: float, theta2: float) -> np.ndarray:
    return l3 * np.array([-math.sin(theta2), math.cos(theta2)])  # eq. 7


def test_eq10_literal():
    l3, t2, m = 20.0, D(-90), EST.tip_mass_kg + 100.0
    want = (m * G * l3**2 / (3 * EST.EI_Nm2) + EST.rho_kg_m * G * l3**3 / (8 * EST.EI_Nm2)) * math.sin(t2)
    assert delta_theta2(l3, t2, BEAM_ONLY, 100.0) == pytest.approx(want, rel=1e-14)
    root = (m * l3 + EST.rho_kg_m * l3**2 / 2) * G * math.sin(t2) / EST.root_stiffness_Nm_rad
    assert delta_theta2(l3, t2, EST, 100.0) == pytest.approx(want + root, rel=1e-14)


@given(st.floats(LIM.l3_m.min, LIM.l3_m.max), st.floats(-math.pi + 1e-3, -1e-3), st.floats(0, 300))
def test_sign_gravity_lowers_the_equivalent_boom(l3, t2, payload):
    d = delta_theta2(l3, t2, EST, payload)
    assert d < 0  # theta2' more negative: the rigid-equivalent boom points lower
    assert delta_theta2(l3, t2, EST, payload + 50) < d  # heavier sags more
    assert delta_theta2(min(l3 + 1, 30), t2, EST, payload) < d  # longer sags more
    assert abs(delta_theta2(l3, t2, EST, payload)) > abs(delta_theta2(l3, t2, BEAM_ONLY, payload))
    assert delta_theta2(l3, 0.0, EST, payload) == 0.0  # vertical boom: no bending load


@pytest.mark.parametrize("est", [EST, BEAM_ONLY], ids=["with_root", "beam_only"])
@given(
    st.floats(LIM.l3_m.min, LIM.l3_m.max), st.floats(D(LIM.theta2_deg.min), D(LIM.theta2_deg.max)), st.floats(0, 272)
)
@example(22.65, D(-90), 227.0)
@example(22.65, D(-104), 272.0)
@settings(max_examples=60, deadline=None)
def test_compensated_deflected_tip_lands_on_target(est, l3, t2_d, payload):
    target = rigid_tip(l3, t2_d)
    j_d = Joints(0.1, t2_d, l3, 0.0)
    err_off = np.linalg.norm(bent_tip(l3, t2_d, est, payload) - target)
    # the paper evaluates the sag at the measured boom; at rest the boom sits where it was sent
    t2_c = t2_d
    for _ in range(8):
        t2_c = compensate(j_d, l3, t2_c, est, payload).theta2
    d = t2_c - t2_d
    err_on = np.linalg.norm(bent_tip(l3, t2_c, est, payload) - target)
    # what is left is the rigid-equivalence's second-order term, l3 (1 - cos d) ~ l3 d^2 / 2
    assert err_on <= l3 * d * d / 2 + 1e-6, (err_on, err_off)
    # one step from the uncompensated boom (first tick) already removes most of the error
    t2_1 = compensate(j_d, l3, t2_d, est, payload).theta2
    err_1 = np.linalg.norm(bent_tip(l3, t2_1, est, payload) - target)
    assert err_1 <= err_off / 20 + 1e-6, (err_1, err_off)
    assert t2_c > t2_d  # the boom is commanded higher than the target angle


def test_full_extension_horizontal_figures():
    """Numbers behind the report: sag of the estimate at full reach, rated load, boom horizontal."""
    l3, t2 = LIM.l3_m.max, D(-90)
    sag = np.linalg.norm(bent_tip(l3, t2, EST, M.controller.payload_kg) - rigid_tip(l3, t2))
    assert 0.4 <= sag <= 0.8  # docs/design.md 4.1: about 0.6 m uncompensated at full extension
    assert -delta_theta2(l3, t2, EST, M.controller.payload_kg) * l3 == pytest.approx(sag, rel=0.02)


def test_compensate_changes_only_theta2():
    j = Joints(0.3, D(-60), 18.0, -0.2)
    c = compensate(j, 18.1, D(-61), EST, 227.0)
    assert (c.theta1, c.l3, c.theta5) == (j.theta1, j.l3, j.theta5)
    assert c.theta2 == j.theta2 - delta_theta2(18.1, D(-61), EST, 227.0)


def test_negative_payload_is_an_input_error():
    with pytest.raises(InputError, match="payload"):
        delta_theta2(10.0, -1.0, EST, -5.0)
