"""The tip accelerometer as fitted: specific force in the basket frame, and the one helper that
turns it back into the tip's motion."""

import csv
import math

import numpy as np
import pytest

from awp_console.cli import main
from awp_console.config import load_machine
from awp_console.control.accel import (
    G_MPS2,
    tip_accel_turntable,
    tip_accel_world,
    tip_accel_world_array,
    tip_accels_turntable,
    vibration_magnitude,
)
from awp_console.control.kinematics import Joints
from awp_console.link.twin import TwinLink
from awp_console.signals import AccelSample, ValveDemands
from awp_console.sim.awp import PlantJoints


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def _samples(link, seconds, demands=None):
    out, th5 = [], []
    if demands is not None:
        link.send_demands(demands)
    for _ in range(round(seconds / 0.01)):
        link.advance(0.01)
        f = link.read_sensors()
        out.extend(f.accel)
        th5.extend([f.theta5_rad.value] * len(f.accel))
    return np.array([(s.t_s, s.ax_mps2, s.ay_mps2, s.az_mps2) for s in out]), np.array(th5)


@pytest.mark.parametrize("theta5_deg", [0.0, 60.0])
def test_at_rest_the_sensor_reads_plus_g_up(machine, theta5_deg):
    link = TwinLink(machine, initial=PlantJoints(0.3, -math.pi / 2, 15.0, math.radians(theta5_deg)), seed=3)
    acc, _ = _samples(link, 2.0)
    noise = machine.sensors.tip_accelerometer.noise_std
    n = len(acc)
    assert n == 400  # 200 Hz
    mean, std = acc[:, 1:].mean(axis=0), acc[:, 1:].std(axis=0)
    assert np.all(np.abs(mean - (0.0, 0.0, G_MPS2)) < 5 * noise / math.sqrt(n) + 2e-3)
    assert np.all((0.7 * noise < std) & (std < 1.3 * noise))  # the sensor's noise, nothing else
    world = tip_accel_world_array(acc[:, 1:], 0.3, math.radians(theta5_deg))
    assert np.all(np.abs(world.mean(axis=0)) < 5 * noise / math.sqrt(n) + 2e-3)  # gravity removed


def _band_rms(t, x, omega):
    import scipy.signal

    fs = 1.0 / np.median(np.diff(t))
    f0 = omega / (2 * math.pi)
    sos = scipy.signal.butter(2, [0.7 * f0, 1.4 * f0], btype="band", fs=fs, output="sos")
    return float(np.sqrt(np.mean(scipy.signal.sosfiltfilt(sos, x - x.mean()) ** 2)))


def test_basket_yawed_60_deg_splits_a_slew_vibration_1p73_to_1(machine):
    """A slew ring-down: the vibration is lateral to the boom (turntable y). With the basket
    turned by theta5 = 60 deg its x axis sees sin 60 and its y axis cos 60 of it: 1.73 : 1."""
    link = TwinLink(machine, initial=PlantJoints(0.0, -math.pi / 2, 15.0, math.radians(60.0)), seed=4)
    q = machine.hardware.valves.slew.max_flow_m3s
    _samples(link, 1.0, ValveDemands(slew_m3s=q))
    acc, th5 = _samples(link, 6.0, ValveDemands())
    omega = link.truth().omega_slew
    keep = acc[:, 0] > acc[0, 0] + 0.5
    rx, ry = (_band_rms(acc[keep, 0], acc[keep, i], omega) for i in (1, 2))
    assert rx / ry == pytest.approx(math.tan(math.radians(60.0)), rel=0.05)
    # through the helper, back in the turntable frame: the vibration is on y again
    tt = tip_accel_world_array(acc[keep, 1:], 0.0, th5[keep])
    lat, ax = (_band_rms(acc[keep, 0], tt[:, i], omega) for i in (1, 0))
    assert lat > 10 * ax


