"""Shaping experiment, reduced: one length, the shapers that carry the paper's claims."""

import math
import threading

import pytest

from awp_console.cli import main
from awp_console.config import load_machine
from awp_console.experiments.pool import start_method
from awp_console.experiments.shaping import Move, add_reductions, case_dict, default_elevation, run_all


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


@pytest.fixture(scope="module")
def cases(machine):
    moves = [
        Move("lift", 15.0, default_elevation("lift"), 2.0, 227.0, sh, after_s=3.0, max_settle_s=3.0)
        for sh in ("none", "fixed_zv", "tvzv", "zvd")
    ]
    moves.append(
        Move("slew", 12.0, default_elevation("slew"), 2.0, 227.0, "tvzv", extend=True, after_s=3.0, max_settle_s=3.0)
    )
    moves.append(
        Move("slew", 12.0, default_elevation("slew"), 2.0, 227.0, "none", extend=True, after_s=3.0, max_settle_s=3.0)
    )
    res = run_all(machine, moves, 3.0)
    out = [case_dict(mv, m, rec) for mv, (rec, m) in zip(moves, res)]
    add_reductions(out)
    return {(c["axis"], c["shaper"]): c for c in out}


def test_tvzv_cuts_residual_by_80pct(cases):
    assert cases[("lift", "tvzv")]["rms_cut_pct"] >= 80.0
    settle = cases[("lift", "tvzv")]["settle_s"]
    assert settle is not None and settle < 3.0
    assert cases[("lift", "none")]["settle_s"] is None  # unshaped still rings 3 s after the stop


def test_stop_delays_half_period_and_zvd_twice(machine, cases):
    f = machine.controller.fixed_zv
    half = math.pi / (f.omega_rad_s * math.sqrt(1 - f.zeta**2))
    tick = 1.0 / machine.controller.rate_hz
    assert cases[("lift", "fixed_zv")]["shaper_delay_s"] == pytest.approx(half, abs=tick)
    assert cases[("lift", "zvd")]["shaper_delay_s"] == pytest.approx(2 * half, abs=tick)
    assert cases[("lift", "none")]["shaper_delay_s"] == pytest.approx(0.0, abs=tick)
    ramp = machine.controller.safety.stop_ramp_s
    assert cases[("lift", "none")]["stop_delay_s"] == pytest.approx(ramp, abs=tick)


def test_slew_while_extending_follows_l3_without_a_glitch(cases):
    c = cases[("slew", "tvzv")]
    assert c["l3_at_stop_m"] > 12.3  # the boom really extended during the move
    assert c["max_du_s_jump"] <= 1.05  # never a step larger than the operator's ramp
    assert c["delay_jump_s"] < 1e-3
    assert c["rms_cut_pct"] >= 80.0


