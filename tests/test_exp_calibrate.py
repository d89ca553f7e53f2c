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


def test_calibrate_at_two_payloads_writes_a_2d_table_that_loads(tmp_path, capsys):
    """Reduced: 2 lengths, short records; identification and the written table's payload axis."""
    import json

    from awp_console.cli import main
    from awp_console.config import MACHINES_DIR, read_yaml
    from awp_console.control.shaping import design_for_l3

    out = tmp_path / "cal.yaml"
    rc = main(["experiment", "calibrate", "--l3", "11", "19", "--payload-kg", "227", "0", "--record-s", "4",
               "--table-points", "8", "--write", str(out), "--json", "--no-report", "--jobs", "2"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    for key in ("payload_kg", "max_omega_err_pct", "max_zeta_err_pct", "omega_within_3pct",
                "zeta_within_20pct", "fits", "written", "cases"):
        assert key in res, key
    assert res["payload_kg"] == [0.0, 227.0] and res["omega_within_3pct"]
    assert set(res["by_payload"]) == {"0", "227"} and res["omega_payload_shift_pct"]["lift"] > 8.0
    assert len(res["fits"]["slew"]["log_omega_coef"]) == 2
    assert {c["payload_kg"] for c in res["cases"]} == {0.0, 227.0} and len(res["cases"]) == 8
    raw = read_yaml(MACHINES_DIR / "awp24.yaml")
    raw["controller"]["shaper_calibration_file"] = str(out)
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(raw))
    m = load_machine(tmp_path / "m.yaml")
    lift = m.controller.shaper.lift
    assert lift.payload_kg == (0.0, 227.0) and len(lift.l3_m) == 8 and len(lift.omega_rows[1]) == 8
    for c in res["cases"]:  # the table reproduces the identified modes at the ring-down points
        if c["axis"] == "lift":
            w, _ = design_for_l3(lift, c["l3_m"], c["payload_kg"])
            assert w == pytest.approx(c["omega_true_rad_s"], rel=0.02)
