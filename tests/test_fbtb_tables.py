"""Tables 1-2 with both actuator models (about 30 s: 12 Table 1 runs per model plus Table 2 runs).

thesis-code (the code as run, which produced the thesis's tables): the ac82a62 numbers, and the
qualitative findings that hold with it (5 of 6; the fixed-2 m settling one fails). consistent
(the thesis's equations, eq. 7's P_act the measured load pressure): the scheduled variant settles
soonest (it is the 4m tuning at 4 m), and the findings that hold with it.
"""

import json

import pytest

from awp_console.cli import main
from awp_console.config import load_machine
from awp_console.experiments.fbtb_tables import CASES, simulate

M = load_machine("fbtb")
MC = M.with_model("consistent")
MT = M.with_model("thesis_code")
# overshoot resolution: the thesis's tables give 0.05 % steps (0.01 deg of the 20 deg move)
OS_RESOLUTION_PCT = 0.05
TUN = ("2m", "4m", "scheduled")


def _table1(machine):
    return {(case, t): simulate(machine, a, b, t) for case, (a, b) in CASES.items() for t in TUN}


@pytest.fixture(scope="module")
def consistent():
    return _table1(MC)


@pytest.fixture(scope="module")
def code():
    return _table1(MT)


def test_the_machine_file_fits_each_model_and_shares_the_thesis_gains():
    c = M.controller
    t, k = c.fit("thesis_code"), c.fit("consistent")
    assert (t.notch_rule, t.schedule_on) == ("servo_held", "nominal")
    assert (k.notch_rule, k.schedule_on) == ("closed_loop", "inertia_equivalent")
    assert t.tunings["4m"].notch_hz == (0.195, 2.94) and t.tunings["4m"].pole_ratio == 0.85
    assert t.tunings["2m"].notch_hz == (0.654, 9.35) and t.tunings["2m"].pole_ratio == 0.075
    assert k.tunings["4m"].pole_ratio == 0.86 and k.tunings["2m"].pole_ratio == 0.0775
    # eq. 7's pressure: the code's rigid estimate in its own model, the measured load pressure
    # (gain Dm / 42.58 N m/V, the code actuator's torque per volt) in the consistent one
    assert (t.pressure_signal, t.pressure_gain_V_Pa) == ("rigid_estimate", 0.0)
    assert (k.pressure_signal, k.pressure_gain_V_Pa) == ("measured", 2.095e-5)
    assert (c.tunings["4m"].Kp_V_rad, c.tunings["2m"].Kp_V_rad) == (268.0, 780.0)  # one gain set each
    assert MT.model == "thesis_code" and MC.model == "consistent" and M.model == "consistent"


# --- thesis-code: the thesis's model --------------------------------------------------------


def test_code_model_reproduces_the_ac82a62_table1(code):
    # (case, tuning) -> (overshoot %, rise s, settling s): the values before the consistent model
    # became the default (commit ac82a62), thesis beside them in the comments
    ref = {
        ("fixed 4m", "2m"): (5.05, 15.73, None),  # thesis 8.8 / 12.9 / > 30
        ("fixed 4m", "4m"): (1.91, 4.51, 4.51),  # 2.95 / 4.5 / 4.5
        ("fixed 2m", "2m"): (0.15, 15.71, 15.71),  # 0.45 / 15.4 / 15.9
        ("fixed 2m", "4m"): (11.16, 3.16, 14.72),  # 27.6 / 4.6 / 25.6
        ("2m->4m", "2m"): (3.12, 15.94, 15.94),  # 0.5 / 15.4 / 15.4
        ("2m->4m", "4m"): (29.05, 3.34, 29.72),  # 30.7 / 4.8 / > 30
        ("4m->2m", "2m"): (2.31, 15.14, 17.68),  # 7.7 / 15.4 / > 30
        ("4m->2m", "4m"): (0.65, 4.74, 4.74),  # 2.85 / 4.5 / 4.5
        ("fixed 4m", "scheduled"): (1.92, 4.5, 4.5),
        ("fixed 2m", "scheduled"): (0.29, 4.69, 4.69),
        ("2m->4m", "scheduled"): (0.7, 4.55, 4.55),
        ("4m->2m", "scheduled"): (2.52, 4.82, 4.82),
    }
    for key, (os_, rise, settle) in ref.items():
        r = code[key]
        assert r.overshoot_pct == pytest.approx(os_, abs=0.01), key
        assert r.rise_s == pytest.approx(rise, abs=0.01), key
        assert (r.settling_s is None) if settle is None else r.settling_s == pytest.approx(settle, abs=0.01), key


