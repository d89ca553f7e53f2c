"""Boom FE model against closed forms (uniform cantilever) and the machine's targets."""

import math

import numpy as np
import pytest
import scipy.optimize

from awp_console.sim.boom import Layout, Section, first_mode, static_tip

EI, RHO, L = 8.0e7, 150.0, 12.0
UNIFORM = Layout((Section(L, EI, RHO),), L)
RIGID = math.inf  # clamped root


@pytest.fixture(scope="module")
def machine():
    from awp_console.config import load_machine

    return load_machine("awp24")


def test_static_deflection_uniform_cantilever_closed_form():
    P_mass, g = 300.0, 9.81
    tip, _ = static_tip(UNIFORM, L, RIGID, P_mass, accel=g)
    expect = P_mass * g * L**3 / (3 * EI) + RHO * g * L**4 / (8 * EI)  # eq. 9's two terms
    assert tip == pytest.approx(expect, rel=1e-6)


def test_static_deflection_adds_root_rotation():
    k, m, g = 2.0e7, 300.0, 9.81
    tip, root = static_tip(UNIFORM, L, k, m, accel=g)
    moment = m * g * L + RHO * g * L * L / 2
    assert root == pytest.approx(moment / k, rel=1e-6)
    bend = m * g * L**3 / (3 * EI) + RHO * g * L**4 / (8 * EI)
    assert tip == pytest.approx(bend + L * moment / k, rel=1e-6)


def _cantilever_tip_mass_omega(M):
    """Closed-form first mode of a uniform clamped beam with a tip point mass M."""
    mu = M / (RHO * L)

    def f(b):
        return 1 + math.cos(b) * math.cosh(b) + mu * b * (math.cos(b) * math.sinh(b) - math.sin(b) * math.cosh(b))

    b = scipy.optimize.brentq(f, 0.3, 1.9)
    return (b / L) ** 2 * math.sqrt(EI / RHO)


@pytest.mark.parametrize("tip_mass", [0.0, 400.0])
def test_first_mode_uniform_cantilever_closed_form(tip_mass):
    w = first_mode(UNIFORM, L, RIGID, tip_mass).omega
    assert w == pytest.approx(_cantilever_tip_mass_omega(tip_mass), rel=2e-4)


def test_first_mode_converged_against_fine_mesh(machine):
    from awp_console.sim.boom import layout_from_machine

    lay = layout_from_machine(machine, "lift")
    for l3 in (8.75, 15.7, 22.65):
        coarse = first_mode(lay, l3, 5e7, 400.0).omega
        fine = first_mode(lay, l3, 5e7, 400.0, elements=200).omega
        assert coarse == pytest.approx(fine, rel=1e-4)


def test_root_compliance_lifts_the_frequency_ratio(machine):
    """docs/design.md 4.1: a clamped telescoped cantilever falls too fast (ratio < 0.32)."""
    from awp_console.sim.boom import layout_from_machine

    lay = layout_from_machine(machine, "lift")
    clamped = first_mode(lay, 22.65, RIGID, 400).omega / first_mode(lay, 8.75, RIGID, 400).omega
    compliant = first_mode(lay, 22.65, 5e7, 400).omega / first_mode(lay, 8.75, 5e7, 400).omega
    assert clamped < 0.32 and 0.30 < compliant < 0.40


def test_overlap_check_names_the_section(machine):
    from dataclasses import replace

    from awp_console.errors import ConfigError
    from awp_console.sim.boom import layout_from_machine

    boom = machine.plant.boom
    short = replace(boom, sections=boom.sections[:2] + (replace(boom.sections[2], length_m=6.0),))
    bad = replace(
        machine, plant=replace(machine.plant, boom=short), geometry=replace(machine.geometry, l3_retracted_m=8.75)
    )
    with pytest.raises(ConfigError, match="overlap"):
        layout_from_machine(bad, "lift")


def test_modal_table_depends_on_length_angle_payload(machine):
    from awp_console.sim.modal_table import point

    h = math.radians(-90)
    w = lambda l3, th, p: point(machine, "lift", l3, th, p)[0]
    assert w(8.75, h, 227) > w(15.7, h, 227) > w(22.65, h, 227)
    assert w(15.7, h, 0) > w(15.7, h, 272)
    assert w(15.7, math.radians(-30), 227) != pytest.approx(w(15.7, h, 227), rel=1e-3)
    assert np.isfinite(point(machine, "slew", 15.7, math.radians(-14), 227)).all()
