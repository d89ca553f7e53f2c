"""The Flexible Beam Test Bed twin: hydraulics (eqs. 9-22), mass shifting, beam modes, plant, CLI."""

import dataclasses as dc
import json
import math

import pytest

from awp_console.cli import main
from awp_console.config import load_machine
from awp_console.errors import ConfigError, InputError
from awp_console.sim import fbtb_beam
from awp_console.sim.fbtb import FbtbPlant
from awp_console.sim.fbtb_hydraulics import Actuator, coupled_rk4_cycle, fast_cycle, load_flow, output_torque, rk4_cycle

M = load_machine("fbtb")
H = M.plant.hydraulics
B = M.plant.beam
MQ = dc.replace(M, plant=dc.replace(M.plant, hydraulics=dc.replace(H, thesis_code_quirks=True)))


def test_default_is_the_consistent_model_and_the_code_model_is_an_option():
    assert H.thesis_code_quirks is False
    assert MQ.plant.hydraulics.thesis_code_quirks is True


def test_si_conversion_of_the_thesis_constants():
    assert H.displacement_m3_rad == pytest.approx(54.43 * 0.0254**3, rel=1e-5)  # 54.43 in^3/rad
    assert H.Cv_m3_s_V_Pa05 == pytest.approx(0.0608 * 0.0254**3 / math.sqrt(6894.757), rel=1e-4)
    # 5 gpm (3.1545e-4 m^3/s) at 10 V and 1000 psi, the ST10-5 rating (thesis section 3.1)
    assert load_flow(H, 10.0, H.supply_pressure_Pa - 6.894757e6) == pytest.approx(3.1545e-4, rel=2e-3)
    assert H.motor_inertia_kg_m2 == pytest.approx(2.432 * 0.1129848, rel=1e-5)  # lbf in s^2
    assert H.supply_pressure_Pa == pytest.approx(3000 * 6894.757, rel=1e-6)


def test_hand_computed_cycle_from_rest_code_model():
    # the thesis code's cycle (thesis_code_quirks): xv = 1 V at rest, PL[0] = 0: dP/dt ~ c (Cv sqrt(Ps) - Dm (h/2) a) with a = -Dm Cf Ps / Jm
    # nearly constant over 1 ms (P stays < 0.2 % of Ps), so P(1 ms) ~ 1e-3 * dP/dt(0).
    c = 4 * H.bulk_modulus_Pa / H.total_volume_m3
    a = -H.displacement_m3_rad * H.coulomb_coefficient * H.supply_pressure_Pa / H.motor_inertia_kg_m2
    rate0 = c * (H.Cv_m3_s_V_Pa05 * math.sqrt(H.supply_pressure_Pa) - H.displacement_m3_rad * 0.5 * H.rk4_step_s * a)
    p = rk4_cycle(H, 0.0, 0.0, 1.0, 1e-3)
    assert p == pytest.approx(1e-3 * rate0, rel=2e-2)
    assert output_torque(H, p) == pytest.approx(65.8, abs=0.5)  # N m


@pytest.mark.parametrize(
    "xv,w,p0",
    [
        (0.0, 0.0, 0.0),
        (1.0, 0.0, 0.0),
        (10.0, 0.05, 0.0),
        (-5.0, -0.1, 0.0),
        (50.0, 0.2, 0.0),
        (0.3, 0.01, 3e5),
        (-0.2, 0.0, -2e5),
        (3.0, -0.15, 1e6),
    ],
)
def test_code_model_fast_integrator_matches_the_thesis_rk4_within_1_percent(xv, w, p0):
    ref = rk4_cycle(H, p0, w, xv, 1e-3)
    fast = fast_cycle(H, p0, w, xv, 1e-3)
    assert abs(fast - ref) <= 0.01 * abs(ref)
    assert abs(fast - ref) <= 1e-3 * abs(ref)  # in fact much closer


def test_linearized_flow_option_eq10():
    lin = dc.replace(H, flow_model="linear")
    assert load_flow(lin, 2.0, 1e6) == pytest.approx(H.Kq_m3_s_V * 2.0 - H.Kc_m3_s_Pa * 1e6)
    assert load_flow(H, 1.0, 2 * H.supply_pressure_Pa) == 0.0  # orifice: no flow once PL >= Ps
    assert rk4_cycle(lin, 0.0, 0.0, 1.0, 1e-3) < rk4_cycle(H, 0.0, 0.0, 1.0, 1e-3)  # Kq < Cv sqrt(Ps)


