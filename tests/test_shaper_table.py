"""Eq. 14 over l3 x elevation x payload: the 3-D table, its lookup, its file format, and the
time-varying ZV following the measured elevation."""

import math

import pytest
import yaml

from awp_console.config.awp import ShaperCalibration, ShaperTable
from awp_console.config.schema import build
from awp_console.control.shaping import (
    SHAPER_KINDS,
    SHAPERS,
    AxisShaper,
    design_for_l3,
    max_zv_delay,
    residual_vibration,
    zv,
)
from awp_console.errors import ConfigError, InputError

RATE = 100.0
L3 = (10.0, 15.0, 20.0)
EL = (0.0, 40.0)
KG = (0.0, 200.0)


def w(l3, el, kg):  # a multilinear function: the lookup must reproduce it exactly
    return 20.0 - 0.5 * l3 - 0.05 * el - 0.01 * kg + 0.0002 * l3 * el


def z(l3, el, kg):
    return 0.04 - 0.001 * l3 + 1e-5 * el + 1e-5 * kg


GRID = ShaperTable(
    L3,
    tuple(tuple(tuple(w(x, e, m) for x in L3) for e in EL) for m in KG),
    tuple(tuple(tuple(z(x, e, m) for x in L3) for e in EL) for m in KG),
    payload_kg=KG,
    elevation_deg=EL,
)


def test_trilinear_lookup_is_exact_on_a_multilinear_table_and_clamps():
    for m in KG:
        for e in EL:
            for x in L3:
                assert design_for_l3(GRID, x, m, math.radians(e)) == pytest.approx((w(x, e, m), z(x, e, m)), abs=1e-12)
    for x, e, m in ((12.5, 20.0, 100.0), (17.0, 33.0, 10.0), (10.1, 1.0, 199.0)):
        assert design_for_l3(GRID, x, m, math.radians(e)) == pytest.approx((w(x, e, m), z(x, e, m)), rel=1e-12)
    assert design_for_l3(GRID, 5.0, -10.0, math.radians(-30.0)) == pytest.approx((w(10, 0, 0), z(10, 0, 0)))
    assert design_for_l3(GRID, 30.0, 1e4, math.radians(80.0)) == pytest.approx((w(20, 40, 200), z(20, 40, 200)))
    assert design_for_l3(GRID, 15.0, 0.0) == pytest.approx((w(15, 0, 0), z(15, 0, 0)))  # None: horizontal
    with pytest.raises(InputError, match="elevation"):
        design_for_l3(GRID, 15.0, 0.0, math.nan)


def test_a_table_without_elevation_axis_is_the_same_at_every_elevation():
    t = ShaperTable(L3, ((12.0, 10.0, 8.0), (11.0, 9.0, 7.0)), ((0.03, 0.025, 0.02),) * 2, payload_kg=KG)
    for e in (-10.0, 0.0, 45.0, 75.0):
        assert design_for_l3(t, 12.0, 50.0, math.radians(e)) == design_for_l3(t, 12.0, 50.0)


def test_longest_delay_over_the_3d_table():
    longest = max_zv_delay(GRID)
    corner = min(((x, e, m) for x in L3 for e in EL for m in KG), key=lambda c: w(*c))
    assert longest == pytest.approx(zv(w(*corner), z(*corner))[1][-1], rel=1e-3)
    s = AxisShaper("tvzv", RATE, table=GRID)
    assert longest * RATE + 1 < s.history_len <= longest * RATE * 1.01 + 4
    buf = s._buf
    for th2 in (-math.pi / 2, -0.3, -1.9):
        for x in (10.0, 20.0):
            s.step(1e-4, x, 200.0, th2)
    assert s._buf is buf  # never reallocated in the tick


@pytest.mark.parametrize("axes", [(L3, EL, KG), (L3, (0.0,), KG), ((8.0, 19.0), EL, (0.0,))])
def test_longest_delay_is_the_lookup_of_every_sample(axes):
    """max_zv_delay (on arrays) against TableGrid.at + zv_raw sample by sample (the per-tick
    arithmetic): equal to the last bit, on a table with random values (the longest delay inside
    a cell as often as at a point), with and without payload and elevation axes."""
    import random

    from awp_console.control.shaper_table import _samples, table_grid
    from awp_console.control.shapers import zv_raw

    rng = random.Random(7)
    l3s, els, kgs = axes
    tw = tuple(tuple(tuple(rng.uniform(2.0, 9.0) for _ in l3s) for _ in els) for _ in kgs)
    tz = tuple(tuple(tuple(rng.uniform(0.0, 0.6) for _ in l3s) for _ in els) for _ in kgs)
    t = ShaperTable(l3s, tw, tz, payload_kg=kgs, elevation_deg=els)
    grid = table_grid(t)
    for n in ((3, 2, 1), (7, 5, 3)):
        xs, ps, es = _samples(grid.xs, n[0]), _samples(grid.ps, n[1]), _samples(grid.es, n[2])
        ref = max(zv_raw(*grid.at(x, p, e))[1] for x in xs for p in ps for e in es)
        assert max_zv_delay(t, *n) == ref


