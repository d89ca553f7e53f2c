"""CAN link on a virtual bus: DBC, codec, closed loop against the twin link, every fault injected."""

from __future__ import annotations

import math
import threading
import time

import can
import pytest

from awp_console.config import load_machine
from awp_console.control.controller import OperatorCommand
from awp_console.link import open_link
from awp_console.link.can_bus import bus_config
from awp_console.link.codec import (
    ALIVE,
    BOOM_SENSORS,
    DM1,
    FMI_ABNORMAL_UPDATE_RATE,
    SPN,
    VALVE_COMMAND,
    VALVE_FAULT_STALE,
    CanCodec,
    FrameError,
)
from awp_console.link.e2e import data_id, frame_crc
from awp_console.link.vehicle_node import virtual_rig
from awp_console.runtime import MachineLoop
from awp_console.signals import AXES, ValveDemands

M = load_machine("awp24")
CODEC = CanCodec()
MOVE = OperatorCommand("open_loop", (0.5, 0.6, 0.5, 0.5), enable=True)


@pytest.fixture
def rig(request):
    link, node = virtual_rig(M, f"t-{request.node.name}")
    yield link, node
    link.close()
    node.close()


def sealed(frame_id: int, data: bytes) -> can.Message:
    """A frame under ``frame_id`` with ``data`` and a correct E2E CRC (as a node that knows it)."""
    d = bytearray(data)
    d[7] = frame_crc(data_id(frame_id), d)
    return can.Message(arbitration_id=frame_id, data=d, is_extended_id=True)


def rogue(channel: str) -> can.BusABC:
    """A second node on the channel that sends whatever a test wants."""
    return can.Bus(**bus_config("virtual", channel, None, {}))


def with_lab_raw(msg: can.Message, raw: int) -> can.Message:
    """``msg`` (BoomSensors) with l_AB's 16-bit field (bits 17..32) set to ``raw``, CRC made right."""
    v = int.from_bytes(msg.data[:5], "little") & ~(0xFFFF << 17) | (raw << 17)
    return sealed(msg.arbitration_id, v.to_bytes(5, "little") + bytes(msg.data[5:]))


# -- DBC and codec ------------------------------------------------------------------------------
def test_every_cyclic_message_has_cycle_time_and_alive_counter():
    for m in CODEC.db.messages:
        assert m.cycle_time and m.cycle_time > 0, m.name
        assert ALIVE in [s.name for s in m.signals], m.name
        assert m.is_extended_frame, m.name
    # J1939: valve command Proprietary A priority 3; sensors Proprietary B priority 6; BJM1, DM1
    fid = CODEC.message(VALVE_COMMAND).frame_id
    assert fid >> 26 == 3 and (fid >> 16) & 0xFF == 0xEF
    for name in ("BoomSensors", "BasketSensors", "TipAccel", "ValveStatusLift"):
        fid = CODEC.message(name).frame_id
        assert fid >> 26 == 6 and (fid >> 16) & 0xFF == 0xFF, name
    # our basket joystick is not BJM1 (PGN 64982): four axes and E2E, proprietary B PGN 0xFF40
    assert (CODEC.message("BasketJoystick").frame_id >> 8) & 0x3FFFF == 0xFF40
    assert (CODEC.message(DM1).frame_id >> 8) & 0x3FFFF == 65226
    assert CODEC.cycle_s("TipAccel") <= 1 / 100  # at least 100 Hz


def test_dbc_resolution_matches_sensor_quantization():
    s = M.sensors
    res = {sig.name: sig.scale for sig in CODEC.message(BOOM_SENSORS).signals}
    assert res["Theta1"] == s.slew_encoder.quantization
    assert res["LiftCylinderLength"] == s.lift_laser.quantization
    assert res["TeleStroke"] == s.tele_laser.quantization
    assert CODEC.message("BasketSensors").get_signal_by_name("Theta5").scale == s.yaw_encoder.quantization
    assert CODEC.message("TipAccel").get_signal_by_name("AccelX").scale == s.tip_accelerometer.quantization
    for axis in AXES:  # the DBC covers every valve's rated flow
        lo, hi = [
            (sg.minimum, sg.maximum) for sg in CODEC.message(VALVE_COMMAND).signals if sg.name.lower().startswith(axis)
        ][0]
        assert hi >= getattr(M.hardware.valves, axis).max_flow_m3s and lo <= -hi + 1e-12