def test_saturation_and_deadband():
    dm = H.displacement_m3_rad
    assert output_torque(H, 7.9 / dm) == 0.0
    assert output_torque(H, -7.9 / dm) == 0.0
    assert output_torque(H, 8.5 / dm) == pytest.approx(8.5)
    assert output_torque(H, 5000 / dm) == 1000.0
    assert output_torque(H, -5000 / dm) == -1000.0
    act = Actuator(MQ.plant.hydraulics, 1e-3)
    assert act.cycle(200.0, 0.0) == 1000.0
    assert act.cycle(-200.0, 0.0) == -1000.0
    # the code's model: at rest the stage velocities alone give ~23 N m (see sim/fbtb_hydraulics.py);
    # a valve command that leaves ~4 N m falls in the deadband; PL restarts at every call
    assert act.cycle(0.0, 0.0) == pytest.approx(23.2, abs=0.3)
    assert act.cycle(-0.45, 0.0) == 0.0
    assert act.cycle(1.0, 0.0) == pytest.approx(act.cycle(1.0, 0.0))


def test_consistent_model_at_rest_closed_valve_gives_no_torque_and_the_relief_holds_1000_Nm():
    p = FbtbPlant(M, 4.0, 0.0)
    for _ in range(3000):
        p.step(0.0)
    s = p.state
    assert s.pressure_Pa == 0.0 and s.torque_Nm == 0.0 and abs(s.theta_rad) < 1e-15  # the code: +23 N m
    # a small opening: the pressure is carried over (grows cycle by cycle), no torque and no
    # motion until it passes the 8 N m deadband
    p.step(0.01)
    first = p.state.pressure_Pa
    p.step(0.01)
    assert p.state.pressure_Pa == pytest.approx(2 * first, rel=1e-3)
    assert p.state.torque_Nm == 0.0 and abs(p.state.theta_rad) < 1e-15
    for _ in range(100):
        p.step(0.1)
    assert p.state.torque_Nm > 8.0 and p.state.theta_dot_rad_s > 0.0
    # the relief: a wide-open valve against the inertia never exceeds 1000 N m
    for _ in range(200):
        p.step(100.0)
        assert p.state.torque_Nm <= 1000.0
    assert p.state.torque_Nm == 1000.0
    assert p.state.pressure_Pa == pytest.approx(1000.0 / H.displacement_m3_rad)


def test_friction_opposes_motion():
    from awp_console.sim.fbtb_hydraulics import friction_torque

    assert friction_torque(H, 0.1) == -H.coulomb_friction_Nm
    assert friction_torque(H, -0.1) == H.coulomb_friction_Nm
    assert friction_torque(H, 0.0) == 0.0
    p = FbtbPlant(M, 2.0, 0.0)
    p._z[6] = 0.05  # coasting with the valve closed: the pressure builds against the motion
    for _ in range(50):
        p.step(0.0)
    assert p.state.pressure_Pa < 0.0 and p.state.theta_dot_rad_s < 0.05