def test_bad_length_is_one_line_error(capsys):
    assert main(["experiment", "shaping", "--l3", "30", "--no-report"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--l3 30" in err[0] and "telescope" in err[0]


def test_payload_scheduled_tvzv_beats_fixed_zv_empty_and_rated(machine):
    """Reduced: lift at 15 m, an empty and a rated basket; the 2-D table follows the load cell."""
    from awp_console.experiments.shaping import check_targets

    moves = [
        Move("lift", 15.0, default_elevation("lift"), 2.0, kg, sh, after_s=3.0, max_settle_s=0.0)
        for kg in (0.0, 227.0)
        for sh in ("none", "fixed_zv", "tvzv")
    ]
    res = run_all(machine, moves, 3.0)
    out = [case_dict(mv, m, rec) for mv, (rec, m) in zip(moves, res)]
    add_reductions(out)
    s = check_targets(out, machine)
    assert s["tvzv_cuts_80pct_everywhere"] and s["tvzv_min_rms_cut_pct"] >= 90.0
    assert set(s["tvzv_min_rms_cut_pct_by_payload"]) == {"0", "227"}
    assert s["tvzv_beats_fixed_zv_everywhere"] and s["tvzv_loses_to_fixed_zv"] == []


def test_moves_in_worker_processes_equal_the_serial_ones(machine):
    """Independent cases in separate processes: the same numbers, bit for bit, in the same order."""
    from dataclasses import astuple

    import numpy as np

    moves = [
        Move("lift", 12.0, math.radians(40.0), 1.0, 0.0, "tvzv", after_s=2.0, max_settle_s=0.0),
        Move("slew", 18.0, math.radians(60.0), 1.0, 227.0, "none", after_s=2.0, max_settle_s=0.0),
        Move("slew", 10.0, 0.0, 1.0, 100.0, "zvd", extend=True, after_s=2.5, max_settle_s=0.0),
    ]
    import gc

    from awp_console import collector

    held = collector.holders()
    serial = run_all(machine, moves, 1.0, jobs=1)
    pooled = run_all(machine, moves, 1.0, jobs=2)
    # the heap was frozen while the cases ran (pool._heap_held), and given back after
    assert collector.holders() == held and (held > 0 or gc.get_freeze_count() == 0)
    # another thread running (a console, a test session's servers): spawned workers, which do not
    # inherit a lock that thread may hold; the same numbers again
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        assert start_method() == "spawn"
        spawned = run_all(machine, moves[:2], 1.0, jobs=2)
    finally:
        stop.set()
        other.join()
    for (ra, ma), (rb, mb) in list(zip(serial, pooled)) + list(zip(serial, spawned)):
        assert np.array_equal(np.array(astuple(ma), dtype=float), np.array(astuple(mb), dtype=float), equal_nan=True)
        assert np.array_equal(ra.tip, rb.tip) and np.array_equal(ra.accel, rb.accel)


@pytest.mark.parametrize(
    "axis",
    [
        "lift",
        "slew",
    ],
)
def test_tvzv_holds_at_60_deg_elevation_with_a_zv_delay(machine, axis):
    """Reduced: 15 m, rated load, the boom at 60 deg where the mode is 15-25 % off its
    horizontal value: the elevation-scheduled ZV still cuts >= 90 %, with half a damped period."""
    from awp_console.experiments.shaping import start_elevation

    el = start_elevation(machine, axis, 60.0, 2.0)
    moves = [
        Move(axis, 15.0, el, 2.0, 227.0, sh, after_s=3.0, max_settle_s=0.0, elevation_deg=60.0)
        for sh in ("none", "tvzv")
    ]
    res = run_all(machine, moves, 3.0)
    out = [case_dict(mv, m, rec) for mv, (rec, m) in zip(moves, res)]
    add_reductions(out)
    tv = out[1]
    assert tv["elevation_deg"] == 60.0 and tv["rms_cut_pct"] >= 90.0
    half = math.pi / (tv["omega_true_rad_s"] * math.sqrt(1 - tv["zeta_true"] ** 2))
    assert tv["shaper_delay_s"] == pytest.approx(half, rel=0.03, abs=0.011)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--elevation-deg", "80"], "--elevation-deg 80 outside the boom's elevation range -14 .. 76 deg"),
        (["--elevation-deg", "75"], "--elevation-deg 75: a 3 s lift move sweeps"),
        (["--axis", "slew", "--elevation-deg", "-30"], "--elevation-deg -30 outside"),
        (["--jobs", "0"], "--jobs 0 must be >= 1"),
    ],
)
def test_bad_elevation_is_one_line_error(capsys, argv, words):
    assert main(["experiment", "shaping", "--no-report"] + argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err


def test_elevation_set_gives_one_case_each_and_the_cut_table(machine):
    import argparse

    from awp_console.experiments.shaping import add_arguments, check_targets, plan

    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(
        ["--axis", "both", "--elevation-deg", "0", "35", "70", "--payload-kg", "0", "227", "--extend", "--no-report"]
    )
    moves = plan(args, machine)
    assert len(moves) == 2 * 3 * 2 * 2 * 3 * 5
    assert {mv.elevation_deg for mv in moves} == {0.0, 35.0, 70.0}
    lift = [mv for mv in moves if mv.axis == "lift" and mv.elevation_deg == 35.0]
    assert all(math.degrees(mv.elevation_rad) < 34.0 for mv in lift)  # centred on 35: starts below
    fake = [
        {
            "axis": a,
            "l3_m": 15.0,
            "elevation_deg": e,
            "payload_kg": 0.0,
            "extend": False,
            "shaper": sh,
            "residual_rms_mps2": r,
            "shaper_delay_s": 0.3,
        }
        for a in ("lift", "slew")
        for e in (0.0, 70.0)
        for sh, r in (("none", 1.0), ("tvzv", 0.05 if e else 0.02))
    ]
    add_reductions(fake)
    s = check_targets(fake, machine)
    assert s["tvzv_rms_cut_pct_by_plane"]["lift"] == {"min": 95.0, "median": 96.5, "n": 2}
    assert s["tvzv_rms_cut_pct_by_elevation"]["70"]["min"] == pytest.approx(95.0)
    assert s["tvzv_cuts_90pct_everywhere"] and "70 deg" in s["tvzv_worst_case"]


@pytest.mark.parametrize("axis", ["lift", "slew"])
def test_truth_probe_reads_the_twins_truth_bit_for_bit(machine, axis):
    """The record's truth fields (TruthProbe, read from the state vector) equal the plant's own
    Truth every tick: a move with the telescope out, the stop, the ring-out (flows through zero)."""
    from awp_console.control.controller import OperatorCommand
    from awp_console.experiments.shaping import AXIS_INDEX, TruthProbe, start_joints, twin_loop

    ax = AXIS_INDEX[axis]
    loop = twin_loop(machine, start_joints(machine, 12.0, default_elevation(axis)), 227.0)
    loop.controller.set_shaper("tvzv")
    probe = TruthProbe(loop.link.plant, ax)
    got, want = [], []

    def both(s):
        tr = s.truth
        got.append(probe.read())
        want.append(
            (
                tr.joints.l3,
                tr.deflection_lift_m,
                tr.deflection_slew_m,
                tr.omega_lift,
                tr.omega_slew,
                tr.zeta_lift,
                tr.zeta_slew,
                tr.tip,
                tr.valve_flows_m3s[ax],
            )
        )

    loop.add_listener(both)
    sticks = [0.0, 0.0, 1.0, 0.0]
    sticks[ax] = 1.0
    loop.run(1.5, OperatorCommand(mode="open_loop", sticks=tuple(sticks), enable=True))
    loop.run(1.5, OperatorCommand(mode="open_loop", enable=True))
    assert len(got) == 300 and any(g[-1] != 0.0 for g in got) and got[-1][-1] == 0.0
    assert got == want  # exact: the same floats