def test_quantized_readings_cross_the_codec_unchanged():
    q = M.sensors
    for k in (-12345, -1, 0, 7, 54321):
        theta1 = round(k * q.slew_encoder.quantization / q.slew_encoder.quantization) * q.slew_encoder.quantization
        l_ab = round((2.2 + k * 1e-6) / q.lift_laser.quantization) * q.lift_laser.quantization
        stroke = round(abs(k) * 1e-5 / q.tele_laser.quantization) * q.tele_laser.quantization
        name, v = CODEC.decode(CODEC.encode_boom(theta1, l_ab, stroke, 3))
        assert name == BOOM_SENSORS and v["Theta1"] == theta1 and v["LiftCylinderLength"] == l_ab
        assert v["TeleStroke"] == stroke and v[ALIVE] == 3


def test_demands_saturate_at_the_dbc_range_and_neutral_is_explicit():
    big = ValveDemands(1.0, -1.0, 0.0, 0.0)
    name, v = CODEC.decode(CODEC.encode_demands(big, 0))
    assert v["SlewFlowDemand"] == pytest.approx(8e-5) and v["LiftFlowDemand"] == pytest.approx(-8e-4)
    _, v = CODEC.decode(CODEC.encode_demands(ValveDemands(), 1))
    assert v["ValveMode"] == 0 and CODEC.demands(v, 0.0).is_neutral()


@pytest.mark.parametrize(
    "msg, kind",
    [
        (can.Message(arbitration_id=0x18FF2090, data=b"\x00\x01\x02", is_extended_id=True), "malformed"),
        (can.Message(arbitration_id=0x18FF9990, data=bytes(8), is_extended_id=True), "other_node"),
        (can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False), "other_node"),
        (with_lab_raw(CODEC.encode_boom(0.5, 2.9, 1.0, 1), 0xFB00), "out_of_range"),  # reserved raw, CRC right
        (can.Message(arbitration_id=0x18FF2090, data=bytes(8), is_extended_id=True), "checksum"),
        (can.Message(arbitration_id=0x18FF2090, is_extended_id=True, is_error_frame=True), "malformed"),
    ],
)
def test_decode_names_what_is_wrong(msg, kind):
    with pytest.raises(FrameError) as e:
        CODEC.decode(msg)
    assert e.value.kind == kind and str(e.value)


# -- closed loop --------------------------------------------------------------------------------
SCRIPT = [
    (1.5, OperatorCommand("cartesian", (0.5, 0.3, 0.4, 0.0), enable=True)),
    (0.5, OperatorCommand("cartesian", (0.0, 0.0, 0.0, 0.0), enable=True)),
    (1.0, OperatorCommand("open_loop", (0.5, -0.5, 0.5, 0.5), enable=True)),
]


def _tips(link, truth):
    loop = MachineLoop(M, link)
    tips = []
    loop.add_listener(lambda s: tips.append(truth().tip))
    for d, cmd in SCRIPT:
        loop.run(d, cmd)
    return tips, loop


def test_closed_loop_over_virtual_bus_follows_twin_link_trajectory(rig):
    twin = open_link("twin", M)
    ref, _ = _tips(twin, twin.truth)
    link, node = rig
    tips, loop = _tips(link, node.truth)
    assert len(tips) == len(ref) == 300
    moved = math.dist(ref[0], ref[-1])
    assert moved > 0.3  # the script really moves the boom
    err = max(math.dist(a, b) for a, b in zip(ref, tips))
    # one lift-laser LSB (1e-4 m) is ~1e-3 m at the tip (lever l3 / L_BO1 ~ 10): stay inside it
    assert err < 1e-3, err
    assert loop.loop_faults == []
    assert link.stats["alive"] == link.stats["malformed"] == link.stats["out_of_range"] == 0
    f, g = link.read_sensors(), twin.read_sensors()
    if g.load_kg is not None:  # the basket load cell crosses the bus too
        assert f.load_kg is not None and f.load_kg.value == max(g.load_kg.value, 0.0)
    assert node.stats["rx"] > 0 and link.stats["rx"] > 8 * 290