@pytest.mark.parametrize("length,tuning", [(4.0, "4m"), (2.5, "4m")])
def test_consistent_plant_step_matches_the_thesis_rk4_at_1e5_s_within_1_percent(length, tuning):
    # closed loop through the start of the 20 deg move (saturation, relief, deadband exit):
    # the fast exact-hold step vs RK4 at 1e-5 s of the same equations with every nonlinearity
    # at every stage; both plants driven by the same valve commands
    from awp_console.control.fbtb_controller import FbtbControl, JointMove

    th0 = math.radians(20.0)
    fast = FbtbPlant(M, length, th0)
    ref = FbtbPlant(M, length, th0)
    # the thesis's 1e-5 s at 4 m; the near-massless sections of shorter layouts need 2.5e-6 s for
    # the explicit RK4 to be stable at all (docs/design.md 4.2)
    h_ref = dc.replace(H, integrator="rk4", rk4_step_s=1e-5 if length == 4.0 else 2.5e-6)
    ref.hyd = h_ref
    ctl = FbtbControl(M.controller, tuning, 1e-3, th0, length)
    move = JointMove.from_experiment(M.experiment)
    meas = (th0, 0.0, 0.0)
    dth = dp = pmax = 0.0
    for k in range(60):
        xv = ctl.step(move.at(k * 1e-3), meas, ref.actuator.torque_Nm, length, pressure_Pa=ref.actuator.pressure_Pa)
        _, th, w, a = ref.step(xv)
        fast.step(xv)
        meas = (th, w, a)
        dth = max(dth, abs(fast.state.theta_rad - th))
        dp = max(dp, abs(fast.state.pressure_Pa - ref.state.pressure_Pa))
        pmax = max(pmax, abs(ref.state.pressure_Pa))
    assert dp <= 0.01 * pmax
    assert dth <= 0.01 * abs(ref.state.theta_rad - th0)
    # and one free cycle from a moving, pressurized state
    lay = fbtb_beam.layout(B, (length - 2.0) / 2.0)
    Mm, C, K = fbtb_beam.motor_chain(B, lay, H)
    p = FbtbPlant(M, length, 0.1)
    p._z[6], p._z[7], p._z[12] = 0.08, 0.01, 4e5  # (no friction-sign change within the cycle)
    z0 = p._z.copy()
    zr = coupled_rk4_cycle(H, Mm, C, K, z0, 2.0, 1e-3, h_ref.rk4_step_s)
    p.step(2.0)
    assert abs(p._z[12] - zr[12]) <= 0.01 * abs(zr[12] - z0[12])
    assert abs(p._z[6] - zr[6]) <= 0.01 * abs(zr[6] - z0[6])


def test_mass_shifting_conserves_mass_and_follows_the_code_windows():
    total = sum(B.mass_4m_kg)
    for i in range(101):
        assert sum(fbtb_beam.section_masses(B, i / 100)) == pytest.approx(total, abs=1e-9)
    assert fbtb_beam.section_masses(B, 0.0) == pytest.approx(B.mass_2m_kg)
    assert fbtb_beam.section_masses(B, 1.0) == pytest.approx(B.mass_4m_kg, abs=1e-3)
    m = fbtb_beam.section_masses(B, 0.2)  # code: section 1 done at 1.4 s of 7 s, section 4 half full
    assert m[0] == pytest.approx(B.mass_4m_kg[0], abs=1e-3)
    assert m[3] == pytest.approx(0.5 * B.mass_4m_kg[3], abs=0.02)
    assert m[1] == pytest.approx(B.mass_2m_kg[1], abs=0.02)  # section 2 starts emptying here
    # the platform centroid as the code moves it: 2175 mm * (s/5, s/3, s) with jumps
    assert fbtb_beam.platform_fraction("code", 0.1) == pytest.approx(0.02)
    assert fbtb_beam.platform_fraction("code", 0.5) == pytest.approx(0.5 / 3)
    assert fbtb_beam.platform_fraction("code", 0.8) == pytest.approx(0.8)
    assert fbtb_beam.platform_fraction("linear", 0.5) == 0.5


def test_modes_of_the_4m_and_2m_beams():
    m4 = fbtb_beam.modes(B, fbtb_beam.layout(B, 1.0))
    m2 = fbtb_beam.modes(B, fbtb_beam.layout(B, 0.0))
    assert m4[0].freq_hz == pytest.approx(0.35, abs=0.02)  # docs/design.md 4.2: about 0.35 Hz clamped
    assert m2[0].freq_hz > 2.5 * m4[0].freq_hz
    assert m4[1].freq_hz > 5 * m4[0].freq_hz


def test_plant_explicit_steps_stay_stable_in_the_2m_layout_and_mass_shifting_keeps_stepping():
    p = FbtbPlant(M, 2.0, 0.0)
    for _ in range(2000):
        p.step(5.0)
    s = p.state
    assert all(math.isfinite(v) for v in s.section_angles_rad)
    assert s.theta_dot_rad_s > 0
    p.translate(4.0, 0.5)
    for _ in range(1000):
        p.step(0.0)
    s = p.state
    assert s.length_m == pytest.approx(4.0)
    assert s.platform_radius_m == pytest.approx(B.platform_radius_4m_m)
    assert math.hypot(*s.tip_xy_m) == pytest.approx(B.platform_radius_4m_m, rel=1e-2)
    with pytest.raises(InputError, match="outside the 2..4 m"):
        p.translate(5.0, 1.0)


