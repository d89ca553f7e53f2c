"""Hostile and absurd machine files: refused fast with one line naming the file and the key."""

from __future__ import annotations

import copy
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from awp_console.config import MACHINES_DIR, load_machine, read_yaml
from awp_console.config.yaml_loader import LOADERS, PythonLoader, Refused, load_yaml
from awp_console.errors import ConfigError

LAUGHS = "\n".join(  # 9 levels of 9 aliases: 9**9 strings if expanded
    ['x_a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    + [f"x_{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 9) + "]" for i in range(8)]
)


def _bomb() -> str:
    """The shipped machine file with a "billion laughs" as its description (about 10 kB)."""
    text = (MACHINES_DIR / "awp24.yaml").read_text()
    start = text.index("description:")
    end = text.index("\n", start)
    return LAUGHS + "\n" + text[:start] + "description: *i" + text[end:]


def _awp_raw() -> dict:
    raw = read_yaml(MACHINES_DIR / "awp24.yaml")
    raw["controller"]["shaper_calibration_file"] = str(MACHINES_DIR / "awp24_shaper_cal.yaml")
    return raw


def _write(tmp_path: Path, raw: dict, name: str = "machine.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(raw))
    return p


def _refused(path: Path) -> ConfigError:
    with pytest.raises(ConfigError) as e:
        load_machine(path)
    msg = str(e.value)
    assert msg.startswith(str(path)), msg
    assert "\n" not in msg and len(msg) < 400, msg
    return e.value


def test_billion_laughs_is_refused_fast_without_the_expansion(tmp_path):
    p = tmp_path / "bomb.yaml"
    p.write_text(_bomb())
    assert p.stat().st_size < 16_000  # a few kB of file (the machine file grows), 9**9 strings expanded
    # bounded work, not wall time (a loaded machine stretches wall time; expanding the bomb
    # took 150 s of CPU): this thread's CPU time stays far below one second
    t0 = time.thread_time()
    e = _refused(p)
    assert time.thread_time() - t0 < 1.0, time.thread_time() - t0
    assert "lol" not in str(e) and ("aliases" in str(e) or "expands" in str(e))


def test_alias_chain_below_the_alias_limit_still_cannot_expand(tmp_path):
    # 40 aliases, each doubling: 2**40 values if it were expanded
    lines = ["a0: &a0 [1, 1]"] + [f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}]" for i in range(1, 21)]
    p = tmp_path / "doubling.yaml"
    p.write_text("\n".join(lines) + "\nkind: awp\n")
    e = _refused(p)
    assert "expands to more than" in str(e) or "aliases" in str(e)


def test_oversized_file_is_refused_before_parsing(tmp_path):
    p = tmp_path / "big.yaml"
    p.write_text("kind: awp\n" + "# padding\n" * 200_000)
    assert "larger than" in str(_refused(p))


@pytest.mark.parametrize(
    "data, words",
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "binary file"),
        ("kind: awp\nname: caf\xe9\n".encode("latin-1"), "not UTF-8 text: byte 0xe9 at line 2"),
    ],
)
def test_binary_and_non_utf8_files(tmp_path, data, words):
    p = tmp_path / "bad.yaml"
    p.write_bytes(data)
    assert words in str(_refused(p))


def test_deep_nesting_is_refused_not_a_recursion_error(tmp_path):
    p = tmp_path / "deep.yaml"
    p.write_text("kind: awp\nx: " + "[" * 5000 + "]" * 5000 + "\n")
    assert "nested deeper than" in str(_refused(p))
    p.write_text("kind: awp\nx:\n" + "".join("  " * (i + 1) + f"k{i}:\n" for i in range(200)))
    assert "nested deeper than" in str(_refused(p))


def test_duplicate_keys_are_refused_with_both_lines(tmp_path):
    p = tmp_path / "dup.yaml"
    text = (MACHINES_DIR / "awp24.yaml").read_text()
    p.write_text(text.replace("rated_payload_kg: 227.0", "rated_payload_kg: 227.0\nrated_payload_kg: 2270.0", 1))
    e = _refused(p)
    assert "duplicate key 'rated_payload_kg'" in str(e) and "first at line" in str(e)


def test_a_folder_or_missing_file_named(tmp_path):
    assert "is a folder" in str(_refused(tmp_path))
    assert "No such file" in str(_refused(tmp_path / "nope.yaml"))


def _mutate(raw: dict, path: str, value) -> None:
    keys = path.split(".")
    d = raw
    for k in keys[:-1]:
        d = d[int(k)] if isinstance(d, list) else d[k]
    d[int(keys[-1]) if isinstance(d, list) else keys[-1]] = value


