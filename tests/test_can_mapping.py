"""The CAN mapping is data: the machine file names it, the codec, the vehicle node and the ECU
speak it; J1939 conventions (not available / error, SPNs, bus load); other nodes' traffic."""

from __future__ import annotations

import math
import re
import shutil

import can
import cantools
import pytest

from awp_console.config import load_machine
from awp_console.config.can_map import can_map_of, load_can_map
from awp_console.control.controller import OperatorCommand
from awp_console.errors import ConfigError
from awp_console.link.bus_load import bus_load, frame_bits
from awp_console.link.can_bus import bus_config
from awp_console.link.can_link import CanLink
from awp_console.link.codec import ALIVE, CanCodec, FrameError, codec_for
from awp_console.link.vehicle_node import VehicleNode, virtual_rig
from awp_console.resources import asset_path
from awp_console.runtime import MachineLoop
from awp_console.signals import ValveDemands

M = load_machine("awp24")
MAPPINGS = ("awp_j1939.yaml", "awp_isobus.yaml")
MOVE = OperatorCommand("open_loop", (0.5, 0.6, 0.5, 0.5), enable=True)
SCRIPT = [
    (1.5, OperatorCommand("cartesian", (0.5, 0.3, 0.4, 0.0), enable=True)),
    (0.5, OperatorCommand("cartesian", (0.0, 0.0, 0.0, 0.0), enable=True)),
    (1.0, OperatorCommand("open_loop", (0.5, -0.5, 0.5, 0.5), enable=True)),
]


def machine_with(tmp_path, mapping: str):
    """awp24 with its ``can:`` line switched to ``mapping`` (a change of YAML only)."""
    text = asset_path("machines", "awp24.yaml").read_text()
    assert "can: {mapping: awp_j1939.yaml}" in text
    shutil.copy(asset_path("machines", "awp24_shaper_cal.yaml"), tmp_path / "awp24_shaper_cal.yaml")
    p = tmp_path / f"awp24_{mapping.split('.')[0]}.yaml"
    p.write_text(text.replace("can: {mapping: awp_j1939.yaml}", f"can: {{mapping: {mapping}}}"))
    return load_machine(p)


def rogue(channel: str) -> can.BusABC:
    return can.Bus(**bus_config("virtual", channel, None, {}))


@pytest.fixture
def rig(request):
    link, node = virtual_rig(M, f"m-{request.node.name}")
    yield link, node
    link.close()
    node.close()