def test_bad_machine_file_names_the_key(tmp_path):
    text = (M.source and open(M.source).read()).replace("mass_2m_kg: [37.4818", "mass_2m_kg: [47.4818")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match=r"plant\.beam\.mass_2m_kg: total .* conserve"):
        load_machine(bad)


@pytest.mark.parametrize("model", ["thesis-code", "consistent"])
def test_modes_experiment_json(capsys, model):
    assert main(["experiment", "fbtb-modes", "--json", "--model", model]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == model
    by_len = {r["length_m"]: r for r in out["rows"]}
    assert by_len[4.0]["clamped_hz"][0] == pytest.approx(0.35, abs=0.02)
    # each model's notches sit at the modes of the beam held by that tuning's servo, by its
    # notch rule (the code's torque source: servo-held; consistent: the closed loop)
    fit = M.controller.fit(model.replace("-", "_"))
    for L, t in ((4.0, "4m"), (2.0, "2m")):
        for k in range(2):
            assert by_len[L][f"servo_{t}_hz"][k] == pytest.approx(fit.tunings[t].notch_hz[k], rel=0.02)
    sched = {L: by_len[L]["servo_scheduled_hz"] for L in fit.scheduled.length_m}
    assert [v[0] for v in sched.values()] == pytest.approx(fit.scheduled.notch1_hz, rel=0.02)
    assert [v[1] for v in sched.values()] == pytest.approx(fit.scheduled.notch2_hz, rel=0.02)


def test_a_fit_per_actuator_model_is_required_and_checked(tmp_path):
    text = open(M.source).read()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("    consistent:\n      notch_rule:", "    consistant:\n      notch_rule:"))
    with pytest.raises(ConfigError, match=r"controller\.fits: needs a fit named 'consistent'"):
        load_machine(bad)
    bad.write_text(text.replace("notch_hz: [0.195, 2.94]", "notch_hz: [0.195]"))
    with pytest.raises(ConfigError, match=r"controller\.fits\.thesis_code\.tunings\.4m\.notch_hz: expected 2 items"):
        load_machine(bad)
    bad.write_text(text.replace("notch_rule: servo_held", "notch_rule: clamped"))
    with pytest.raises(ConfigError, match=r"fits\.thesis_code\.notch_rule: wrong value 'clamped'"):
        load_machine(bad)
    with pytest.raises(InputError, match="unknown actuator model"):
        M.with_model("thesis")


def test_experiment_refuses_an_awp_machine(capsys):
    assert main(["experiment", "fbtb-modes", "--machine", "awp24"]) == 1
    assert "not a flexible beam test bed" in capsys.readouterr().err


def test_pressure_feedback_reading_is_checked_and_a_missing_pressure_is_refused(tmp_path):
    from awp_console.control.fbtb_controller import FbtbControl

    text = open(M.source).read()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("pressure_signal: measured", "pressure_signal: guessed"))
    with pytest.raises(ConfigError, match=r"fits\.consistent\.pressure_signal: wrong value 'guessed'"):
        load_machine(bad)
    bad.write_text(text.replace("pressure_gain_V_Pa: 2.095e-5", "pressure_gain_V_Pa: -1.0"))
    with pytest.raises(ConfigError, match=r"fits\.consistent\.pressure_gain_V_Pa"):
        load_machine(bad)
    # the consistent fit feeds back the measured load pressure: a caller that gives none is told
    ctl = FbtbControl(M.controller, "4m", 1e-3, 0.0, 4.0, "consistent")
    assert ctl.needs_pressure and ctl.gains.aux == 2.095e-5
    with pytest.raises(InputError, match="no load pressure was given"):
        ctl.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 4.0)
    # and the pressure term acts on it: more load pressure, less valve opening (negative feedback)
    a = ctl.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 4.0, pressure_Pa=0.0)
    b = ctl.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 4.0, pressure_Pa=1e5)
    assert b - a == pytest.approx(-2.095e-5 * 1e5)
    # the code's fit keeps eq. 7 as the code computes it (J th''/Dm) and the thesis's aux
    code = FbtbControl(M.controller, "4m", 1e-3, 0.0, 4.0, "thesis_code")
    assert not code.needs_pressure and code.gains.aux == 2.6e-8
