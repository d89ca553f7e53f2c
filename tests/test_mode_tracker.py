"""The live mode tracker on the twin: stop detection, identification beside the shaper table,
the recalibrate notice when the mode drifts, and the calibrate routine through the MachineLoop
(twin link and CAN link)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from awp_console.config import load_machine
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.control.kinematics import Joints
from awp_console.control.mode_tracker import CalibrationScript, ModeTracker, TrackerSettings
from awp_console.errors import InputError
from awp_console.link.twin import TwinLink
from awp_console.link.vehicle_node import virtual_rig
from awp_console.runtime import MachineLoop

M = load_machine("awp24")
POSE = Joints(0.0, math.radians(10.0 - 90.0), 15.7, 0.0)  # half extension, 10 deg up
HOLD = OperatorCommand(sticks=(0.0, 0.0, 0.0, 0.0), enable=True)


def tracked_loop(machine, link, shaper="none"):
    loop = MachineLoop(machine, link, Controller(machine, shaper=shaper))
    tracker = ModeTracker.for_machine(machine)
    loop.add_listener(tracker.feed_snapshot)
    return loop, tracker


def stop_move(loop, sticks, move_s=1.0, after_s=5.0):
    loop.run(move_s, OperatorCommand(sticks=sticks, enable=True))
    loop.run(after_s, HOLD)


def test_tracker_identifies_the_lift_mode_after_a_stop_within_3pct_of_the_table():
    link = TwinLink(M, initial=POSE, payload_kg=227.0)
    loop, tracker = tracked_loop(M, link)
    loop.run(1.0, HOLD)  # the load cell's filter settles on the basket load
    stop_move(loop, (0.0, 1.0, 0.0, 0.0))
    assert tracker.pending == 1
    (est,) = tracker.process()
    assert est.plane == "lift"
    assert abs(est.omega_id_rad_s / est.omega_table_rad_s - 1.0) < 0.03, est.describe()
    # the table really is what the shaper uses at this pose: tvzv's own design value
    shaper = loop.controller.shapers["lift"]
    shaper.set_kind("tvzv")
    shaper.step(0.0, est.l3_m, est.payload_kg, math.radians(est.elevation_deg - 90.0))
    assert shaper.omega_n == pytest.approx(est.omega_table_rad_s, rel=1e-3)
    truth = link.truth()
    assert est.omega_id_rad_s == pytest.approx(truth.omega_lift, rel=0.01)  # the identification itself
    assert abs(est.zeta_id / est.zeta_table - 1.0) < 0.2
    assert tracker.notice() == ""
    assert "lift: omega" in tracker.describe()


def test_payload_changed_behind_the_table_raises_recalibrate():
    # the controller trusts its configured 227 kg (no load cell in the schedule); the basket
    # is emptied in the twin: the real mode rises well beyond 5 % of the table's value
    m = dataclasses.replace(M, controller=dataclasses.replace(M.controller, payload_from_load_cell=False))
    link = TwinLink(m, initial=POSE, payload_kg=227.0)
    loop, tracker = tracked_loop(m, link)
    loop.run(0.5, HOLD)
    stop_move(loop, (0.0, 1.0, 0.0, 0.0))
    (before,) = tracker.process()
    assert not before.recalibrate and tracker.notice() == ""
    link.set_payload(0.0)
    stop_move(loop, (0.0, -1.0, 0.0, 0.0))
    (after,) = tracker.process()
    assert after.payload_kg == pytest.approx(227.0)  # what the controller believes
    assert after.drift > 0.05, after.describe()
    assert after.omega_id_rad_s == pytest.approx(link.truth().omega_lift, rel=0.01)
    notice = tracker.notice()
    assert notice.startswith("recalibrate: lift mode") and f"{100 * after.drift:+.1f} %" in notice


def test_a_record_cut_short_by_a_new_move_is_not_fitted():
    link = TwinLink(M, initial=POSE, payload_kg=227.0)
    loop, tracker = tracked_loop(M, link)
    stop_move(loop, (0.0, 1.0, 0.0, 0.0), after_s=1.0)  # moved again 1 s after the stop
    stop_move(loop, (0.0, 1.0, 0.0, 0.0), after_s=5.0)
    assert any("cut short" in s for s in tracker.skipped)
    ests = tracker.process()
    assert len(ests) == 1  # only the second stop


def test_a_well_shaped_stop_is_too_small_to_identify_and_says_so():
    link = TwinLink(M, initial=POSE, payload_kg=227.0)
    loop, tracker = tracked_loop(M, link, shaper="tvzv")
    loop.run(1.0, HOLD)
    stop_move(loop, (0.0, 1.0, 0.0, 0.0), after_s=6.0)  # the shaper delays the stop
    assert tracker.process() == []
    assert "too small to identify" in tracker.skipped[-1]
    assert tracker.notice() == ""  # no drift claimed from noise


def run_calibration(loop, tracker, script):
    t0 = loop.link.time_s
    loop.set_source(lambda: OperatorCommand(sticks=script.sticks(loop.link.time_s), enable=True))
    while not script.done(loop.link.time_s):
        assert loop.link.time_s - t0 < script.duration_s + 1.0
        loop.run(0.5)
    loop.set_source(None)
    return {e.plane: e for e in tracker.process()}


def test_calibrate_routine_through_the_machine_loop_on_the_twin():
    link = TwinLink(M, initial=POSE, payload_kg=113.5)
    loop, tracker = tracked_loop(M, link)
    loop.run(1.0, HOLD)
    got = run_calibration(loop, tracker, CalibrationScript())
    assert set(got) == {"lift", "slew"}
    tr = link.truth()
    assert got["lift"].omega_id_rad_s == pytest.approx(tr.omega_lift, rel=0.01)
    assert got["slew"].omega_id_rad_s == pytest.approx(tr.omega_slew, rel=0.01)
    for e in got.values():
        assert abs(e.drift) < 0.03, e.describe()


def test_calibrate_routine_over_can():
    link, node = virtual_rig(M, "t-mode-tracker", initial=POSE, payload_kg=227.0)
    try:
        loop, tracker = tracked_loop(M, link)
        loop.run(1.0, HOLD)
        got = run_calibration(loop, tracker, CalibrationScript(planes=("slew",)))
        assert set(got) == {"slew"}
        assert got["slew"].omega_id_rad_s == pytest.approx(node.truth().omega_slew, rel=0.01)
        assert abs(got["slew"].drift) < 0.03
        assert loop.loop_faults == []
    finally:
        link.close()
        node.close()


@pytest.mark.parametrize(
    "kw, text",
    [({"record_s": -1.0}, "record_s -1"), ({"min_record_s": 5.0}, "must not exceed"), ({"drift_limit": 0.0}, "> 0")],
)
def test_bad_settings_name_what_is_wrong(kw, text):
    with pytest.raises(InputError, match=text):
        TrackerSettings(**kw)


def test_bad_calibration_plane_is_refused():
    with pytest.raises(InputError, match="planes"):
        CalibrationScript(planes=("tele",))
