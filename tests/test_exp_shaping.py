"""Shaping experiment, reduced: one length, the shapers that carry the paper's claims."""

import math

import pytest

from awp_console.cli import main
from awp_console.config import load_machine
from awp_console.experiments.shaping import Move, add_reductions, case_dict, default_elevation, run_all


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


@pytest.fixture(scope="module")
def cases(machine):
    moves = [Move("lift", 15.0, default_elevation("lift"), 2.0, 227.0, sh, after_s=3.0, max_settle_s=3.0)
             for sh in ("none", "fixed_zv", "tvzv", "zvd")]
    moves.append(Move("slew", 12.0, default_elevation("slew"), 2.0, 227.0, "tvzv", extend=True,
                      after_s=3.0, max_settle_s=3.0))
    moves.append(Move("slew", 12.0, default_elevation("slew"), 2.0, 227.0, "none", extend=True,
                      after_s=3.0, max_settle_s=3.0))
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
    half = math.pi / (f.omega_rad_s * math.sqrt(1 - f.zeta ** 2))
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

    moves = [Move("lift", 15.0, default_elevation("lift"), 2.0, kg, sh, after_s=3.0, max_settle_s=0.0)
             for kg in (0.0, 227.0) for sh in ("none", "fixed_zv", "tvzv")]
    res = run_all(machine, moves, 3.0)
    out = [case_dict(mv, m, rec) for mv, (rec, m) in zip(moves, res)]
    add_reductions(out)
    s = check_targets(out, machine)
    assert s["tvzv_cuts_80pct_everywhere"] and s["tvzv_min_rms_cut_pct"] >= 90.0
    assert set(s["tvzv_min_rms_cut_pct_by_payload"]) == {"0", "227"}
    assert s["tvzv_beats_fixed_zv_everywhere"] and s["tvzv_loses_to_fixed_zv"] == []
