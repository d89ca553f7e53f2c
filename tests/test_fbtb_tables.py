"""Table 1 with the consistent actuator (12 runs, about 10 s): the scheduled variant against both
fixed tunings per case, the thesis's qualitative findings that hold, and one Table 2 pair."""

import pytest

from awp_console.config import load_machine
from awp_console.experiments.fbtb_tables import CASES, simulate

M = load_machine("fbtb")
# overshoot resolution: the thesis's tables give 0.05 % steps (0.01 deg of the 20 deg move)
OS_RESOLUTION_PCT = 0.05


@pytest.fixture(scope="module")
def table1():
    return {(case, t): simulate(M, a, b, t) for case, (a, b) in CASES.items() for t in ("2m", "4m", "scheduled")}


@pytest.mark.parametrize("case", list(CASES))
def test_scheduled_beats_both_fixed_tunings_on_settling_and_ties_or_beats_on_overshoot(table1, case):
    s, t2, t4 = table1[(case, "scheduled")], table1[(case, "2m")], table1[(case, "4m")]
    assert s.settling_s is not None
    for fixed in (t2, t4):
        assert fixed.settling_s is None or s.settling_s <= fixed.settling_s - 0.3  # beats, by >= 0.3 s
        # beats, or ties within the tables' resolution (the slow 2m tuning's 0.00 %)
        assert s.overshoot_pct <= fixed.overshoot_pct + OS_RESOLUTION_PCT
    assert s.overshoot_pct < t4.overshoot_pct or case == "fixed 4m"  # beats the 4m tuning off 4 m
    assert s.tail_amplitude_deg < 0.02  # and it is at rest, not oscillating inside the band


def test_tuned_fixed_lengths_rise_as_in_the_thesis(table1):
    assert table1[("fixed 4m", "4m")].rise_s == pytest.approx(4.5, abs=0.1)  # thesis 4.5 s
    assert table1[("fixed 2m", "2m")].rise_s == pytest.approx(15.4, abs=0.1)  # thesis 15.4 s


def test_qualitative_findings_that_hold(table1):
    # at 2 m the 2 m tuning overshoots less (the 4 m one is linearly unstable there: it keeps
    # oscillating); at 4 m the 4 m tuning settles sooner
    assert table1[("fixed 2m", "2m")].overshoot_pct < table1[("fixed 2m", "4m")].overshoot_pct
    assert table1[("fixed 4m", "4m")].settling_s < table1[("fixed 4m", "2m")].settling_s
    # varying: the starting length's tuning overshoots less on 2 -> 4 m, settles sooner on 4 -> 2 m
    assert table1[("2m->4m", "2m")].overshoot_pct < table1[("2m->4m", "4m")].overshoot_pct
    assert table1[("4m->2m", "4m")].settling_s < table1[("4m->2m", "2m")].settling_s


def test_faster_translation_raises_torque():
    # Table 2 (2 m tuning): peak and RMS torque rise with the translation speed; the overshoot
    # does not (0.00 % at every time: the 2 m tuning's 15 s move arrives long after the mass
    # has shifted), unlike the thesis's 0.5 -> 2.6 %
    slow = simulate(M, 2.0, 4.0, "2m", 7.0)
    fast = simulate(M, 2.0, 4.0, "2m", 0.5)
    assert fast.peak_torque_Nm > 2.0 * slow.peak_torque_Nm
    assert fast.rms_torque_Nm > 2.0 * slow.rms_torque_Nm
    assert fast.overshoot_pct < 0.01 and slow.overshoot_pct < 0.01
