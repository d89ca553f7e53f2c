"""Calibration: identification on a real ring-down, smooth fits, the table file, the sag fit."""

import math

import pytest
import yaml

from awp_console.config import load_machine
from awp_console.config.awp import ShaperCalibration
from awp_console.config.schema import build
from awp_console.control.deflection import G, delta_theta2
from awp_console.experiments.calibrate import (
    LengthFit,
    ModalPoint,
    RingDown,
    SagPoint,
    calibration_yaml,
    fit_deflection,
    fit_lengths,
    identify_point,
    identify_ring_downs,
    run_ring_downs,
)


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


@pytest.mark.parametrize("axis", ["lift", "slew"])
def test_ring_down_identifies_the_twins_mode_at_its_elevation(machine, axis):
    """From the accelerometer alone (specific force, basket turned 40 deg on the boom), at 60 deg
    elevation where the mode is far from its horizontal value."""
    rd = RingDown(axis, 15.0, 60.0, 227.0, record_s=4.0, theta5_deg=40.0)
    rec = run_ring_downs(machine, [rd], jobs=1)[0]
    assert abs(rec.elevation_stop_deg - 60.0) < 1.0  # the lift ring-down stops where asked
    assert abs(float(abs(rec.accel[:, 2].mean())) - G) < 0.2  # the sensor reports gravity too
    p = identify_point(rd, rec)
    assert p.omega_id == pytest.approx(p.omega_true, rel=0.01)
    assert p.zeta_id == pytest.approx(p.zeta_true, rel=0.10)
    horizontal = identify_point(
        rd, run_ring_downs(machine, [RingDown(axis, 15.0, 0.0, 227.0, record_s=4.0)], jobs=1)[0]
    )
    assert abs(p.omega_id / horizontal.omega_id - 1.0) > 0.10  # the elevation matters


def test_ring_downs_in_worker_processes_equal_the_serial_ones(machine):
    import numpy as np

    grid = [
        RingDown("lift", 12.0, 30.0, 0.0, record_s=2.0),
        RingDown("slew", 18.0, 45.0, 227.0, record_s=2.0),
        RingDown("slew", 10.0, 0.0, 100.0, record_s=2.0),
    ]
    serial = run_ring_downs(machine, grid, jobs=1)
    pooled = run_ring_downs(machine, grid, jobs=2)
    for a, b in zip(serial, pooled):
        assert np.array_equal(a.t, b.t) and np.array_equal(a.accel, b.accel)  # bit for bit
        assert (a.t_zero, a.omega_true, a.elevation_stop_deg) == (b.t_zero, b.omega_true, b.elevation_stop_deg)
    # identified in the workers (the job carries no machine: the workers hold it) = identified here
    assert identify_ring_downs(machine, grid, jobs=2) == [identify_point(rd, r) for rd, r in zip(grid, serial)]


def test_fit_recovers_a_power_law_and_the_table_loads():
    pts = [
        ModalPoint("lift", l3, 9.7 * (15 / l3) ** 1.2, 0.026 * (15.7 / l3) ** 0.6, 0, 0, 0)
        for l3 in (8.75, 12, 15, 19, 22.65)
    ]
    f = fit_lengths(pts)
    assert f.omega(10.0) == pytest.approx(9.7 * 1.5**1.2, rel=1e-9)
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


def test_calibrate_writes_a_3d_table_that_loads_and_reproduces_the_modes(tmp_path, capsys):
    """Reduced: 2 lengths x 2 elevations x 2 payloads x 2 planes, short records."""
    import json

    from awp_console.cli import main
    from awp_console.config import MACHINES_DIR, read_yaml
    from awp_console.control.shaping import design_for_l3

    out = tmp_path / "cal.yaml"
    rc = main(
        [
            "experiment",
            "calibrate",
            "--l3",
            "11",
            "19",
            "--payload-kg",
            "227",
            "0",
            "--elevation-deg",
            "50",
            "5",
            "--record-s",
            "3",
            "--table-points",
            "8",
            "--write",
            str(out),
            "--json",
            "--no-report",
        ]
    )
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    for key in (
        "payload_kg",
        "elevation_deg",
        "max_omega_err_pct",
        "max_zeta_err_pct",
        "omega_within_3pct",
        "zeta_within_20pct",
        "fits",
        "written",
        "cases",
        "by_elevation",
    ):
        assert key in res, key
    assert res["payload_kg"] == [0.0, 227.0] and res["elevation_deg"] == [5.0, 50.0] and res["omega_within_3pct"]
    assert set(res["by_payload"]) == {"0", "227"} and res["omega_payload_shift_pct"]["lift"] > 8.0
    assert res["omega_elevation_shift_pct"]["lift"] > 10.0 > -10.0 > res["omega_elevation_shift_pct"]["slew"]
    assert len(res["fits"]["slew"]["log_omega_coef"]) == 2
    assert len(res["cases"]) == 16
    raw = read_yaml(MACHINES_DIR / "awp24.yaml")
    raw["controller"]["shaper_calibration_file"] = str(out)
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(raw))
    m = load_machine(tmp_path / "m.yaml")
    lift = m.controller.shaper.lift
    assert lift.payload_kg == (0.0, 227.0) and lift.elevation_deg == (5.0, 50.0) and len(lift.l3_m) == 8
    assert len(lift.omega_rad_s) == 2 and len(lift.omega_rad_s[1]) == 2 and len(lift.omega_rad_s[1][0]) == 8
    for c in res["cases"]:  # the table reproduces the twin's modes at the ring-down points
        table = getattr(m.controller.shaper, c["axis"])
        w, _ = design_for_l3(table, c["l3_m"], c["payload_kg"], math.radians(c["elevation_deg"]))
        assert w == pytest.approx(c["omega_true_rad_s"], rel=0.02)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--elevation-deg", "80"], "--elevation-deg 80 outside the boom's elevation range -14 .. 76 deg"),
        (["--elevation-deg", "-20", "10"], "--elevation-deg -20 outside"),
        (["--record-s", "1"], "--record-s 1 must be >= 2"),
        (["--jobs", "0"], "--jobs 0 must be >= 1"),
        (["--l3", "12"], "need ring-downs at >= 2 lengths"),
        (["--payload-kg", "500"], "--payload-kg 500 outside"),
    ],
)
def test_calibrate_bad_arguments_are_one_line(capsys, argv, words):
    from awp_console.cli import main

    assert main(["experiment", "calibrate", "--no-report"] + argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]


def test_calibration_yaml_round_trips_a_3d_table():
    f = {
        kg: {
            e: LengthFit((-1.2 - 0.001 * kg, math.log(9.7 * 15**1.2) - 0.004 * e), (-0.6, math.log(0.026 * 15.7**0.6)))
            for e in (0.0, 40.0)
        }
        for kg in (0.0, 227.0)
    }
    text = calibration_yaml({"lift": f, "slew": f}, [8.75, 15.0, 22.65], "test")
    cal = build(ShaperCalibration, yaml.safe_load(text)["shaper"], file="t", path="shaper")
    assert cal.lift.elevation_deg == (0.0, 40.0) and cal.lift.payload_kg == (0.0, 227.0)
    assert cal.lift.omega_rad_s[1][1][1] == pytest.approx(f[227.0][40.0].omega(15.0), rel=1e-4)