def test_helpers_turn_and_remove_gravity():
    s = AccelSample(0.0, 1.0, 0.0, G_MPS2 + 0.5)
    x, y, z = tip_accel_world(s, Joints(math.radians(30.0), -1.0, 15.0, math.radians(60.0)))
    assert (x, y, z) == pytest.approx((0.0, 1.0, 0.5), abs=1e-12)  # basket x heads at 90 deg
    assert tip_accel_turntable(s, math.radians(90.0)) == pytest.approx((0.0, 1.0, 0.5), abs=1e-12)
    assert vibration_magnitude((3.0, 4.0, G_MPS2)) == pytest.approx(5.0)
    arr = tip_accel_world_array(np.array([[1.0, 0.0, G_MPS2 + 0.5]]), math.radians(30.0), math.radians(60.0))
    assert arr[0] == pytest.approx((0.0, 1.0, 0.5), abs=1e-12)


def test_mount_offset_comes_from_the_machine_file(machine, tmp_path):
    import yaml

    assert machine.sensors.tip_accelerometer.mount_offset_m == (0.6, 0.0, 1.1)
    raw = yaml.safe_load(open(machine.source))
    raw["sensors"]["tip_accelerometer"]["mount_offset_m"] = [0.6, 0.0]
    raw["controller"].pop("shaper_calibration_file")
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(raw))
    from awp_console.errors import ConfigError

    with pytest.raises(ConfigError) as e:
        load_machine(str(p))
    assert "sensors.tip_accelerometer.mount_offset_m" in str(e.value) and "3 items" in str(e.value)


def test_offset_sensor_feels_the_basket_turning(machine):
    """The basket rotator spinning up: a sensor 0.6 m ahead of the yaw axis feels the tangential
    acceleration alpha * r (on its y axis) while a sensor on the axis feels nothing of it."""
    from dataclasses import replace

    still = replace(
        machine,
        sensors=replace(
            machine.sensors,
            tip_accelerometer=replace(machine.sensors.tip_accelerometer, noise_std=0.0, quantization=0.0),
        ),
    )
    on_axis = replace(
        still,
        sensors=replace(
            still.sensors, tip_accelerometer=replace(still.sensors.tip_accelerometer, mount_offset_m=(0.0, 0.0, 0.0))
        ),
    )
    q = machine.hardware.valves.yaw.max_flow_m3s
    peaks = []
    for m in (still, on_axis):
        link = TwinLink(m, initial=PlantJoints(0.0, -math.pi / 2, 10.0, 0.0), seed=5)
        acc, _ = _samples(link, 0.6, ValveDemands(yaw_m3s=q))
        peaks.append(float(np.max(np.abs(acc[:, 2]))))
    assert peaks[0] > 5 * peaks[1] + 1e-3


def test_ringdown_csv_keeps_its_columns_and_carries_the_sensor(machine, tmp_path, capsys):
    out = tmp_path / "r.csv"
    assert main(["experiment", "ringdown", "--l3", "12", "--seconds", "3", "--csv", str(out), "--json"]) == 0
    rows = list(csv.reader(open(out)))
    assert rows[0] == ["t_s", "ax_mps2", "ay_mps2", "az_mps2"]
    az = np.array([float(r[3]) for r in rows[1:]])
    assert abs(np.median(az) - G_MPS2) < 0.1  # what the sensor reports: gravity in
    import json

    d = json.loads(capsys.readouterr().out)
    assert d["omega_rad_s"] == pytest.approx(d["model_omega_rad_s"], rel=0.03)


def test_ringdown_refuses_an_angle_outside_the_boom_range(capsys, tmp_path):
    assert main(["experiment", "ringdown", "--l3", "12", "--theta2-deg", "1000", "--csv", str(tmp_path / "x.csv")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--theta2-deg 1000" in err[0] and "-104" in err[0]


def test_tip_accels_turntable_is_tip_accel_turntable_per_sample():
    """The telemetry's batch form (one yaw rotation for all the tick's samples) gives exactly the
    per-sample function's values, AccelSamples and plain triples alike."""
    samples = [AccelSample(0.01 * i, 0.3 * i - 1.0, 0.7 - 0.2 * i, G_MPS2 + 0.05 * i) for i in range(5)]
    samples.append((0.4, -0.1, 9.9))
    for th5 in (0.0, 0.37, -2.9):
        assert tip_accels_turntable(samples, th5) == [tip_accel_turntable(s, th5) for s in samples]
    assert tip_accels_turntable([], 1.0) == []
