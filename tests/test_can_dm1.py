"""The controller's faults as DM1 (several DTCs: one frame each), and the valve nodes' honest
status (measured flow, fault bits) in SensorFrame.valves, on a real python-can virtual bus."""

from __future__ import annotations

import pytest

from awp_console.config import load_machine
from awp_console.control.controller import NEUTRAL_COMMAND, OperatorCommand
from awp_console.link import open_link
from awp_console.link.codec import BOOM_SENSORS, DM1, FMI_ABNORMAL_UPDATE_RATE, FMI_DATA_ERRATIC, SPN, CanCodec
from awp_console.link.vehicle_node import virtual_rig
from awp_console.runtime import MachineLoop
from awp_console.signals import SPN_VALVE, Fault

M = load_machine("awp24")
CODEC = CanCodec()
LIFT = OperatorCommand("open_loop", (0.0, 0.6, 0.0, 0.0), enable=True)
ERRATIC = Fault(SPN["l_ab_m"], FMI_DATA_ERRATIC, "lift laser jumps")
FLOW = Fault(SPN_VALVE["lift"], 7, "lift section flow does not follow the demand")


@pytest.fixture
def rig(request):
    link, node = virtual_rig(M, f"dm1-{request.node.name}")
    monitor = open_link("can", M, channel=f"dm1-{request.node.name}", read_only=True, rx="poll")
    yield link, node, monitor
    monitor.close()
    link.close()
    node.close()


def _dm1_frames(monitor) -> list[dict]:
    frames = []
    monitor.node.raw_listeners.append(
        lambda m: frames.append(CODEC.decode(m)[1]) if m.arbitration_id == CODEC.message(DM1).frame_id else None
    )
    return frames


def _inject(link) -> list:
    """Faults added to what the loop reports every tick (as if the controller had them)."""
    injected: list = []
    report = link.report_faults
    link.report_faults = lambda faults: report(tuple(injected) + tuple(faults))
    return injected


def test_reported_faults_go_out_as_dm1_at_once_and_every_cycle(rig):
    link, node, monitor = rig
    frames = _dm1_frames(monitor)
    injected = _inject(link)
    loop = MachineLoop(M, link)
    loop.run(0.1, LIFT)
    monitor.read_sensors()
    assert monitor.dtcs_seen == ()
    injected[:] = [ERRATIC, FLOW]
    loop.run(0.02)  # reported at the end of one tick, on the bus with the next
    monitor.read_sensors()
    seen = monitor.dtcs_seen
    assert [(d.spn, d.fmi) for d in seen] == [(ERRATIC.spn, ERRATIC.fmi), (FLOW.spn, FLOW.fmi)]
    assert all(d.red_stop and d.occurrences == 1 for d in seen)
    assert [(int(f["DtcIndex"]), int(f["DtcCount"])) for f in frames[-2:]] == [(0, 2), (1, 2)]
    n = len(frames)
    loop.run(2.05, NEUTRAL_COMMAND)  # the set repeats every DM1 cycle (1 s): two more pairs
    monitor.read_sensors()
    assert len(frames) - n == 4 and monitor.dtcs_seen == seen
    injected[:] = []  # cleared: one frame, no DTC, at once
    loop.run(0.02)
    monitor.read_sensors()
    assert monitor.dtcs_seen == () and int(frames[-1]["DtcCount"]) == 0
    injected[:] = [ERRATIC]  # it comes back: occurrence count 2
    loop.run(0.02)
    monitor.read_sensors()
    assert monitor.dtcs_seen[0].occurrences == 2


def test_link_and_controller_dtcs_merge_without_duplicates(rig):
    link, node, monitor = rig
    loop = MachineLoop(M, link)
    loop.run(0.2, LIFT)
    node.muted.add(BOOM_SENSORS)
    loop.run(0.2, LIFT)  # the link's own DTCs: three stale boom readings
    stale = Fault(SPN["l_ab_m"], FMI_ABNORMAL_UPDATE_RATE, "stale sensor l_ab_m")  # the controller says it too
    link.report_faults((stale, FLOW))
    loop.step()
    monitor.read_sensors()
    keys = [(d.spn, d.fmi) for d in monitor.dtcs_seen]
    assert keys == [(SPN["theta1_rad"], 9), (SPN["l_ab_m"], 9), (SPN["tele_stroke_m"], 9), (FLOW.spn, FLOW.fmi)]
    assert link.read_only is False and monitor.stats["tx"] == 0


def test_read_only_link_reports_nothing(rig):
    link, node, monitor = rig
    monitor.report_faults((ERRATIC,))  # ignored: a monitor never transmits
    assert monitor.stats["tx"] == 0


def test_valve_status_carries_measured_flow_with_valid_times(rig):
    """What the valve node measures crosses the bus into SensorFrame.valves on the ECU's clock:
    the spool lags the demand, and the status says so (the plausibility check compares them)."""
    link, node, _ = rig
    loop = MachineLoop(M, link)
    snaps = loop.run(0.5, LIFT)
    f = link.read_sensors()
    h = 3 * CODEC.cycle_s("ValveStatusLift") + M.sensors.valve_status.latency_s
    assert all(0 <= link.time_s - v.t_s <= h + 1e-9 for v in f.valves)
    lift = f.valves[1]
    truth_flow = node.frame.valves[1].flow_m3s
    assert lift.flow_m3s == pytest.approx(truth_flow, abs=1.5e-7)  # one DBC step (1e-7) plus rounding
    assert lift.flow_m3s > 0 and lift.fault == 0
    # the first ticks: demand up, measured flow behind it (the spool's lag is visible)
    early = [s for s in snaps[:8] if s.demands.lift_m3s > 0 and s.frame is not None]
    assert any(s.frame.valves[1].flow_m3s < 0.5 * s.demands.lift_m3s for s in early)