# -- the mapping file -----------------------------------------------------------------------------
def write_mapping(tmp_path, edit) -> str:
    text = edit(asset_path("can", "awp_j1939.yaml").read_text())
    shutil.copy(asset_path("can", "awp.dbc"), tmp_path / "awp.dbc")
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize(
    "edit, key, text",
    [
        (
            lambda t: t.replace("signal: Theta1}", "signal: Theta9}"),
            "can.quantities.sensor.theta1.signal",
            "no signal Theta9",
        ),
        (
            lambda t: t.replace("{message: BoomSensors, signal: Theta1}", "{message: Nowhere, signal: Theta1}"),
            "can.quantities.sensor.theta1.message",
            "not under messages",
        ),
        (
            lambda t: t.replace("BoomSensors:      {source: boom,", "BoomSensors:      {source: tower,"),
            "can.messages.BoomSensors.source",
            "unknown node 'tower'",
        ),
        (
            lambda t: t.replace(
                "DM1:              {source: ecu, counter: AliveCounter}", "DM1: {source: ecu, counter: Alive}"
            ),
            "can.messages.DM1.counter",
            "no signal Alive in message DM1",
        ),
        (lambda t: re.sub(r"\n    sensor.l_ab:.*", "", t), "can.quantities", "missing quantity sensor.l_ab"),
        (lambda t: t.replace("dbc: [awp.dbc]", "dbc: [nothere.dbc]"), "can.dbc[0]", "cannot load DBC"),
        (lambda t: t.replace("boom: 0x90", "boom: 0x190"), "can.addresses.boom", "expected a J1939 address"),
        (
            lambda t: t.replace(
                "    sensor.theta1:", "    sensor.theta7: {message: BoomSensors, signal: Theta1}\n    sensor.theta1:"
            ),
            "can.quantities.sensor.theta7",
            "unknown quantity",
        ),
        (lambda t: t.replace("bitrate_bps: 250000", "bitrate_bps: fast"), "can.bitrate_bps", "expected an integer"),
    ],
)
def test_a_bad_mapping_is_one_line_naming_file_and_key(tmp_path, edit, key, text):
    path = write_mapping(tmp_path, edit)
    with pytest.raises(ConfigError) as e:
        load_can_map(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(path) and f": {key}: " in msg and text in msg, msg


def test_a_machine_file_naming_a_missing_mapping_fails_at_load(tmp_path):
    text = asset_path("machines", "awp24.yaml").read_text().replace("awp_j1939.yaml", "nope.yaml")
    p = tmp_path / "m.yaml"
    p.write_text(text)
    shutil.copy(asset_path("machines", "awp24_shaper_cal.yaml"), tmp_path)
    with pytest.raises(ConfigError, match=r"m\.yaml: can\.mapping: no such mapping file 'nope\.yaml'"):
        load_machine(p)


def test_a_dbc_without_alive_counter_is_a_clear_error_not_a_key_error(tmp_path):
    text = asset_path("can", "awp.dbc").read_text()
    stripped = "\n".join(ln for ln in text.splitlines() if "AliveCounter" not in ln)
    p = tmp_path / "noalive.dbc"
    p.write_text(stripped)
    with pytest.raises(ConfigError, match=r"can\.messages\.ValveCommand\.counter: no signal AliveCounter"):
        CanLink(M, channel="noalive", dbc=str(p))
    bare = CanCodec(p)  # the DBC alone (no mapping): frames without a counter encode and decode
    assert bare.counter("BoomSensors") is None
    name, v = bare.decode(bare.encode("BoomSensors", {"Theta1": 0.5, "LiftCylinderLength": 2.0, "TeleStroke": 1.0}))
    assert name == "BoomSensors" and ALIVE not in v and v["Theta1"] == pytest.approx(0.5, abs=1e-4)


# -- J1939 conventions ----------------------------------------------------------------------------
@pytest.mark.parametrize("dbc", ["awp.dbc", "awp_isobus.dbc"])
def test_dbc_follows_j1939_data_conventions(dbc):
    db = cantools.database.load_file(str(asset_path("can", dbc)))
    for m in db.messages:
        for s in m.signals:
            assert not s.is_signed, f"{m.name}.{s.name} is signed"
            assert s.spn is not None and s.spn > 0, f"{m.name}.{s.name} has no SPN attribute"
            if s.length >= 8 and (s.scale, s.offset) != (1, 0):
                # scaled values stay below the J1939 error and not-available ranges (raw fields
                # such as the CRC, bit fields and DM1's SPN use every raw value)
                raw_max = (s.maximum - s.offset) / s.scale
                assert raw_max < 0xFB << (s.length - 8), f"{m.name}.{s.name}"
    # stated bus load = computed bus load
    w, n = bus_load(db.messages, 250000), bus_load(db.messages, 250000, worst=False)
    comment = _db_comment(dbc)
    assert f"{w.frames_per_s:.0f} frames/s" in comment and f"{w.percent:.1f} % with worst-case" in comment
    assert f"{n.percent:.1f} % without stuff bits" in comment
    assert frame_bits(8) == 160 and frame_bits(8, worst=False) == 131


def _db_comment(dbc: str) -> str:
    return re.search(r'^CM_ "(.*)";$', asset_path("can", dbc).read_text(), re.M).group(1)


def test_bus_load_of_each_mapping():
    loads = {}
    for name in MAPPINGS:
        c = CanCodec(can_map=load_can_map(asset_path("can", name)))
        loads[name] = bus_load([c.db.get_message_by_name(n) for n in c.messages], c.map.bitrate_bps)
    assert loads["awp_j1939.yaml"].frames_per_s == 961  # 100 Hz command, 4 x 100 Hz status, 200 Hz accel, ...
    assert loads["awp_isobus.yaml"].frames_per_s == 961 + 300  # one command per section
    assert 61 < loads["awp_j1939.yaml"].percent < 62 and 80 < loads["awp_isobus.yaml"].percent < 81


def test_not_available_and_error_decode_as_invalid_and_encode_both_ways():
    c = CanCodec()
    name, v, bad = c.decode_checked(c.encode_boom(None, 2.5, 1.0, 1))
    assert math.isnan(v["Theta1"]) and bad == {"Theta1": "not_available"} and v["LiftCylinderLength"] == 2.5
    from awp_console.link.codec import ERROR

    _, v, bad = c.decode_checked(
        c.encode("BoomSensors", {"Theta1": 0.0, "LiftCylinderLength": ERROR, "TeleStroke": 1.0})
    )
    assert bad == {"LiftCylinderLength": "error", "SensorFault": "not_available"}  # unfilled: N/A
    _, v, bad = c.decode_checked(c.encode_basket(0.1, 0))  # no load cell: not available
    assert bad == {"BasketLoad": "not_available"}
    _, v, bad = c.decode_checked(c.encode_boom(7.0, 2.5, 1.0, 2))  # a reading beyond its range ...
    assert bad == {"Theta1": "error"}  # ... goes out as the error indicator, never clamped
    big = c.decode(c.encode_demands(ValveDemands(1.0, 0.0, 0.0, 0.0), 3))[1]  # a demand saturates
    assert big["SlewFlowDemand"] == pytest.approx(8e-5)
    with pytest.raises(FrameError) as e:  # not N/A, not error, outside the range: out of range
        c.encode("BoomSensors", {"Theta1": 9.0}, 0)
    assert e.value.kind == "out_of_range"


def test_a_sensor_sending_not_available_is_stale_and_stops_the_boom(rig):
    link, node = rig
    loop = MachineLoop(M, link)
    loop.run(0.5, MOVE)
    assert max(abs(q) for q in loop.latest.demands.as_tuple()) > 0
    good = link.read_sensors().theta1_rad.value
    node.not_available.add("sensor.theta1")  # the boom node's slew encoder reports N/A
    snaps = loop.run(1.2, MOVE)
    f = link.read_sensors()
    assert f.theta1_rad.t_s == -math.inf and f.theta1_rad.value != good - 1.0  # last good value kept, no valid time
    assert "theta1_rad" in link.stale_signals(f)
    assert snaps[-1].demands.is_neutral() and not snaps[-1].status.enabled  # the controlled stop
    assert any("stale" in a for a in snaps[-1].status.alarms + tuple(snaps[-1].faults)) or link.active_dtc is not None
    assert link.stats["out_of_range"] == 0  # N/A is a valid frame with an invalid value, not a bad frame
    node.not_available.clear()
    loop.run(0.2, OperatorCommand("open_loop", (0.0,) * 4, enable=True))
    assert link.active_dtc is None


def test_a_demand_sent_as_not_available_puts_the_valves_to_neutral():
    ch = "na-demand"
    node = VehicleNode(M, interface="virtual", channel=ch)
    ecu = rogue(ch)
    c = CanCodec()
    try:
        flow = ValveDemands(0.0, 2e-4, 0.0, 0.0)
        for a in range(5):
            ecu.send(c.encode_demands(flow, a))
            node.step(0.01)
        assert node.demands.lift_m3s == pytest.approx(2e-4, rel=1e-3) and not node.failsafe
        ecu.send(
            c.encode(
                "ValveCommand",
                {
                    "SlewFlowDemand": 0.0,
                    "LiftFlowDemand": None,
                    "TeleFlowDemand": 0.0,
                    "YawFlowDemand": 0.0,
                    "ValveMode": 1,
                },
                5,
            )
        )
        node.step(0.01)
        assert node.demands.is_neutral() and node.failsafe and node.command_invalid
    finally:
        ecu.shutdown()
        node.close()


# -- other nodes ------------------------------------------------------------------------------------
EEC1 = 0x0CF00400  # PGN 61444 from the engine, SA 0x00, priority 3
CLAIM = 0x18EEFF00  # address claim PGN 60928 to global, SA 0x00 (and the others' below)
BJM1_94 = 0x0CFDD694  # a second joystick at SA 0x94, standard BJM1 (PGN 64982)


def foreign_traffic(bus: can.BusABC, tick: int) -> int:
    """One 10 ms tick of an ordinary bus: EEC1 at 100 Hz, BJM1 from 0x94 at 50 Hz, address
    claims from four nodes once after power-up (tick 0); frames sent."""
    n = 0
    bus.send(can.Message(arbitration_id=EEC1, data=bytes.fromhex("f07d7d00000f007d"), is_extended_id=True))
    n += 1
    if tick % 2 == 0:
        bus.send(can.Message(arbitration_id=BJM1_94, data=bytes.fromhex("c1ffc1ffffffffff"), is_extended_id=True))
        n += 1
    if tick == 0:
        for sa in (0x00, 0x90, 0x91, 0x94):
            bus.send(can.Message(arbitration_id=(CLAIM & ~0xFF) | sa, data=bytes(8), is_extended_id=True))
            n += 1
    return n


def test_foreign_traffic_is_counted_as_other_nodes_and_raises_no_alarm(rig):
    link, node = rig
    other = rogue(link.node.keeper.cfg["channel"])
    loop = MachineLoop(M, link)
    sent = [0]
    loop.add_listener(lambda s: sent.__setitem__(0, sent[0] + foreign_traffic(other, len(ticks))) or ticks.append(1))
    ticks: list[int] = []
    for d, cmd in SCRIPT:
        loop.run(d, cmd)
    link.advance(0.0)
    link.read_sensors()
    st = link.stats
    assert sent[0] > 450 and st["other_nodes"] == sent[0], (sent, st)
    assert st["unknown"] == st["malformed"] == st["checksum"] == st["alive"] == st["out_of_range"] == 0
    assert not any("other" in t or "unknown" in t for _, t in link.events)
    assert loop.loop_faults == [] and not loop.latest.faults and not loop.latest.status.alarms
    status = node.node.latest["EcuStatus"][0]  # what the ECU tells the bus
    assert status["AlarmBits"] == 0 and status["RxErrorCount"] == 0
    assert node.stats["other_nodes"] > 0 and node.stats["malformed"] == 0  # the valve node too
    other.shutdown()


def test_can_filters_keep_other_nodes_out(tmp_path):
    import dataclasses

    cm = dataclasses.replace(can_map_of(M), filter_foreign=True)
    link = CanLink(M, channel="filtered", rx="poll", clock="link", can_map=cm)
    node = VehicleNode(M, channel="filtered", can_map=cm)
    link.lockstep = (node,)
    other = rogue("filtered")
    try:
        assert link.node.keeper.cfg["can_filters"] == codec_for(M, cm).can_filters()
        loop = MachineLoop(M, link)
        for i in range(50):
            foreign_traffic(other, i)
            loop.run(0.01, MOVE)
        assert link.stats["other_nodes"] == 0 and link.stats["rx"] > 300  # kept out by the driver
        assert loop.loop_faults == [] and not loop.latest.faults
    finally:
        other.shutdown()
        link.close()
        node.close()


# -- the second mapping -----------------------------------------------------------------------------
@pytest.mark.parametrize("mapping", MAPPINGS)
def test_either_mapping_drives_the_twin_closed_loop_with_no_code_change(tmp_path, mapping):
    machine = machine_with(tmp_path, mapping)
    link, node = virtual_rig(machine, f"map-{mapping}")
    tap = rogue(f"map-{mapping}")
    try:
        loop = MachineLoop(machine, link)
        tips = []
        loop.add_listener(lambda s: tips.append(node.truth().tip))
        for d, cmd in SCRIPT:
            loop.run(d, cmd)
        assert math.dist(tips[0], tips[149]) > 0.3  # the cartesian move really moved the tip
        assert loop.loop_faults == [] and not loop.latest.faults
        assert link.stats["malformed"] == link.stats["alive"] == link.stats["out_of_range"] == 0
        assert node.applied_steps > 250 and node.stats["rx"] > 290  # one node step per tick, 300 ticks
        pgns = set()
        while (msg := tap.recv(0.0)) is not None:
            pgns.add((msg.arbitration_id >> 8) & 0x3FFFF)
    finally:
        tap.shutdown()
        link.close()
        node.close()
    if mapping == "awp_isobus.yaml":
        assert {0xFE30, 0xFE31, 0xFE32, 0xFE33} <= pgns and 0xEF80 not in pgns  # ISO 11783-7 style
    else:
        assert 0xEF80 in pgns and not pgns & {0xFE30, 0xFE31, 0xFE32, 0xFE33}


def test_the_two_mappings_give_the_same_motion(tmp_path):
    ends = []
    for mapping in MAPPINGS:
        machine = machine_with(tmp_path, mapping)
        link, node = virtual_rig(machine, f"same-{mapping}")
        try:
            loop = MachineLoop(machine, link)
            for d, cmd in SCRIPT[:2]:
                loop.run(d, cmd)
            ends.append(node.truth().tip)
        finally:
            link.close()
            node.close()
    # the closed loop tracks the same cartesian command; the ISO demands' 0.4 % steps differ little
    assert math.dist(*ends) < 0.02, ends


@pytest.mark.parametrize("mapping", MAPPINGS)
def test_monitor_decodes_a_recorded_log_of_either_mapping_with_foreign_traffic(tmp_path, mapping):
    """Frames of a closed-loop run (each mapping) plus another ECU's EEC1, recorded to a real BLF
    file with python-can and read back by the `monitor` decoder of that machine file."""
    from awp_console.bus_monitor import BusMonitor
    from awp_console.link.can_log import read_log

    machine = machine_with(tmp_path, mapping)
    link, node = virtual_rig(machine, f"mon-{mapping}")
    tap = rogue(f"mon-{mapping}")
    other = rogue(f"mon-{mapping}")
    eec1 = can.Message(arbitration_id=0x0CF00400, data=bytes(8), is_extended_id=True)  # PGN 61444 from SA 0x00
    path = tmp_path / f"{mapping}.blf"
    try:
        loop = MachineLoop(machine, link)
        for d, cmd in SCRIPT[:1]:
            loop.run(d, cmd)
            for _ in range(20):
                other.send(eec1)
        with can.Logger(str(path)) as log:
            while (msg := tap.recv(0.0)) is not None:
                log(msg)
    finally:
        for b in (tap, other):
            b.shutdown()
        link.close()
        node.close()
    mon = BusMonitor(machine)
    for msg in read_log(path):
        mon.feed(msg)
    st = mon.state()
    assert st["other_node_frames"] == 20 and st["frames"] > 500
    assert st["alarms"] == [] and st["faults"] == []
    assert st["joints"] is not None and st["joints"]["l3_m"] > 9.0
    assert st["demands"] is not None and any(abs(v) > 1e-6 for v in st["demands"].values())
