"""Exports: a run as MCAP (read back with the mcap reader), the machine as URDF (parsed with
yourdfpy, its forward kinematics checked against control/kinematics)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.control.kinematics import Joints, Kinematics


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "awp_console", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        stdin=subprocess.DEVNULL,
    )


@pytest.fixture(scope="module")
def recorded_log(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("log")
    r = _cli(["record", "--seconds", "2", "--log", "run.blf"], folder)
    assert r.returncode == 0, r.stderr
    return folder / "run.blf"


def _read_mcap(path: Path) -> dict[str, list[tuple[int, dict]]]:
    from mcap.reader import make_reader

    topics: dict[str, list[tuple[int, dict]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            props = json.loads(schema.data)["properties"]
            doc = json.loads(message.data)
            assert set(doc) <= set(props)
            topics.setdefault(channel.topic, []).append((message.log_time, doc))
    return topics


def test_mcap_from_a_recorded_can_log(recorded_log, tmp_path):
    import can

    from awp_console.link.codec import CanCodec

    r = _cli(["export", "mcap", str(recorded_log), "-o", "run.mcap", "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    topics = _read_mcap(tmp_path / "run.mcap")
    frames = list(can.LogReader(str(recorded_log)))
    codec = CanCodec()
    decoded = [codec.decode(m) for m in frames]
    assert sum(len(v) for v in topics.values()) == len(decoded) == summary["messages"]
    assert {f"/can/{n}" for n, _ in decoded} == set(topics)
    for msgs in topics.values():  # time order per channel, stamps from the frames
        times = [t for t, _ in msgs]
        assert times == sorted(times)
    first_boom = next(s for n, s in decoded if n == "BoomSensors")
    t0, doc = topics["/can/BoomSensors"][0]
    for k, v in first_boom.items():
        assert doc[k] == pytest.approx(v)
    assert t0 == round(doc["t_s"] * 1e9)


def test_mcap_from_a_twin_run(tmp_path):
    r = _cli(["export", "mcap", "--twin-seconds", "1", "-o", "twin.mcap"], tmp_path)
    assert r.returncode == 0, r.stderr
    topics = _read_mcap(tmp_path / "twin.mcap")
    assert {"/can/BoomSensors", "/can/TipAccel", "/can/ValveCommand"} <= set(topics)
    assert len(topics["/can/TipAccel"]) >= 100


@pytest.mark.parametrize(
    "content, name, words",
    [
        (b"garbage\n", "bad.log", "not a .log log"),
        (b"", "empty.blf", "empty file, not a .blf log"),
        (bytes(range(256)) * 4, "noise.blf", "not a .blf log"),
    ],
)
def test_mcap_refuses_unreadable_logs_in_one_line(tmp_path, content, name, words):
    (tmp_path / name).write_bytes(content)
    r = _cli(["export", "mcap", name, "-o", "x.mcap"], tmp_path)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert name in r.stderr and words in r.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_export_checks_the_output_before_running(tmp_path):
    r = _cli(["export", "mcap", "--twin-seconds", "60", "-o", "/nonexistent/dir/x.mcap"], tmp_path)
    assert r.returncode == 1 and "folder /nonexistent/dir does not exist" in r.stderr
    r = _cli(["export", "urdf", "--machine", "fbtb", "-o", "x.urdf"], tmp_path)
    assert r.returncode == 1 and "kind 'fbtb'" in r.stderr


@pytest.fixture(scope="module")
def urdf_file(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("urdf")
    r = _cli(["export", "urdf", "--machine", "awp24", "-o", "awp24.urdf"], folder)
    assert r.returncode == 0, r.stderr
    return folder / "awp24.urdf"


def test_urdf_parses_with_theta4_a_mimic_of_theta2(urdf_file):
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(urdf_file), load_meshes=False, build_collision_scene_graph=False)
    assert urdf.validate()
    assert list(urdf.actuated_joint_names) == ["theta1", "theta2", "l3", "theta5"]
    theta4 = urdf.joint_map["theta4"]
    assert theta4.mimic.joint == "theta2" and theta4.mimic.multiplier == -1.0
    l3 = urdf.joint_map["l3"]
    m = load_machine("awp24")
    assert l3.type == "prismatic" and l3.limit.lower == m.limits.joints.l3_m.min


@pytest.mark.parametrize(
    "deg1, deg2, l3, deg5",
    [
        (0.0, -90.0, 8.75, 0.0),
        (35.0, -45.0, 15.0, 20.0),
        (-170.0, -20.0, 22.65, -80.0),
        (300.0, -104.0, 12.3, 45.0),
    ],
)
def test_urdf_forward_kinematics_matches_control_kinematics(urdf_file, deg1, deg2, l3, deg5):
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(urdf_file), load_meshes=False, build_collision_scene_graph=False)
    r = math.radians
    urdf.update_cfg({"theta1": r(deg1), "theta2": r(deg2), "l3": l3, "theta5": r(deg5)})
    kin = Kinematics(load_machine("awp24"))
    j = Joints(r(deg1), r(deg2), l3, r(deg5))
    want = kin.fk_frames(j)
    got = urdf.get_transform("basket", "O0")
    np.testing.assert_allclose(got, want[-1], atol=1e-9)
    p = kin.fk(j)
    np.testing.assert_allclose(got[:3, 3], [p.x, p.y, p.z], atol=1e-9)
    assert got[2, 2] == pytest.approx(1.0)  # the basket stays level
    for i, name in enumerate(["theta1", "theta2", "l3", "theta4", "theta5"], 1):  # every DH frame
        np.testing.assert_allclose(urdf.get_transform(f"{name}_link", "O0") @ _rest(kin, i), want[i], atol=1e-9)
    ground = urdf.get_transform("O0", "ground")
    assert ground[2, 3] == pytest.approx(kin.machine.geometry.base_height_m)


def _rest(kin: Kinematics, i: int) -> np.ndarray:
    from awp_console.export.urdf import _constant

    return _constant(kin.machine.geometry.dh[i - 1])