def test_code_model_qualitative_findings_that_hold(code):
    # 1-2: at 4 m the 4 m tuning overshoots less and settles sooner (1.91 % / 4.51 s vs 5.05 % / > 30)
    assert code[("fixed 4m", "4m")].overshoot_pct < code[("fixed 4m", "2m")].overshoot_pct
    assert code[("fixed 4m", "2m")].settling_s is None and code[("fixed 4m", "4m")].settling_s < 5.0
    # 3: at 2 m the 2 m tuning overshoots less (0.15 % vs 11.16 %)
    assert code[("fixed 2m", "2m")].overshoot_pct < code[("fixed 2m", "4m")].overshoot_pct
    # 4 FAILS: at 2 m the 2 m tuning settles later (15.71 s, its slow filter, vs 14.72 s; thesis
    # 15.9 vs 25.6 s)
    assert code[("fixed 2m", "2m")].settling_s > code[("fixed 2m", "4m")].settling_s
    # 5: on a varying beam the starting length's tuning overshoots less and settles sooner
    # (2 -> 4 m: 3.12 % / 15.94 s vs 29.05 % / 29.72 s; 4 -> 2 m: 0.65 % / 4.74 s vs 2.31 % / 17.68 s)
    for case, start in (("2m->4m", "2m"), ("4m->2m", "4m")):
        other = "4m" if start == "2m" else "2m"
        assert code[(case, start)].overshoot_pct < code[(case, other)].overshoot_pct
        assert code[(case, start)].settling_s < code[(case, other)].settling_s


def test_code_model_faster_translation_raises_overshoot_and_peak_torque(code):
    # 6: Table 2 (2 m tuning): 7 s 3.12 %, 5 s 2.07 %, 1 s 4.72 %, 0.5 s 4.87 %, 0.1 s 5.03 %
    # (thesis 0.5, 0.75, 2.6, 2.6, 2.6): the fast translations overshoot more than the slow ones
    # (not monotonic between 7 and 5 s); the peak torque is at the 1000 N m limit from 7 s on,
    # the RMS torque rises
    slow = [code[("2m->4m", "2m")], simulate(MT, 2.0, 4.0, "2m", 5.0)]
    fast = [simulate(MT, 2.0, 4.0, "2m", T) for T in (1.0, 0.5, 0.1)]
    assert min(f.overshoot_pct for f in fast) > max(s.overshoot_pct for s in slow)
    assert fast[0].overshoot_pct < fast[1].overshoot_pct < fast[2].overshoot_pct
    assert all(f.peak_torque_Nm >= s.peak_torque_Nm for f in fast for s in slow)
    assert min(f.rms_torque_Nm for f in fast) > max(s.rms_torque_Nm for s in slow)


def test_code_model_scheduled_variant_wins_three_cases_and_loses_4_to_2(code):
    # as at ac82a62: it settles sooner than both fixed tunings at 2 m (4.69 s vs 15.71 / 14.72 s)
    # and on 2 -> 4 m (4.55 s vs 15.94 / 29.72 s, 0.70 % vs 3.12 / 29.05 %), ties the 4m tuning
    # at 4 m (4.50 vs 4.51 s, 1.92 vs 1.91 %), and loses on 4 -> 2 m (2.52 % / 4.82 s vs the 4m
    # tuning's 0.65 % / 4.74 s: the code's pushing friction drives end oscillations); at 2 m it
    # overshoots 0.29 % against the slow 2m tuning's 0.15 %
    for case in ("fixed 2m", "2m->4m"):
        s = code[(case, "scheduled")]
        for t in ("2m", "4m"):
            assert s.settling_s < code[(case, t)].settling_s - 1.0
    s = code[("2m->4m", "scheduled")]
    assert s.overshoot_pct < min(code[("2m->4m", t)].overshoot_pct for t in ("2m", "4m"))
    assert code[("fixed 2m", "scheduled")].overshoot_pct < code[("fixed 2m", "4m")].overshoot_pct
    assert code[("fixed 2m", "scheduled")].overshoot_pct > code[("fixed 2m", "2m")].overshoot_pct
    assert code[("fixed 4m", "scheduled")].settling_s <= code[("fixed 4m", "4m")].settling_s
    assert code[("fixed 4m", "scheduled")].overshoot_pct <= code[("fixed 4m", "4m")].overshoot_pct + OS_RESOLUTION_PCT
    s, t4 = code[("4m->2m", "scheduled")], code[("4m->2m", "4m")]
    assert s.settling_s > t4.settling_s and s.overshoot_pct > t4.overshoot_pct


# --- consistent: the thesis's equations -----------------------------------------------------


@pytest.mark.parametrize("case", list(CASES))
def test_scheduled_settles_soonest_and_overshoots_below_1_5_percent(consistent, case):
    # at 4 m the scheduled variant is the 4m tuning (same gains, notches and pole: 1.40 % / 4.50 s);
    # elsewhere it settles >= 0.2 s sooner than both fixed tunings (2 m: 3.15 s vs 15.38 / 5.07;
    # 2 -> 4 m: 3.29 vs 15.37 / 20.86; 4 -> 2 m: 4.51 vs 15.34 / 4.72); it overshoots < 1.5 %
    # everywhere (0.02 / 0.63 / 0.34 % there; the slow 2m tuning's 0.00 %, the 4m tuning's 13.21 %
    # on 2 -> 4 m)
    table1 = consistent
    s, t2, t4 = table1[(case, "scheduled")], table1[(case, "2m")], table1[(case, "4m")]
    assert s.settling_s is not None
    if case == "fixed 4m":
        assert s.settling_s == pytest.approx(t4.settling_s, abs=0.01)
        assert s.overshoot_pct == pytest.approx(t4.overshoot_pct, abs=OS_RESOLUTION_PCT)
    else:
        for fixed in (t2, t4):
            assert fixed.settling_s is None or s.settling_s <= fixed.settling_s - 0.2
    assert s.overshoot_pct < 1.5
    assert s.tail_amplitude_deg < 0.02  # and it is at rest, not oscillating inside the band