# -- faults ---------------------------------------------------------------------------------------
def test_stale_demand_puts_valves_to_neutral(rig):
    link, node = rig
    loop = MachineLoop(M, link)
    loop.run(0.3, MOVE)
    assert not node.demands.is_neutral() and not node.command_stale
    for _ in range(3):  # the ECU goes silent for 3 cycles: not stale yet
        link.advance(0.01)
    assert not node.command_stale
    link.advance(0.01)
    link.advance(0.01)
    assert node.command_stale and node.demands.is_neutral()
    f = link.read_sensors()
    assert all(v.fault == VALVE_FAULT_STALE for v in f.valves)
    loop.run(0.05, MOVE)  # commands again: the valve node stays fail-safe until a neutral command
    assert not node.command_stale and node.failsafe and node.demands.is_neutral()
    assert all(v.fault == 0 and v.t_s > link.time_s - 0.05 for v in link.read_sensors().valves)
    loop.run(0.6, OperatorCommand("open_loop", (0.0, 0.0, 0.0, 0.0), enable=True))  # the ECU ramps to neutral
    assert not node.failsafe
    loop.run(0.1, MOVE)  # re-armed: valves follow again
    assert not node.demands.is_neutral()


def test_stale_sensor_controlled_stop_and_dm1(rig):
    link, node = rig
    tap = rogue(link.node.keeper.cfg["channel"])
    loop = MachineLoop(M, link)
    loop.run(0.5, MOVE)
    assert max(abs(q) for q in loop.latest.demands.as_tuple()) > 0
    node.muted.add(BOOM_SENSORS)
    snaps = loop.run(1.2, MOVE)
    assert snaps[-1].demands.is_neutral()  # controlled stop (the controller's ramp)
    lift = [abs(s.demands.lift_m3s) for s in snaps]
    assert 0 < sum(1 for q in lift if 0 < q < max(lift))  # ramped, not cut
    assert link.active_dtc is not None and link.active_dtc.spn == SPN["theta1_rad"]
    dm1 = []
    while (m := tap.recv(0)) is not None:
        if m.arbitration_id == CODEC.message(DM1).frame_id:
            v = CODEC.decode(m)[1]
            dm1.append((int(v["DtcIndex"]), int(v["DtcCount"]), CODEC.dtc(v)))
    # the boom node carries three readings: three DTCs, one DM1 frame each, indexed
    boom_spns = [SPN["theta1_rad"], SPN["l_ab_m"], SPN["tele_stroke_m"]]
    last = dm1[-3:]
    assert [(i, n) for i, n, _ in last] == [(0, 3), (1, 3), (2, 3)]
    assert [d.spn for _, _, d in last] == boom_spns and all(d.fmi == FMI_ABNORMAL_UPDATE_RATE for _, _, d in last)
    assert any("stale" in text for _, text in link.events)
    node.muted.clear()
    loop.run(0.2, MOVE)
    assert link.active_dtc is None
    tap.shutdown()


@pytest.mark.parametrize("kind", ["alive", "checksum", "out_of_range", "malformed"])
def test_bad_frames_are_counted_reported_ignored(rig, kind):
    link, node = rig
    bad = rogue(link.node.keeper.cfg["channel"])
    link.advance(0.01)
    before = link.read_sensors().l_ab_m.value
    alive = link.node.last_counter(BOOM_SENSORS)
    if kind == "alive":
        msg = CODEC.encode_boom(0.5, 2.9, 1.0, alive + 5)  # valid values and CRC, counter out of sequence
    elif kind == "checksum":
        msg = CODEC.encode_boom(0.5, 2.9, 1.0, alive + 1)  # right counter, one bit flipped in transit
        msg.data[3] ^= 0x10
    elif kind == "out_of_range":
        # l_AB raw 0xFB00 = 7.9 m > 3.3 m: in the reserved range (not N/A, not error), CRC right
        msg = with_lab_raw(CODEC.encode_boom(0.5, 2.9, 1.0, alive + 1), 0xFB00)
    else:
        msg = can.Message(arbitration_id=CODEC.message(BOOM_SENSORS).frame_id, data=b"\x01\x02", is_extended_id=True)
    bad.send(msg)
    f = link.read_sensors()
    assert link.stats[kind] == 1
    assert f.l_ab_m.value == before  # ignored
    assert link.node.last_counter(BOOM_SENSORS) == alive  # a bad frame never moves the counter reference
    assert any(kind in text for _, text in link.events)
    loop = MachineLoop(M, link)
    loop.run(0.1, MOVE)  # the loop goes on, the next good frames are taken (no re-sync to the bad one)
    assert loop.loop_faults == [] and link.stats[kind] == 1
    assert link.stats["rx"] > 50 and not loop.latest.faults
    bad.shutdown()


