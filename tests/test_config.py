"""Machine-file loading and validation errors (real YAML files on disk)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from awp_console.config import MACHINES_DIR, load_machine, read_yaml
from awp_console.errors import ConfigError


def _raw() -> dict:
    return read_yaml(MACHINES_DIR / "awp24.yaml")


def _write(tmp_path: Path, raw: dict) -> Path:
    p = tmp_path / "machine.yaml"
    p.write_text(yaml.safe_dump(raw))
    return p


def test_awp24_loads_into_frozen_dataclasses():
    m = load_machine("awp24")
    assert m.name == "awp24"
    assert m.geometry.L_O0O1_m > 0
    assert len(m.geometry.dh) == 5
    assert m.controller.shaper.lift.l3_m[0] < m.controller.shaper.lift.l3_m[-1]
    assert m.hardware.lift_cylinder.area_piston_m2 > m.hardware.lift_cylinder.area_annulus_m2
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.controller.rate_hz = 1.0  # type: ignore[misc]


def test_exponent_floats_without_dot_or_sign_are_numbers():
    m = load_machine("awp24")
    assert m.plant.boom.sections[0].EI_lift_Nm2 == pytest.approx(1.55e8)


def _set(raw: dict, path: str, value) -> None:
    keys = path.split(".")
    d = raw
    for k in keys[:-1]:
        d = d[int(k)] if isinstance(d, list) else d[k]
    if value is KeyError:
        del d[keys[-1]]
    else:
        d[keys[-1]] = value


@pytest.mark.parametrize(
    "path, value, key_path, words",
    [
        ("controller.rate_hz", "fast", "controller.rate_hz", "wrong type"),
        ("controller.axis.lift.kp_per_s", -1.0, "controller.axis.lift.kp_per_s", "out of range"),
        ("controller.safety", KeyError, "controller.safety", "missing key"),
        ("limits.joints.theta2_deg.mystery", 1.0, "limits.joints.theta2_deg.mystery", "unknown key"),
        ("controller.shaper.lift.l3_m", [8.75, 22.0, 15.0], "controller.shaper.lift.l3_m", "not monotonic"),
        ("controller.shaper.slew.zeta", [0.03, 0.02], "controller.shaper.slew.zeta", "expected 3 items"),
        ("limits.joints.l3_m", {"min": 22.0, "max": 8.0}, "limits.joints.l3_m.max", "max > min"),
        ("geometry.dh.1.type", "spherical", "geometry.dh[1].type", "one of"),
        ("kind", "crane", "kind", "expected one of"),
    ],
)
def test_validation_errors_name_file_key_and_expectation(tmp_path, path, value, key_path, words):
    raw = _raw()
    _set(raw, path, value)
    p = _write(tmp_path, raw)
    with pytest.raises(ConfigError) as e:
        load_machine(p)
    msg = str(e.value)
    assert msg.startswith(str(p)), msg
    assert f": {key_path}:" in msg, msg
    assert words in msg, msg


def test_invalid_yaml_names_line(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("kind: awp\nname: [unclosed\n")
    with pytest.raises(ConfigError, match=r"invalid YAML: line \d+"):
        load_machine(p)


def test_cli_reports_config_error_as_one_line_without_traceback(tmp_path):
    raw = _raw()
    _set(raw, "controller.rate_hz", "fast")
    p = _write(tmp_path, raw)
    r = subprocess.run(
        [sys.executable, "-m", "awp_console", "kinematics", "--machine", str(p), "--fk", "0", "-45", "10", "0"],
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "controller.rate_hz" in lines[0], r.stderr


def test_shaper_calibration_file_replaces_the_inline_table(tmp_path):
    raw = _raw()
    raw["controller"]["shaper_calibration_file"] = "cal.yaml"
    (tmp_path / "cal.yaml").write_text(
        yaml.safe_dump(
            {
                "shaper": {
                    "lift": {"l3_m": [9.0, 22.0], "omega_rad_s": [15.0, 5.0], "zeta": [0.03, 0.02]},
                    "slew": {"l3_m": [9.0, 22.0], "omega_rad_s": [12.0, 4.0], "zeta": [0.03, 0.02]},
                }
            }
        )
    )
    m = load_machine(_write(tmp_path, raw))
    assert m.controller.shaper.lift.l3_m == (9.0, 22.0)
    assert m.controller.shaper.slew.omega_rad_s == (12.0, 4.0)


def test_bad_calibration_file_names_its_own_path(tmp_path):
    raw = _raw()
    raw["controller"]["shaper_calibration_file"] = "cal.yaml"
    (tmp_path / "cal.yaml").write_text(
        yaml.safe_dump(
            {
                "shaper": {
                    "lift": {"l3_m": [22.0, 9.0], "omega_rad_s": [15.0, 5.0], "zeta": [0.03, 0.02]},
                    "slew": {"l3_m": [9.0, 22.0], "omega_rad_s": [12.0, 4.0], "zeta": [0.03, 0.02]},
                }
            }
        )
    )
    with pytest.raises(ConfigError, match=r"cal\.yaml: shaper\.lift\.l3_m: table is not monotonic"):
        load_machine(_write(tmp_path, raw))


# -- the shaper table's optional payload axis (eq. 14 extended to f(l3, m_payload)) -------------


def _cal_with(tmp_path: Path, lift: dict) -> Path:
    raw = _raw()
    raw["controller"]["shaper_calibration_file"] = "cal.yaml"
    (tmp_path / "cal.yaml").write_text(
        yaml.safe_dump(
            {"shaper": {"lift": lift, "slew": {"l3_m": [9.0, 22.0], "omega_rad_s": [12.0, 4.0], "zeta": [0.03, 0.02]}}}
        )
    )
    return _write(tmp_path, raw)


LIFT_2D = {
    "l3_m": [9.0, 15.0, 22.0],
    "payload_kg": [0.0, 227.0],
    "omega_rad_s": [[17.0, 11.0, 6.5], [16.0, 9.8, 5.5]],
    "zeta": [[0.037, 0.027, 0.021], [0.036, 0.026, 0.020]],
}


def test_calibration_with_payload_axis_loads_beside_a_table_without(tmp_path):
    m = load_machine(_cal_with(tmp_path, LIFT_2D))
    lift, slew = m.controller.shaper.lift, m.controller.shaper.slew
    assert lift.payload_kg == (0.0, 227.0) and lift.payload_axis == (0.0, 227.0)
    assert lift.omega_rad_s == ((17.0, 11.0, 6.5), (16.0, 9.8, 5.5)) == lift.omega_rows
    assert lift.zeta_rows[1] == (0.036, 0.026, 0.020)
    assert slew.payload_kg is None and slew.payload_axis == (0.0,)  # 1-D: one row at every load
    assert slew.omega_rows == ((12.0, 4.0),) and slew.omega_rad_s == (12.0, 4.0)


def test_the_committed_calibration_has_a_payload_axis():
    m = load_machine("awp24")
    for t in (m.controller.shaper.lift, m.controller.shaper.slew):
        assert t.payload_kg is not None and t.payload_kg[0] == 0.0 and t.payload_kg[-1] >= m.rated_payload_kg
        assert len(t.omega_rows) == len(t.payload_kg) and all(len(r) == len(t.l3_m) for r in t.omega_rows)


def _with(key: str, value) -> dict:
    lift = {k: v for k, v in LIFT_2D.items() if k != key}
    if value is not KeyError:
        lift[key] = value
    return lift


@pytest.mark.parametrize(
    "lift, key_path, words",
    [
        (
            _with("omega_rad_s", [[17.0, 11.0, 6.5]]),
            "shaper.lift.omega_rad_s",
            "expected 2 rows (one per payload_kg) of 3 numbers (one per l3_m), got 1 rows",
        ),
        (
            _with("zeta", [[0.037, 0.027], [0.036, 0.026, 0.020]]),
            "shaper.lift.zeta[0]",
            "expected 3 items (one per l3_m), got 2",
        ),
        (_with("omega_rad_s", [17.0, 11.0, 6.5]), "shaper.lift.omega_rad_s", "with payload_kg, expected 2 rows"),
        (
            _with("payload_kg", KeyError),
            "shaper.lift.omega_rad_s",
            "a list of rows (a table of rows, one per payload, needs payload_kg",
        ),
        (_with("payload_kg", [227.0, 0.0]), "shaper.lift.payload_kg", "not monotonic"),
        (_with("payload_kg", [-5.0, 227.0]), "shaper.lift.payload_kg", "expected >= 0"),
        (
            _with("omega_rad_s", [[17.0, 11.0, 6.5], [16.0, -9.8, 5.5]]),
            "shaper.lift.omega_rad_s[1]",
            "value -9.8 (item 1) out of range: expected > 0",
        ),
        (_with("zeta", [[0.037, 0.027, 0.021], [0.036, 1.2, 0.020]]), "shaper.lift.zeta[1]", "expected in [0, 1)"),
        (
            _with("omega_rad_s", [[17.0, 11.0, 6.5], 16.0]),
            "shaper.lift.omega_rad_s",
            "expected a list of numbers or a list of lists of numbers",
        ),
    ],
)
def test_payload_table_errors_name_file_key_and_shape(tmp_path, lift, key_path, words):
    p = _cal_with(tmp_path, lift)
    with pytest.raises(ConfigError) as e:
        load_machine(p)
    msg = str(e.value)
    assert msg.startswith(str(tmp_path / "cal.yaml")), msg
    assert f": {key_path}:" in msg, msg
    assert words in msg, msg