@pytest.mark.parametrize(
    "path, value, key, words",
    [
        ("plant.boom.sections.0.EI_lift_Nm2", 1e308, "plant.boom.sections[0].EI_lift_Nm2", "expected <= 1e+12 N m^2"),
        (
            "plant.boom.sections.1.mass_per_length_kg_m",
            1e300,
            "plant.boom.sections[1].mass_per_length_kg_m",
            "<= 10000",
        ),
        ("plant.boom.basket_mass_kg", 1e300, "plant.boom.basket_mass_kg", "<= 10000 kg"),
        ("rated_payload_kg", 1e308, "rated_payload_kg", "<= 10000 kg"),
        ("controller.deflection.EI_Nm2", 1e308, "controller.deflection.EI_Nm2", "<= 1e+12"),
        ("controller.rate_hz", 0.001, "controller.rate_hz", ">= 10 Hz"),
        ("sensors.lift_laser.rate_hz", 1e-6, "sensors.lift_laser.rate_hz", ">= 1 Hz"),
        ("sensors.tip_accelerometer.rate_hz", 7.0, "sensors.tip_accelerometer.rate_hz", "not a whole fraction"),
        ("plant.step_s", 1e-300, "plant.step_s", ">= 1e-05 s"),
        ("plant.start_pose.theta2_deg", 10.0, "plant.start_pose.theta2_deg", "outside limits.joints.theta2_deg"),
        ("plant.start_pose.l3_m", 30.0, "plant.start_pose.l3_m", "outside limits.joints.l3_m"),
        ("hardware.valves.lift.max_flow_m3s", 1e3, "hardware.valves.lift.max_flow_m3s", "<= 0.05 m^3/s"),
        ("plant.boom.sections.1.length_m", 0.5, "plant.boom.sections[1].length_m", "too short"),
        ("plant.boom.sections.2.length_m", 3.0, "plant.boom.sections[1]", "sections too short"),
        ("limits.joints.l3_m.max", 40.0, "limits.joints.l3_m", "outside the boom's travel"),
    ],
)
def test_physically_absurd_values_are_refused_with_their_bounds(tmp_path, path, value, key, words):
    raw = _awp_raw()
    _mutate(raw, path, value)
    e = _refused(_write(tmp_path, raw))
    assert e.key_path == key and words in e.message, str(e)


@pytest.mark.parametrize(
    "path, value, words",
    [
        ("plant.step_s", 1e-300, ">= 1e-05 s"),
        ("plant.beam.mass_4m_kg", [1e300] * 6, "<= 1000 kg"),
        ("plant.hydraulics.supply_pressure_Pa", 1e308, "<= 1e+08 Pa"),
    ],
)
def test_fbtb_absurd_values(tmp_path, path, value, words):
    raw = copy.deepcopy(read_yaml(MACHINES_DIR / "fbtb.yaml"))
    _mutate(raw, path, value)
    e = _refused(_write(tmp_path, raw))
    assert words in e.message, str(e)


def test_cli_prints_one_line_for_a_bad_machine_file(tmp_path):
    raw = _awp_raw()
    raw["plant"]["boom"]["sections"][0]["EI_lift_Nm2"] = 1e308
    p = _write(tmp_path, raw)
    r = subprocess.run(
        [sys.executable, "-m", "awp_console", "kinematics", "--machine", str(p), "--fk", "0", "-45", "10", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 1 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(p) in lines[0] and "EI_lift_Nm2" in lines[0], r.stderr


def test_libyaml_is_the_default_and_both_loaders_read_the_shipped_files_alike():
    """The C loader (libyaml, what PyYAML's wheels carry) parses; the Python one is the fallback
    and the reference: every shipped YAML file (machines, calibration, CAN maps, exercises)
    reads the same through both."""
    assert len(LOADERS) == 2 and LOADERS[-1] is PythonLoader
    files = sorted(MACHINES_DIR.parent.glob("*/*.yaml"))
    assert len(files) >= 5
    for f in files:
        text = f.read_text()
        assert load_yaml(text) == load_yaml(text, PythonLoader), f
    assert load_yaml("a: 1e8\nb: 2\n") == {"a": 1e8, "b": 2}  # YAML 1.1 would read "1e8" as a string


HOSTILE = {
    "laughs": (LAUGHS, ("aliases", "expands")),
    "doubling": (
        "\n".join(["a0: &a0 [1, 1]"] + [f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}]" for i in range(1, 21)]),
        ("expands",),
    ),
    "deep flow": ("x: " + "[" * 5000 + "]" * 5000, ("nested deeper than 40",)),
    "deep flow, under libyaml's bound": ("x: " + "[" * 500 + "]" * 500, ("nested deeper than 40",)),
    "deep block": ("x:\n" + "".join("  " * (i + 1) + f"k{i}:\n" for i in range(200)), ("nested deeper than 40",)),
    "many aliases": ("a: &a 1\nb: [" + ", ".join(["*a"] * 101) + "]", ("more than 100 aliases",)),
    "a cycle": ("a: &a [1, *a]\n", None),
    "duplicate": ("a: 1\nb: 2\na: 3\n", ("duplicate key 'a' (first at line 1)",)),
}


@pytest.mark.parametrize("name", HOSTILE)
@pytest.mark.parametrize("loader", LOADERS, ids=lambda c: c.__name__)
def test_both_loaders_refuse_the_same_files_with_the_same_words(loader, name):
    text, words = HOSTILE[name]
    if words is None:  # a self-referencing list: allowed by YAML, refused by neither
        data = load_yaml(text, loader)
        assert data["a"][1] is data["a"]
        return
    t0 = time.thread_time()
    with pytest.raises(Refused) as e:
        load_yaml(text, loader)
    assert time.thread_time() - t0 < 1.0
    assert any(w in e.value.problem for w in words), e.value.problem
    assert e.value.problem_mark is not None and "lol" not in e.value.problem