def test_bus_error_reopens_virtual_bus_and_loop_continues(rig):
    link, node = rig
    loop = MachineLoop(M, link)
    loop.run(0.2, MOVE)
    link.node.keeper.bus.inner.shutdown()  # the driver below fails
    loop.run(0.3, MOVE)
    st = link.stats
    assert st["bus_errors"] >= 1 and st["reconnects"] >= 1
    assert any("reopened" in t for _, t in link.events)
    rx = st["rx"]
    loop.run(0.1, MOVE)
    assert link.stats["rx"] > rx + 50 and not loop.latest.faults


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # the injected death
def test_dead_notifier_thread_is_restarted():
    link = open_link("can", M, channel="t-notifier", rx="thread")
    peer = rogue("t-notifier")
    boom = [1]

    def explode(msg):
        if boom:
            boom.pop()
            raise RuntimeError("listener bug")

    link.node.raw_listeners.append(explode)
    try:
        peer.send(CODEC.encode_boom(0.1, 2.5, 1.0, 0))
        deadline = time.monotonic() + 2.0
        while link.node.notifier_alive() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not link.node.notifier_alive()
        link.advance(0.01)  # the watchdog runs in advance/receive
        assert link.stats["notifier_restarts"] == 1 and link.node.notifier_alive()
        assert any("notifier thread died" in t for _, t in link.events)
        peer.send(CODEC.encode_boom(0.1, 2.5, 1.0, 1))
        peer.send(CODEC.encode_basket(0.2, 0))
        deadline = time.monotonic() + 2.0
        while link.stats["rx"] < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert link.read_sensors().theta5_rad.value == pytest.approx(0.2, abs=4e-4)
    finally:
        link.close()
        peer.shutdown()


def test_monitor_mode_never_transmits_and_decodes_the_ecu(rig):
    link, node = rig
    ch = link.node.keeper.cfg["channel"]
    monitor = open_link("can", M, channel=ch, read_only=True, rx="poll")
    listener = rogue(ch)
    try:
        loop = MachineLoop(M, link)
        loop.run(0.2, MOVE)
        f = monitor.read_sensors()
        assert f.l_ab_m.value == link.read_sensors().l_ab_m.value
        assert monitor.demands_seen is not None and not monitor.demands_seen.is_neutral()
        with pytest.raises(Exception, match="read-only"):
            monitor.send_demands(ValveDemands())
        MachineLoop(M, monitor).run(0.1, MOVE)  # a read-only loop sends nothing
        assert monitor.stats["tx"] == 0
    finally:
        monitor.close()
        listener.shutdown()


def test_threaded_link_keeps_up_with_a_paced_vehicle():
    from awp_console.link.vehicle_node import VehicleNode

    link = open_link("can", M, channel="t-paced")  # default: Notifier thread
    node = VehicleNode(M, channel="t-paced")
    stop = threading.Event()
    th = threading.Thread(target=node.run, kwargs={"seconds": 0.5, "dt_s": 0.005, "stop": stop})
    th.start()
    try:
        th.join(5)
        link.advance(0.5)
        f = link.read_sensors()
        assert link.stats["rx"] > 400 and link.stats["alive"] == 0
        assert f.l_ab_m.value == node.frame.l_ab_m.value
    finally:
        stop.set()
        link.close()
        node.close()


def test_sim_imports_no_link_backend_or_can_module():
    """Layering: sim/ is the plant; the CAN vehicle node lives in link/ and drives it."""
    import ast
    from pathlib import Path

    forbidden = (
        "can",
        "cantools",
        "awp_console.link.twin",
        "awp_console.link.can_",
        "awp_console.link.codec",
        "awp_console.link.e2e",
        "awp_console.link.vehicle_node",
        "awp_console.link.base",
    )
    sim = Path(__file__).resolve().parents[1] / "sim"
    bad = []
    for py in sim.glob("*.py"):
        for node in ast.walk(ast.parse(py.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            bad += [
                f"{py.name}: {n}"
                for n in names
                if any(n == f or n.startswith(f + ".") or (f.endswith("_") and n.startswith(f)) for f in forbidden)
            ]
    assert bad == []
    assert not (sim / "vehicle.py").exists()