def test_tuned_fixed_lengths_rise_as_in_the_thesis(consistent, code):
    for table in (consistent, code):  # both models' pole ratios were fitted to these
        assert table[("fixed 4m", "4m")].rise_s == pytest.approx(4.5, abs=0.1)  # thesis 4.5 s
    assert consistent[("fixed 2m", "2m")].rise_s == pytest.approx(15.4, abs=0.1)  # thesis 15.4 s
    assert code[("fixed 2m", "2m")].rise_s == pytest.approx(15.4, abs=0.4)  # 15.71 s


def test_consistent_model_qualitative_findings_that_hold(consistent):
    table1 = consistent
    # at 2 m the 2 m tuning overshoots less (0.00 vs 1.27 %); at 4 m the 4 m tuning settles
    # sooner (4.50 vs 14.91 s)
    assert table1[("fixed 2m", "2m")].overshoot_pct < table1[("fixed 2m", "4m")].overshoot_pct
    assert table1[("fixed 4m", "4m")].settling_s < table1[("fixed 4m", "2m")].settling_s
    # varying: the starting length's tuning overshoots less on 2 -> 4 m (0.00 vs 13.21 %), settles
    # sooner on 4 -> 2 m (4.72 vs 15.34 s)
    assert table1[("2m->4m", "2m")].overshoot_pct < table1[("2m->4m", "4m")].overshoot_pct
    assert table1[("4m->2m", "4m")].settling_s < table1[("4m->2m", "2m")].settling_s
    # and the ones that fail: the slow 2m tuning overshoots less at 4 m (0.12 vs 1.40 %), and it
    # settles later at 2 m (15.38 vs 5.07 s)
    assert table1[("fixed 4m", "2m")].overshoot_pct <= table1[("fixed 4m", "4m")].overshoot_pct
    assert table1[("fixed 2m", "2m")].settling_s > table1[("fixed 2m", "4m")].settling_s


def test_consistent_model_faster_translation_raises_torque(consistent):
    # Table 2 (2 m tuning): peak and RMS torque rise with the translation speed, and so does the
    # overshoot, a little (0.00 % in 7 s, 0.12 % in 0.5 s; the thesis's 0.5 -> 2.6 %): the 2 m
    # tuning's 15 s move arrives long after the mass has shifted
    slow = consistent[("2m->4m", "2m")]
    fast = simulate(MC, 2.0, 4.0, "2m", 0.5)
    assert fast.peak_torque_Nm > 2.0 * slow.peak_torque_Nm
    assert fast.rms_torque_Nm > 2.0 * slow.rms_torque_Nm
    assert slow.overshoot_pct < 0.01 and fast.overshoot_pct > slow.overshoot_pct + OS_RESOLUTION_PCT


def test_table_json_keeps_the_issue_keys_and_names_the_model(capsys, tmp_path):
    short = tmp_path / "fbtb_short.yaml"  # 0.5 s runs: the command line, not the figures
    short.write_text(open(M.source).read().replace("duration_s: 30.0", "duration_s: 0.5"))
    keys = {
        "case",
        "tuning",
        "overshoot_pct",
        "rise_s",
        "settling_s",
        "thesis_overshoot_pct",
        "thesis_rise_s",
        "thesis_settling_s",
    }
    base = ["experiment", "fbtb-table1", "--machine", str(short), "--json"]
    assert main(base) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "thesis-code"  # the default
    assert len(out["rows"]) == 12 and all(set(r) >= keys and "model" not in r for r in out["rows"])
    assert {r["tuning"] for r in out["rows"]} == set(TUN)  # the scheduled rows too
    assert main(base + ["--tuning", "scheduled", "--model", "both"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "both"
    assert [r["model"] for r in out["rows"]] == ["thesis-code"] * 4 + ["consistent"] * 4
    assert all(keys <= set(r) and r["tuning"] == "scheduled" for r in out["rows"])
    assert main(["experiment", "fbtb-table2", "--machine", str(short), "--model", "consistent"]) == 0
    assert capsys.readouterr().out.startswith("actuator model: consistent: the thesis's equations")
    assert main(["experiment", "fbtb-table1", "--machine", str(short), "--tuning", "4m"]) == 0
    assert capsys.readouterr().out.startswith("actuator model: thesis-code: the thesis's C code as run")
