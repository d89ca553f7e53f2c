"""The twin link: the MachineLink contract on the in-process plant."""

import math

import pytest

from awp_console.config import load_machine
from awp_console.errors import InputError, LinkError
from awp_console.link import ValveDemands, open_link


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def test_open_by_name_and_read_start_pose(machine):
    with open_link("twin", machine) as link:
        f = link.read_sensors()
        sp = machine.plant.start_pose
        assert link.time_s == 0.0
        assert f.theta1_rad.value == pytest.approx(math.radians(sp.theta1_deg), abs=1e-3)
        assert f.tele_stroke_m.value == pytest.approx(0.0, abs=2e-3)
        assert link.truth().joints.l3 == pytest.approx(sp.l3_m)


def test_advance_carries_fractional_steps(machine):
    link = open_link("twin", machine)
    for _ in range(30):
        link.advance(0.0004)  # 0.4 plant steps each
    assert link.time_s == pytest.approx(0.012)
    assert link.plant.n == 12


def test_demand_moves_slew_and_sensor_follows(machine):
    link = open_link("twin", machine)
    q = machine.hardware.valves.slew.max_flow_m3s
    link.send_demands(ValveDemands(slew_m3s=q))
    for _ in range(200):
        link.advance(0.01)
        f = link.read_sensors()
    rate = q / machine.hardware.slew_drive.flow_per_rad_m3
    # 2 s at full flow, minus the spool lag (a fraction of a tenth of a second)
    assert 1.8 * rate < f.theta1_rad.value < 2.0 * rate
    assert link.stale_signals(f) == []
    assert len(f.accel) == 2  # 200 Hz accelerometer, read at 100 Hz


def test_accel_samples_not_repeated(machine):
    link = open_link("twin", machine)
    seen = []
    for _ in range(50):
        link.advance(0.01)
        seen.extend(s.t_s for s in link.read_sensors().accel)
    assert len(seen) == len(set(seen)) and seen == sorted(seen)
    assert len(seen) >= 98


def test_payload_and_reset(machine):
    link = open_link("twin", machine, payload_kg=0.0)
    link.set_payload(machine.rated_payload_kg * 1.1)
    assert link.truth().overload
    with pytest.raises(InputError):
        link.set_payload(machine.rated_payload_kg * 1.3)
    link.advance(0.5)
    link.reset()
    assert link.time_s == 0.0


def test_read_only_link_refuses_demands(machine):
    link = open_link("twin", machine, read_only=True)
    with pytest.raises(LinkError):
        link.send_demands(ValveDemands())


def test_stale_signals_names_each_reading_past_its_horizon(machine):
    # the quick answer for a healthy frame and the per-reading one agree at every edge: a reading
    # past its horizon is stale, one within it is not, a NaN stamp is not, a -inf one is
    import dataclasses

    from awp_console.config.awp import stale_horizons_s

    link = open_link("twin", machine)
    link.advance(1.0)
    f, now = link.read_sensors(), 5.0
    h = stale_horizons_s(machine)
    fresh = {name: r._replace(t_s=now) for name, r in f.readings().items()}
    assert link.stale_signals(dataclasses.replace(f, **fresh), now) == []
    for name in fresh:
        edge = now - h[name]  # (now - edge is h give or take a rounding: the comparison decides)
        cases = (
            (edge, now - edge > h[name]),
            (edge - 1e-6, True),
            (edge + 1e-6, False),
            (math.nan, False),
            (-math.inf, True),
        )
        for t_s, stale in cases:
            g = dataclasses.replace(f, **{**fresh, name: fresh[name]._replace(t_s=t_s)})
            assert link.stale_signals(g, now) == ([name] if stale else []), (name, t_s)
    every = {name: r._replace(t_s=-math.inf) for name, r in fresh.items()}
    assert link.stale_signals(dataclasses.replace(f, **every), now) == list(fresh)