def test_tvzv_follows_the_measured_elevation():
    s = AxisShaper("tvzv", RATE, table=GRID)
    s.step(0.0, 15.0, 100.0, math.radians(20.0) - math.pi / 2)
    assert s.elevation_rad == pytest.approx(math.radians(20.0))
    assert s.omega_n == pytest.approx(w(15.0, 20.0, 100.0))
    s.step(0.0, 15.0, 100.0, math.nan)  # a missing reading holds the elevation
    assert s.omega_n == pytest.approx(w(15.0, 20.0, 100.0))
    s.step(0.0, 15.0, 100.0, math.radians(40.0) - math.pi / 2)
    assert s.omega_n == pytest.approx(w(15.0, 40.0, 100.0))
    amps, times = s.amplitudes, s.times_s
    assert residual_vibration(amps, times, w(15.0, 40.0, 100.0), z(15.0, 40.0, 100.0)) < 0.005


def test_controller_schedules_tvzv_on_the_measured_theta2():
    """The controller passes its measured theta2: the design at 50 deg differs from horizontal."""
    from awp_console.config import load_machine
    from awp_console.control.controller import OperatorCommand
    from awp_console.experiments.shaping import start_joints, twin_loop

    m = load_machine("awp24")
    designs = []
    for el in (0.0, 50.0):
        loop = twin_loop(m, start_joints(m, 15.0, math.radians(el)), 0.0)
        loop.controller.set_shaper("tvzv")
        loop.run(0.3, OperatorCommand(mode="open_loop", enable=True))
        ctrl = loop.controller
        j = ctrl.status.joints
        assert abs(math.degrees(j.theta2) + 90.0 - el) < 0.5
        for axis in ("lift", "slew"):
            want = design_for_l3(getattr(m.controller.shaper, axis), j.l3, ctrl.payload_kg, j.theta2 + math.pi / 2)[0]
            assert ctrl.status.omega_n[axis] == pytest.approx(want, rel=1e-3)
        designs.append(ctrl.status.omega_n)
    assert designs[1]["lift"] < 0.9 * designs[0]["lift"] and designs[1]["slew"] > 1.05 * designs[0]["slew"]


def test_one_kind_list_from_the_shaper_table():
    from awp_console.control import controller

    assert SHAPER_KINDS == tuple(SHAPERS) and controller.SHAPER_KINDS is SHAPER_KINDS
    assert set(SHAPER_KINDS) == {"none", "zv", "zvd", "ei", "tvzv"}


def _cal(lift: dict) -> dict:
    return {"lift": lift, "slew": {"l3_m": [9.0, 22.0], "omega_rad_s": [12.0, 4.0], "zeta": [0.03, 0.02]}}


LIFT_3D = {
    "l3_m": [9.0, 22.0],
    "payload_kg": [0.0, 227.0],
    "elevation_deg": [0.0, 60.0],
    "omega_rad_s": [[[17.0, 6.5], [14.0, 5.5]], [[16.0, 5.5], [13.0, 4.5]]],
    "zeta": [[[0.037, 0.021], [0.037, 0.021]], [[0.036, 0.020], [0.036, 0.020]]],
}


def test_a_3d_table_loads():
    cal = build(ShaperCalibration, _cal(LIFT_3D), file="c.yaml", path="shaper")
    assert cal.lift.elevation_deg == (0.0, 60.0) and cal.lift.grid("omega_rad_s")[1][1] == (13.0, 4.5)
    assert cal.lift.omega_rows == ((17.0, 6.5), (16.0, 5.5))  # the slice nearest the horizontal
    assert cal.slew.grid("zeta") == (((0.03, 0.02),),)


@pytest.mark.parametrize(
    "change, key, words",
    [
        (
            {"omega_rad_s": [[[17.0, 6.5], [14.0, 5.5]]]},
            "shaper.lift.omega_rad_s",
            "expected 2 blocks (one per payload_kg) of 2 rows (one per elevation_deg) of 2 numbers (one per l3_m), got 1 blocks",
        ),
        ({"zeta": [[[0.037, 0.021]], [[0.036, 0.020], [0.036, 0.020]]]}, "shaper.lift.zeta[0]", "got 1 rows"),
        (
            {"omega_rad_s": [[[17.0, 6.5], [14.0, -5.5]], [[16.0, 5.5], [13.0, 4.5]]]},
            "shaper.lift.omega_rad_s[0][1]",
            "value -5.5 (item 1) out of range: expected > 0",
        ),
        ({"elevation_deg": [60.0, 0.0]}, "shaper.lift.elevation_deg", "not monotonic"),
        ({"elevation_deg": [0.0, 95.0]}, "shaper.lift.elevation_deg", "expected <= 90"),
        (
            {"payload_kg": None},
            "shaper.lift.omega_rad_s[0]",
            "got a list of rows (a table of rows, one per payload, needs payload_kg",
        ),
    ],
)
def test_3d_table_errors_name_the_key_and_the_shape(change, key, words):
    lift = {**LIFT_3D, **change}
    lift = {k: v for k, v in lift.items() if v is not None}
    with pytest.raises(ConfigError) as e:
        build(ShaperCalibration, yaml.safe_load(yaml.safe_dump(_cal(lift))), file="c.yaml", path="shaper")
    text = str(e.value)
    assert "c.yaml" in text and key in text and words in text, text
